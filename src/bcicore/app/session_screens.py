"""The hierarchical menu of a live session: the menu's state on every screen, a safety
stop shown on the page, the emergency key.

:class:`SessionScreens` is the :class:`~bcicore.app.screens.SsvepScreens` of a live
session. After each selection the next screen is shown without flicker (``paused``)
until the session ends the pause (:meth:`unblank`): the gaze-shift pause of SSVEP menus
that the simulated sessions have too (:class:`bcicore.stream.selector.StreamSelector`'s
``blank="rest"``: until the detector says rest). Its screen messages also carry the
menu fields a person reads off the screen (``menu``: mode, task, notice, pending
confirmation, page, known tasks, the robot's walking speed), which is what a read-only
tab (the virtual subject) follows, and ``halted``: why the robot stopped (None while it
runs). The Escape key of the controlling tab is the emergency stop (:attr:`emergency` is
set; the session stops the robot); the digits select as in the plain menu.

:class:`P300SessionGrid` is the :class:`~bcicore.app.screens.P300Grid` of a live P300
session: the same safety stop and emergency key; its grid messages carry ``halted``, a
title saying what the robot does (or why it stopped) and ``robot``: the world's status
(busy, the command it carries out, the commands carried out so far), which a read-only
tab (the virtual subject) follows.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from .screens import P300Grid, SsvepScreens, Update

__all__ = ["SessionScreens", "P300SessionGrid", "EMERGENCY_KEYS"]

#: Keys of the controlling tab that stop the robot at once.
EMERGENCY_KEYS = ("Escape",)


class _SafetyStop:
    """The safety stop and emergency key both sessions' screens share: ``halt`` shows
    why the robot stopped (the stimuli go on: a selection resumes), Escape sets
    :attr:`emergency`, and the space bar does not pause the stimuli (the runner must see
    them). The screens say what their page message is (:meth:`_message`)."""

    halted: str | None
    emergency: bool

    def _message(self) -> dict[str, Any]:
        raise NotImplementedError

    def halt(self, reason: str) -> Update:
        """The robot stopped for ``reason``: the page says so."""
        self.halted = reason
        return Update([self._message(), {"type": "warning",
                                         "message": f"robot stopped: {reason}"}])

    def resume(self) -> None:
        self.halted = None
        self.emergency = False

    def key(self, key: str) -> Update | None:
        if key in EMERGENCY_KEYS:
            self.emergency = True
            return None  # the session stops the robot and shows why
        if key == " ":
            return None  # no pause of the stimuli in a session: the runner must see them
        return super().key(key)  # type: ignore[misc]


class SessionScreens(_SafetyStop, SsvepScreens):
    """The session's menu screens (see the module); parameters as SsvepScreens', plus
    ``speed``: the robot's walking speed (m/s) the screen states for its users."""

    def __init__(self, *args: Any, speed: float = 0.25, blank: bool = True, **kwargs: Any):
        super().__init__(*args, **kwargs)
        self.speed = float(speed)
        self.blank = bool(blank)
        self.halted: str | None = None
        self.emergency = False
        #: ``on_select(index, label)`` before every selection is carried out (the
        #: session's resume-after-a-safety-stop rule), on the server's thread
        self.on_select: Any = None

    def select(self, index: int) -> Update | None:
        options = self.menu.options
        label = options[int(index)] if isinstance(index, int) and not isinstance(
            index, bool) and 0 <= index < len(options) else None
        if label is not None and self.on_select is not None:
            self.on_select(int(index), label)
        if label is not None and self.blank:
            self.paused = True  # the next screen waits, without flicker, for the gaze
        return super().select(index)

    def unblank(self) -> Update:
        """End the pause after a selection: the screen flickers (a new onset)."""
        self.paused = False
        return Update([self.screen_message()])

    def screen_message(self, selected: tuple[int, str] | None = None) -> dict[str, Any]:
        msg = super().screen_message(selected)
        m = self.menu
        msg["menu"] = {"mode": m.mode, "task": m.task, "notice": m.notice,
                       "pending": m.pending, "page": m.page, "tasks": list(m.tasks),
                       "speed": self.speed}
        msg["halted"] = self.halted
        return msg

    def _message(self) -> dict[str, Any]:
        return self.screen_message()


class P300SessionGrid(_SafetyStop, P300Grid):
    """The grid of a live P300 session (see the module); parameters as P300Grid's, plus
    ``status``: ``status() -> dict`` of the robot, put in every grid message."""

    def __init__(self, *args: Any, status: Callable[[], dict[str, Any]] | None = None,
                 **kwargs: Any):
        super().__init__(*args, **kwargs)
        self.status = status
        self.halted: str | None = None
        self.emergency = False

    def grid_message(self) -> dict[str, Any]:
        msg = super().grid_message()
        robot = self.status() if self.status is not None else None
        msg["robot"] = robot
        msg["halted"] = self.halted
        if self.halted is not None:
            msg["title"] = f"Robot stopped: {self.halted}. Select a cell to resume"
        elif robot and robot.get("busy"):
            msg["title"] = f"Robot busy: {robot.get('command')} (a selection now is dropped)"
        else:
            msg["title"] = "Select the robot's next command"
        return msg

    def _message(self) -> dict[str, Any]:
        return self.grid_message()
