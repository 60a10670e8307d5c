"""The robot on the page: a plant's state as JSON, and menu/grid commands applied to it.

``bcicore`` never imports ``bcicore_robot``: a plant is read through the members of the
navigation plant (``position``, ``heading``, ``walking``, ``lights_state``, ``time``,
``room.to_dict()``), each optional, so any object with some of them can be drawn. What a
menu command or a grid cell means to the robot is the plant's own vocabulary
(:class:`bcicore.protocols.CommandedPlant`: ``bcicore_robot.vocabulary`` for the robot
package's plants), never restated here.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from ..interface.menu import Command
from ..protocols import CommandedPlant, Vocabulary

__all__ = ["plant_state", "room_geometry", "apply_menu_command", "vocabulary_of",
           "grid_actions", "GridActions"]

logger = logging.getLogger("bcicore.app")

#: ``actions(label) -> (plant command or None, what the robot does)`` of a grid cell.
GridActions = Callable[[str], tuple[str | None, str]]


def vocabulary_of(plant: Any) -> Vocabulary | None:
    """The plant's :class:`~bcicore.protocols.Vocabulary`, or None for a plant without."""
    if isinstance(plant, CommandedPlant) and isinstance(plant.vocabulary, Vocabulary):
        return plant.vocabulary
    return None


def _no_action(label: str) -> tuple[str | None, str]:
    return None, str(label)


def grid_actions(plant: Any) -> GridActions:
    """What the grid's cells do on ``plant`` (its vocabulary's ``grid_action``); without a
    plant vocabulary a cell does nothing and is named by its label."""
    vocabulary = vocabulary_of(plant)
    return _no_action if vocabulary is None else vocabulary.grid_action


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
    arm = getattr(plant, "arm_drawing", None)
    if isinstance(arm, dict):
        state["arm"] = _arm(arm)
    return state


#: Points of one view of the arm the page takes (a stick figure has a handful).
MAX_ARM_POINTS = 200


def _points(value: Any) -> list[list[float]]:
    """``[[u, v], ...]`` of finite numbers, at most :data:`MAX_ARM_POINTS` (else [])."""
    if not isinstance(value, list | tuple) or len(value) > MAX_ARM_POINTS:
        return []
    out = []
    for p in value:
        if not isinstance(p, list | tuple) or len(p) != 2:
            return []
        u, v = _finite(p[0]), _finite(p[1])
        if u is None or v is None:
            return []
        out.append([u, v])
    return out


def _arm(arm: dict) -> dict[str, Any]:
    """A plant's ``arm_drawing`` (a robot arm's stick figure, e.g. the NAO arm's gesture)
    as the page draws it: views of points, the gesture's name and progress, checked."""
    gesture, last = arm.get("gesture"), arm.get("last")
    progress = _finite(arm.get("progress"))
    return {"gesture": gesture[:40] if isinstance(gesture, str) else None,
            "last": last[:40] if isinstance(last, str) else None,
            "progress": None if progress is None else min(1.0, max(0.0, progress)),
            **{k: _points(arm.get(k)) for k in ("front", "side", "path_front",
                                                "path_side")}}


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

    The plant's vocabulary (:func:`vocabulary_of`) says which plant command it is; other
    commands (demonstrations, skills), and every command for a plant without a
    vocabulary, belong to a session and are only published. Returns the plant command
    applied, or None.
    """
    vocabulary = vocabulary_of(plant)
    if vocabulary is None:
        return None
    lights = getattr(plant, "lights_state", None)
    plant_cmd = vocabulary.menu_action(command.name, command.args,
                                       tuple(lights) if isinstance(lights, dict) else ())
    if plant_cmd is not None:
        plant.apply(plant_cmd)
    return plant_cmd
