"""The robot on the page: a plant's state as JSON, and menu/grid commands applied to it.

``bcicore`` never imports ``bcicore_robot``: a plant is read through the members of the
navigation plant (``position``, ``heading``, ``walking``, ``lights_state``, ``time``,
``room.to_dict()``), each optional, so any object with some of them can be drawn.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from ..interface.menu import Command

__all__ = ["plant_state", "room_geometry", "apply_menu_command", "P300_ACTIONS",
           "p300_action", "PlantCommand"]

logger = logging.getLogger("bcicore.app")

#: ``command(plant, name)``: how a named robot command reaches a plant.
PlantCommand = Callable[[Any, str], None]

#: The seed's P300 grid commands: label -> (plant command or None, what the robot does).
P300_ACTIONS: dict[str, tuple[str | None, str]] = {
    "@LEFT": ("left", "turn left"),
    "@FWRD": ("go", "walk forward"),
    "@RGHT": ("right", "turn right"),
    "@TRNL": ("left", "turn left on the spot"),
    "@BACK": (None, "step back"),
    "@TRHT": ("right", "turn right on the spot"),
    "PAUSE": ("stop", "pause"),
    "CPOSE": (None, "change pose"),
    "RESUM": ("go", "resume"),
    "#HELLO": (None, "say \u201chello\u201d"),
    "#GBYE": (None, "say \u201cgoodbye\u201d"),
    "#HWRU": (None, "say \u201chow are you?\u201d"),
    "#FINE": (None, "say \u201cI am fine\u201d"),
    "*WAVE": (None, "wave"),
    "*CLAP": (None, "clap"),
    "*SHAKE": (None, "shake hands"),
}


def p300_action(label: str) -> tuple[str | None, str]:
    """(plant command or None, description) of a grid cell's label."""
    return P300_ACTIONS.get(label, (None, label))


def _finite(value: Any) -> float | None:
    try:
        v = float(value)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def plant_state(plant: Any) -> dict[str, Any]:
    """JSON-ready snapshot of a plant: time, x, y, heading and what else it exposes."""
    state: dict[str, Any] = {"time": _finite(getattr(plant, "time", None))}
    pos = getattr(plant, "position", None)
    if pos is not None:
        xy = np.asarray(pos, dtype=float).reshape(-1)
        if xy.size >= 2:
            state["x"], state["y"] = _finite(xy[0]), _finite(xy[1])
    state["heading"] = _finite(getattr(plant, "heading", None))
    desired = _finite(getattr(plant, "desired_heading", None))  # what the user commanded
    if desired is not None:
        state["desired_heading"] = desired
    for name in ("walking", "avoiding", "autonomous", "at_goal"):
        value = getattr(plant, name, None)
        if isinstance(value, bool | np.bool_):
            state[name] = bool(value)
    lights = getattr(plant, "lights_state", None)
    if isinstance(lights, dict):
        state["lights"] = {str(k): bool(v) for k, v in lights.items()}
    radius = _finite(getattr(plant, "robot_radius", None))
    if radius is not None:
        state["radius"] = radius
    return state


def room_geometry(plant: Any) -> dict[str, Any] | None:
    """The plant's room as JSON (walls, obstacles, goal, lights) or None if it has none."""
    room = getattr(plant, "room", None)
    to_dict = getattr(room, "to_dict", None)
    if not callable(to_dict):
        return None
    try:
        return dict(to_dict())
    except Exception:  # a room that cannot describe itself is simply not drawn
        logger.exception("room.to_dict() failed; the top view shows no room")
        return None


def apply_menu_command(plant: Any, command: Command) -> str | None:
    """Carry out a :class:`~bcicore.interface.menu.Command` of the menu on ``plant``.

    The mapping the navigation session uses: ``walk`` -> ``go``, ``turn_left``/
    ``turn_right`` -> ``left``/``right``, ``stop``/``stop_skill`` -> ``stop``, ``light`` ->
    ``light_<side>_on/off``. Other commands (demonstrations, skills) belong to a session
    and are only published. Returns the plant command applied, or None.
    """
    name = command.name
    plant_cmd: str | None = None
    if name == "walk":
        plant_cmd = "go"
    elif name in ("turn_left", "turn_right"):
        plant_cmd = name[5:]
    elif name in ("stop", "stop_skill", "pause_skill"):
        plant_cmd = "stop"
    elif name == "light":
        side = command.args.get("side")
        lights = getattr(plant, "lights_state", {})
        if isinstance(lights, dict) and side in lights:
            plant_cmd = f"light_{side}_{'on' if command.args.get('on') else 'off'}"
    if plant_cmd is not None:
        plant.apply(plant_cmd)
    return plant_cmd
