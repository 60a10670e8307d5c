"""The P300 grid's commands, the seed's Fig. 4 task, and the simulated user who corrects.

The P300 seed's 4x4 grid (seed 001: a humanoid driven by a P300 BCI, with gestures taught
by demonstration) holds walking (``@``), speech (``#``), gesture
(``*``) and control commands. :data:`GRID_COMMANDS` (of :mod:`bcicore_robot.vocabulary`)
says what each does and how a wrong one is undone; :data:`SESSION_GRID` is the grid a
session flashes (the seed's, with ``*KNOCK`` in the cell of ``CPOSE``).

:class:`GridUser` attends the next command of a task and reacts to what the robot does,
with the error-correction policy of :meth:`GridUser.observe`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from bcicore.errors import ValidationError
from bcicore.p300.speller import ROBOT_COMMANDS

# what each command does lives with the rest of the robot's vocabulary
from .vocabulary import GRID_COMMANDS, GridCommand, check_command

__all__ = ["GridCommand", "GRID_COMMANDS", "SESSION_GRID", "FIG4_TASK", "GridTask",
           "GridUser", "check_command"]


#: The grid a session flashes: the seed's grid (:data:`bcicore.p300.speller.ROBOT_COMMANDS`)
#: with ``*KNOCK`` in the cell of ``CPOSE``. The seed's Fig. 4 task knocks the trash,
#: and every cell of the seed's grid is taken; CPOSE (a whole-body posture change of the
#: real NAO, which a floor-plan plant cannot show) is the one command the task never
#: needs. ``GridSession(layout=ROBOT_COMMANDS)`` flashes the seed's grid unchanged.
SESSION_GRID: tuple[tuple[str, ...], ...] = tuple(
    tuple("*KNOCK" if c == "CPOSE" else c for c in row) for row in ROBOT_COMMANDS)


@dataclass(frozen=True)
class GridTask:
    """A task on the grid: what to select in order, where, and how to judge it done.

    Attributes
    ----------
    name : str
    commands : tuple of str
        The selections of an error-free run.
    room : dict
        ``Room`` geometry (``Room.from_dict``): walls, furniture, start ``"S"``, goal.
    landmarks : dict
        Named points (m) drawn in figures (people, the box, the trash).
    tolerance : float
        Metres: an interaction (speech or gesture) counts where it was meant to be, and
        the task ends at its goal, when the robot is this close to where an error-free
        run puts it.
    """

    name: str
    commands: tuple[str, ...]
    room: dict
    landmarks: dict
    tolerance: float = 0.3

    def __post_init__(self) -> None:
        for c in self.commands:
            check_command(c)


def _box(x0: float, y0: float, x1: float, y1: float) -> list[list[float]]:
    return [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]


#: The seed's Fig. 4 task: forward, right, forward, left, hello + gesture, left and
#: forward to the box, speak, knock the trash, left and forward, goodbye + handshake.
#: Turns are the plant's 45 degrees; the robot starts facing +x (east).
FIG4_TASK = GridTask(
    name="fig4",
    commands=("@FWRD", "@TRHT", "@FWRD", "@TRNL", "#HELLO", "*WAVE", "@TRNL", "@FWRD",
              "#HWRU", "*KNOCK", "@TRNL", "@FWRD", "#GBYE", "*SHAKE"),
    room={
        "width": 4.5, "height": 3.6,
        "walls": [[[0.0, 0.0], [4.5, 0.0]], [[4.5, 0.0], [4.5, 3.6]],
                  [[4.5, 3.6], [0.0, 3.6]], [[0.0, 3.6], [0.0, 0.0]]],
        # the box, 1.6 m north-east of where the robot stops in front of it, and the
        # trash bin beside it: one wrong step towards them stays out of the plant's
        # obstacle avoidance (it reacts 0.45 m ahead)
        "obstacles": [_box(3.38, 2.53, 3.78, 2.93), _box(3.85, 1.95, 4.15, 2.25)],
        "starts": {"S": [1.0, 1.6, 0.0]},
        "goal": [2.45, 2.2, 0.3],
        "lights": {}, "name": "fig4", "wall_radius": 0.05,
    },
    landmarks={"person": (2.8, 1.18), "box": (3.58, 2.73), "trash": (4.0, 2.1),
               "visitor": (2.45, 3.0)},
)


class GridUser:
    """A user who selects a task's commands in order and corrects the robot's errors.

    Error-correction policy (what the user does after the robot carried out a command
    other than the one attended):

    * a wrong **walk or turn** is undone by its opposite (``@FWRD`` <-> ``@BACK``,
      ``@LEFT`` <-> ``@RGHT``, ``@TRNL`` <-> ``@TRHT``), then the attended command is
      selected again; a wrong undo is itself undone first (a stack of corrections);
    * a wrong **utterance** cannot be taken back: it is followed by the right one;
    * a wrong **gesture**, ``RESUM`` or ``CPOSE`` changes nothing the task needs: the
      attended command is selected again;
    * a wrong ``PAUSE`` is followed by ``RESUM`` (while paused the robot ignores
      everything else);
    * a selection the robot did not carry out (dropped while it was busy, or ignored
      while paused) changes nothing: the user keeps attending the same command.

    Parameters
    ----------
    commands : sequence of str
        The task's commands in order.
    """

    def __init__(self, commands: Sequence[str]):
        if isinstance(commands, str) or len(commands) == 0:
            raise ValidationError("commands", "a non-empty sequence of grid commands",
                                  commands)
        for c in commands:
            check_command(c)
        self.commands = tuple(commands)
        self._next = 0  # index of the next task command
        self._corrections: list[str] = []  # stack: the last pushed comes first
        self.n_errors = 0
        self.n_corrections = 0

    @property
    def intended(self) -> str | None:
        """The command the user attends now (None once the task is done)."""
        if self._corrections:
            return self._corrections[-1]
        return self.commands[self._next] if self._next < len(self.commands) else None

    @property
    def done(self) -> bool:
        """Every task command carried out and every error corrected."""
        return self.intended is None

    @property
    def progress(self) -> int:
        """Task commands carried out so far."""
        return self._next

    def observe(self, executed: str | None) -> None:
        """The robot carried out ``executed`` (None: it carried out nothing)."""
        if executed is None:
            return
        check_command(executed)
        intended = self.intended
        if executed == intended:
            if self._corrections:
                self._corrections.pop()
            else:
                self._next += 1
            return
        self.n_errors += 1
        undo = GRID_COMMANDS[executed].inverse
        if undo is not None:
            self._corrections.append(undo)
            self.n_corrections += 1

