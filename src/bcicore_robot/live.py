"""The navigation session in wall-clock time, and the planning user as a page follower.

Two parts of the live experiment of ``bcicore``, which never imports this package: it
builds them by name (``"module:attribute"``: ``bcicore session --world``, ``bcicore
virtual-subject --attention``):

* :class:`LiveNavigation`: the world of the hierarchical session
  (:class:`~bcicore_robot.session.Session`: the robot, demonstrations, learned skills in
  a skill store, hand-back) driven by a live session
  (:class:`bcicore.live.session.LiveSession`): ``execute(command)`` carries out a menu
  command, ``advance(dt)`` moves the world ``dt`` seconds of wall-clock time. The robot
  is the plant ``bcicore session`` builds through the plugin registry (``--plant home
  --plant-param room=study2``: plugin ``plant:home`` in Study II's room), passed as
  ``plant=``.
* :class:`PlannerAttention`: what the
  simulated users of Study I attend (:class:`~bcicore_robot.user.SimulatedUser`: the
  route planner on the room, the menu protocol), computed from what a read-only tab of
  the page sees (:class:`bcicore.live.virtual_subject.PageView`): the screen with its
  menu fields, the robot's state and the room.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from bcicore.errors import ValidationError
from bcicore.interface.menu import Command
from bcicore.skills import SkillStore

from .plants import Room
from .plants.base import NavigationPlant
from .session import Session
from .user import SimulatedUser
from .vocabulary import room_named

__all__ = ["LiveNavigation", "PlannerAttention"]


def _start_of(plant: NavigationPlant) -> str | tuple[float, float, float]:
    """The name of the room's start the plant stands at (as built: ``start=S3`` of its
    parameters), else its pose; a trial puts the robot back there, and skills record it."""
    x, y = (float(v) for v in plant.position)
    h = float(plant.heading)
    for name, (sx, sy, sh) in plant.room.starts.items():
        if math.hypot(x - sx, y - sy) < 1e-9 and abs(math.remainder(h - sh, math.tau)) < 1e-9:
            return name
    return (x, y, h)


class LiveNavigation:
    """The hierarchical navigation session's world, stepped by the wall clock.

    Parameters
    ----------
    room : str or Room, optional
        ``"study1"`` (default) or ``"study2"`` (or a Room), for a plant built here.
    store : str
        Path of the skill store (SQLite; the same path on day 2).
    start : str, optional
        Start of the robot (default: where the given plant stands, else the room's first).
    random_state : int or None
        Seed of the session (and of the plant built here: its noise).
    plant : NavigationPlant, optional
        The robot, built elsewhere (``bcicore session --plant home --plant-param
        room=study2`` builds plugin ``plant:home`` through the registry): it brings its
        room and its own parameters, noise seed included. Not with ``room``.
    **session_params
        Further :class:`~bcicore_robot.session.Session` parameters (``handback_dwell``,
        ``control_period``, ...).
    """

    def __init__(self, room: str | Room | None = None, store: str = ":memory:",
                 start: str | None = None, random_state: int | None = None, *,
                 plant: NavigationPlant | None = None, **session_params: Any):
        if plant is not None and room is not None:
            raise ValidationError("room", "no room with a plant (the plant brings its room)",
                                  room)
        # plant and room are checked before the store is opened: a refused one leaves no
        # store file behind (bcicore session --plant grid)
        if plant is not None and not isinstance(plant, NavigationPlant):
            raise ValidationError("plant", "a NavigationPlant (bcicore_robot.plants.base), "
                                  "e.g. plugin plant:home", type(plant).__name__)
        session_room = None if plant is not None else room_named(room or "study1")
        self.store = SkillStore(store)
        try:
            self.session = Session(room=session_room, plant=plant, store=self.store,
                                   random_state=random_state, **session_params)
        except BaseException:
            self.store.close()
            raise
        self.menu = self.session.menu
        self.plant = self.session.plant
        self.bus = self.session.bus
        self.start = start or _start_of(self.plant)
        self.session.plant.reset(self.start)
        self.session.plant.apply("stop")  # the robot waits for the first command
        self.max_trial_time = float(self.session.max_trial_time)
        self.trials: list[dict[str, Any]] = []
        self.n_commands = 0
        self._new_trial()

    def _new_trial(self) -> None:
        plant = self.session.plant
        self.session.begin_trial(self.start)
        self._t0, self._wall0 = float(plant.time), time.monotonic()
        self._c0, self._ran_skill = self.n_commands, False

    def _check_trial(self) -> None:
        """A trial ends as the simulated one does: the task done and its demonstration
        saved (or discarded), or a failure; the robot is then put back at the start."""
        r = self.session.trial_record()
        failure, task_end = r["failure"], r["task_end"]
        if failure is None and task_end is None:
            if self.plant.time - self._t0 < self.max_trial_time:
                return
            failure = "timeout"
        if failure is None and (r["demo_pending"] or self.menu.state in ("save",
                                                                          "confirm")):
            return  # the user still saves (or discards) its demonstration
        self._record(failure, task_end if task_end is not None else float(self.plant.time), r)

    def cut_trial(self, reason: str) -> bool:
        """The session ends inside a trial: record it as unfinished (not a success, its
        ``failure`` the ``reason``) if it has begun (a command, or a second of world
        time), so every trial the user took part in is counted; True when recorded."""
        if self.n_commands == self._c0 and self.plant.time - self._t0 < 1.0:
            return False
        self._record(reason, float(self.plant.time), self.session.trial_record())
        return True

    def _record(self, failure: str | None, end: float, r: dict[str, Any]) -> None:
        self.trials.append({
            "trial": len(self.trials) + 1,
            "mode": "hierarchical" if self._ran_skill else "low_level",
            "success": failure is None, "failure": failure, "task_time": end - self._t0,
            "wall_time": time.monotonic() - self._wall0,
            "commands": self.n_commands - self._c0, "interrupts": r["interrupts"],
            "collisions": int(getattr(self.plant, "collisions", 0)),
            "skills": list(self.store.skills(with_model=True))})
        self._new_trial()

    # ------------------------------------------------------------------ driving
    def execute(self, command: Command) -> None:
        """Carry out one menu command (published on the session's bus: the plant, the
        demonstrations and the skills subscribe there)."""
        self.n_commands += 1
        if command.name == "run_skill":
            self._ran_skill = True
        self.session.publish([command])
        # the trial is checked on the next step (advance), not here: the commands of one
        # selection arrive one by one (Save + resume the skill), and a trial ended between
        # them would carry the rest into the next trial (a skill running from the top
        # screen, whose first uncertainty the menu refuses)

    def advance(self, dt: float) -> bool:
        """Move the world ``dt`` s; True when the session changed the screen itself (the
        skill asks for help, is done, or offers to take over again)."""
        if dt <= 0:
            return False
        n_trials = len(self.trials)
        self._check_trial()  # the commands carried out since the last step ended it
        changed = bool(self.session.advance(float(dt)))
        self._check_trial()
        return changed or len(self.trials) > n_trials

    def halt(self) -> None:
        """The safety stop: the robot stands (the world is not advanced meanwhile)."""
        self.plant.apply("stop")

    def resume(self, walking: bool) -> None:
        """A selection after a safety stop: the robot walks again if it walked before."""
        if walking:
            self.plant.apply("go")

    @property
    def walking(self) -> bool:
        return bool(self.plant.walking)

    def pose(self) -> dict[str, Any]:
        """The robot's pose and what a log of the session keeps of it."""
        p = self.plant
        x, y = (float(v) for v in p.position)
        return {"t": float(p.time), "x": x, "y": y, "heading": float(p.heading),
                "walking": bool(p.walking), "at_goal": bool(p.at_goal),
                "auto": self.session.executing}

    def close(self) -> None:
        self.session.end_execution()
        self.store.close()


class _MenuView:
    """The menu as the screen message tells it (the fields the simulated user reads)."""

    def __init__(self, screen: dict[str, Any]):
        info = screen.get("menu") or {}
        self.state = screen.get("state")
        self.options = tuple(screen.get("options") or ())
        self.page = info.get("page", 0)
        self.tasks = tuple(info.get("tasks") or ())
        self.task = info.get("task")
        self.mode = info.get("mode")
        self.notice = info.get("notice")
        self.pending = info.get("pending")


class _PlantView:
    """The robot as the page draws it (pose, walking, goal) in the page's room."""

    def __init__(self, state: dict[str, Any], room: Room, speed: float, radius: float):
        self.position = np.array([state.get("x") or 0.0, state.get("y") or 0.0])
        self.heading = float(state.get("heading") or 0.0)
        # the heading the user commanded (the robot walks it unless it walks around an
        # obstacle); the page's plant state carries it
        desired = state.get("desired_heading")
        self.desired_heading = float(desired) if desired is not None else self.heading
        self.walking = bool(state.get("walking", False))
        self.at_goal = bool(state.get("at_goal", False))
        self.time = float(state.get("time") or 0.0)
        self.room, self.speed, self.robot_radius = room, speed, radius


class PlannerAttention:
    """Study I's simulated user (route planner + menu protocol) following the page.

    Parameters
    ----------
    goal : {"auto", "low_level", "hierarchical"}
        ``auto``: train a route while the store has no skill for ``task`` (the menu's
        Test screen lists none), then run it as a skill (the day-2 user).
    task : str or None
        The skill's name (None: the name the menu gives a new task).
    selection_time : float
        Seconds the user expects a selection to take (its calibration's latency) until
        it has learned its own steering latencies: seconds from starting to attend a
        command while it watched the walking robot to the screen that follows the
        selection (the pause after it not counted), one memory across its trials.
    """

    def __init__(self, goal: str = "auto", task: str | None = None,
                 selection_time: float = 4.0):
        self.goal, self.task = goal, task
        self.selection_time = float(selection_time)
        self._user: SimulatedUser | None = None
        # one memory of its steering latencies across the users it becomes (training,
        # then the skill), as the in-memory Study I user carries across its trials
        self._latencies: list[float] = []
        self._room: Room | None = None
        self._room_key: Any = None
        self._screen_key: Any = None

    @property
    def user(self) -> SimulatedUser | None:
        """The simulated user behind the attention (None before the first screen): its
        ``selection_time`` and ``latencies`` are what it learned of its BCI."""
        return self._user

    def _user_for(self, menu: _MenuView) -> SimulatedUser:
        goal = self.goal
        if goal == "auto":
            goal = "hierarchical" if menu.tasks and (self.task is None
                                                     or self.task in menu.tasks) else "low_level"
        if self._user is None or self._user.goal != goal:
            task = self.task if self.task is not None else (menu.tasks[0] if menu.tasks
                                                            and goal == "hierarchical"
                                                            else None)
            self._user = SimulatedUser(goal, task=task, selection_time=self.selection_time,
                                       latencies=self._latencies)
        return self._user

    def __call__(self, view: Any) -> float | None:
        screen, state, room = view.screen, view.plant, view.room
        if screen is None or state is None or room is None:
            return None
        menu = _MenuView(screen)
        user = self._user_for(menu)
        skey = (screen.get("screen"), menu.state)
        if skey != self._screen_key:
            # a selection landed: the user looks again, and learns how long the command
            # took from the moment the new screen appears, paused or not (the gaze-shift
            # pause after a selection is no part of the selection's latency: counted in,
            # the user would expect its commands ~1.5 s late and stop short of the goal)
            if self._screen_key is not None:
                user.selected(float(state.get("time") or 0.0))
            self._screen_key = skey
        # a safety stop changes nothing here: the user goes on selecting (a selection
        # resumes), as a person would; a paused screen has nothing to attend
        if screen.get("paused"):
            return None
        key = id(room)
        if self._room_key != key:
            self._room, self._room_key = Room.from_dict(room), key
        assert self._room is not None
        plant = _PlantView(state, self._room, float(screen.get("menu", {}).get("speed", 0.25)),
                           float(state.get("radius") or 0.15))
        halted = bool(screen.get("halted")) and menu.state == "navigate"
        if halted:
            plant.walking = True  # the user wants the robot going on, as before the stop
        index = user.attend(menu, plant)  # type: ignore[arg-type]
        if halted and index is None and "Left" in menu.options:
            # a safety stop resumes only on a selection: the user picks the turn that
            # costs its route least (no turn would be due on its own)
            planner = user.planner(plant)
            h, step = plant.desired_heading, math.pi / 4
            left = planner.lattice_cost(plant.position, h + step)
            right = planner.lattice_cost(plant.position, h - step)
            index = menu.options.index("Left" if left <= right else "Right")
        freqs = screen.get("freqs") or []
        if index is None or not 0 <= index < len(freqs):
            return None
        return float(freqs[index])
