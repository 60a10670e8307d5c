"""The robot's vocabulary, once: menu command -> plant command, grid cell -> robot action,
room names.

Everything that says what a command *means* to the robot lives here, with one wording:

* :func:`menu_action`: a :class:`~bcicore.interface.menu.Command` of the hierarchical
  menu -> the command of a navigation plant (``"walk"`` -> ``"go"``, ...); the
  navigation session (:class:`bcicore_robot.session.Session`) and the live page use it;
* :data:`GRID_COMMANDS`: every command of the P300 grid (seed 001), what it does and how
  a wrong one is undone; the grid robot (:class:`bcicore_robot.grid_robot.GridRobot`)
  carries them out, the simulated user (:mod:`bcicore_robot.grid_user`) corrects with
  them;
* :data:`ROOMS` / :func:`room_named`: the built-in rooms a plant plugin can be asked for
  (``bcicore app --plant home --plant-param room=study1``).

The core never imports this module: a plant built by the plugin registry (kind
``"plant"``) carries its vocabulary as ``plant.vocabulary``
(:class:`bcicore.protocols.CommandedPlant`), which is how the page (``bcicore.app``)
learns what to do with a selection.
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass
from typing import Any

from bcicore.errors import ValidationError

from .plants._rooms import Room

__all__ = ["MENU_ACTIONS", "menu_action", "GridCommand", "GRID_COMMANDS", "check_command",
           "ROOMS", "room_named", "NavigationVocabulary", "GridVocabulary",
           "NAVIGATION_VOCABULARY", "GRID_VOCABULARY"]

# ---------------------------------------------------------------------------------------
# the hierarchical menu (seed 000) on a navigation plant

#: Menu command -> navigation plant command (``light`` is :func:`menu_action`'s: it names
#: the light in its arguments). ``pause_skill`` (the skill stopped to ask) and
#: ``stop_skill`` stop the robot as ``stop`` does.
MENU_ACTIONS: dict[str, str] = {
    "walk": "go",
    "turn_left": "left",
    "turn_right": "right",
    "stop": "stop",
    "stop_skill": "stop",
    "pause_skill": "stop",
}


def menu_action(name: str, args: Mapping[str, Any] | None = None,
                lights: Collection[str] = ()) -> str | None:
    """The navigation plant command of menu command ``name``, or None.

    ``light`` (``args`` ``{"side": ..., "on": ...}``) gives ``"light_<side>_on/off"`` when
    ``side`` is one of ``lights`` (the plant's lights), else None. Commands that are not
    the plant's (demonstrations, skills) give None: they are a session's business.
    """
    if name == "light":
        args = args or {}
        side = args.get("side")
        if side in lights:
            return f"light_{side}_{'on' if args.get('on') else 'off'}"
        return None
    return MENU_ACTIONS.get(name)


# ---------------------------------------------------------------------------------------
# the P300 grid (seed 001)

@dataclass(frozen=True)
class GridCommand:
    """What one grid command does.

    Attributes
    ----------
    name : str
        As on the grid (``"@FWRD"``).
    kind : {"walk", "turn", "speech", "gesture", "control"}
    inverse : str or None
        The command that undoes it (walks and turns), None when nothing undoes it.
    description : str
        What the robot does (the one wording: the page shows it, the logs say it).
    plant : str or None
        The command of a navigation plant that walks continuously (the live page's top
        view) closest to it: turns turn, ``PAUSE`` stops, ``@FWRD``/``RESUM`` walk on;
        None where only the grid robot's timed moves can do it (back and side steps).
    """

    name: str
    kind: str
    inverse: str | None
    description: str
    plant: str | None = None


#: Every command a grid session knows.
GRID_COMMANDS: dict[str, GridCommand] = {c.name: c for c in (
    GridCommand("@FWRD", "walk", "@BACK", "walk one step length forward", "go"),
    GridCommand("@BACK", "walk", "@FWRD", "walk one step length backward"),
    GridCommand("@LEFT", "walk", "@RGHT", "side-step to the left"),
    GridCommand("@RGHT", "walk", "@LEFT", "side-step to the right"),
    GridCommand("@TRNL", "turn", "@TRHT", "turn left on the spot (the plant's turn angle)",
                "left"),
    GridCommand("@TRHT", "turn", "@TRNL", "turn right on the spot", "right"),
    GridCommand("#HELLO", "speech", None, "say 'Hello!' (with the #HELLO gesture if "
                "learned)"),
    GridCommand("#GBYE", "speech", None, "say 'Goodbye!'"),
    GridCommand("#HWRU", "speech", None, "say 'How are you?'"),
    GridCommand("#FINE", "speech", None, "say 'I am fine, thank you.'"),
    GridCommand("*WAVE", "gesture", None, "wave (learned gesture)"),
    GridCommand("*CLAP", "gesture", None, "clap (learned gesture)"),
    GridCommand("*SHAKE", "gesture", None, "offer a handshake (learned gesture)"),
    GridCommand("*KNOCK", "gesture", None, "knock on the trash bin (learned gesture)"),
    GridCommand("PAUSE", "control", "RESUM", "pause: ignore every command but RESUM",
                "stop"),
    GridCommand("RESUM", "control", None, "resume after PAUSE", "go"),
    GridCommand("CPOSE", "control", None, "arm back to its rest posture"),
)}


def check_command(name: str) -> GridCommand:
    """The :class:`GridCommand` called ``name``; ValidationError for an unknown one."""
    try:
        return GRID_COMMANDS[name]
    except (KeyError, TypeError):
        raise ValidationError("command", f"one of the grid commands {sorted(GRID_COMMANDS)}",
                              name) from None


# ---------------------------------------------------------------------------------------
# rooms

#: The built-in rooms by name.
ROOMS: dict[str, Callable[[], Room]] = {"study1": Room.study1, "study2": Room.study2}


def room_named(room: str | Room) -> Room:
    """A built-in room by name (:data:`ROOMS`), or ``room`` itself when it is a Room."""
    if isinstance(room, Room):
        return room
    factory = ROOMS.get(room) if isinstance(room, str) else None
    if factory is None:
        raise ValidationError("room", f"a Room or the name of a built-in room "
                              f"{sorted(ROOMS)}", room)
    return factory()


# ---------------------------------------------------------------------------------------
# the vocabularies plants carry (bcicore.protocols.Vocabulary)

class NavigationVocabulary:
    """The vocabulary of a navigation plant (``HomePlant``): its commands are
    ``go``/``stop``/``left``/``right``/``light_*``."""

    def menu_action(self, name: str, args: Mapping[str, Any] | None = None,
                    lights: Collection[str] = ()) -> str | None:
        return menu_action(name, args, lights)

    def grid_action(self, label: str) -> tuple[str | None, str]:
        spec = GRID_COMMANDS.get(label) if isinstance(label, str) else None
        return (None, str(label)) if spec is None else (spec.plant, spec.description)


class GridVocabulary(NavigationVocabulary):
    """The vocabulary of the grid robot: it carries out the grid commands themselves
    (``@LEFT`` side-steps), and the menu's walks and turns as their grid commands."""

    _MENU = {"walk": "@FWRD", "turn_left": "@TRNL", "turn_right": "@TRHT"}

    def menu_action(self, name: str, args: Mapping[str, Any] | None = None,
                    lights: Collection[str] = ()) -> str | None:
        return self._MENU.get(name)

    def grid_action(self, label: str) -> tuple[str | None, str]:
        spec = GRID_COMMANDS.get(label) if isinstance(label, str) else None
        return (None, str(label)) if spec is None else (spec.name, spec.description)


NAVIGATION_VOCABULARY = NavigationVocabulary()
GRID_VOCABULARY = GridVocabulary()
