"""The P300 grid session in wall-clock time, and the Fig. 4 user as a page follower.

Two parts of the live P300 experiment of ``bcicore``, which never imports this package:
it builds them by name (``bcicore session --paradigm p300 --world``, ``bcicore
virtual-subject --paradigm p300 --task session --attention``):

* :class:`LiveGrid`: the world of the live grid session
  (:class:`bcicore.live.session_p300.LiveP300Session`): the
  :class:`~bcicore_robot.grid_session.GridRobot` (plugin ``plant:grid``: walks, turns,
  speaks, plays learned gestures) carries out one decided cell at a time;
  ``execute(command)`` takes a cell, ``advance(dt)`` moves the world ``dt`` s of
  wall-clock time. The seed's no-stacking rule: a cell decided while the robot is still
  busy with the previous one is dropped and counted, never queued. The robot's moves
  are simulated to their end when a command arrives (as the simulated session does);
  the page draws the pose they reach at the world's time, so the robot walks and turns
  on the page as long as its command takes, and the NAO arm plays its gesture there
  (:class:`~bcicore_robot.arm_drawing.ArmDrawing`: the joints by forward kinematics).
  The task (the seed's Fig. 4 task by default) is followed with
  :class:`~bcicore_robot.grid_user.GridUser`'s correction policy: each command is judged
  against what the task wants next.
* :class:`GridTaskAttention`: the Fig. 4 user (:class:`GridUser`) following the page as
  a read-only tab sees it: the robot's carried-out commands the grid message lists;
  it attends the cell the task wants next.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import numpy as np

from bcicore.errors import ValidationError
from bcicore.events import EventBus
from bcicore.interface.menu import Command

from .arm_drawing import ArmDrawing
from .grid_session import GridRobot
from .grid_setup import learn_gestures, task_robot
from .grid_user import FIG4_TASK, SESSION_GRID, GridTask, GridUser

__all__ = ["LiveGrid", "GridTaskAttention", "TASKS"]

#: Tasks by name (``--world-param task=fig4``).
TASKS = {"fig4": FIG4_TASK}

#: Carried-out commands the page lists (a follower that missed more starts over).
RECENT = 50


class _DrawnRobot:
    """What the page draws: the robot's pose at the world's time along its path."""

    def __init__(self, world: LiveGrid):
        self._world = world

    @property
    def robot(self) -> GridRobot:
        return self._world.robot

    @property
    def vocabulary(self) -> Any:
        return self.robot.vocabulary

    @property
    def room(self) -> Any:
        return self.robot.room

    @property
    def time(self) -> float:
        return self._world.time

    @property
    def robot_radius(self) -> float:
        return float(getattr(self.robot.plant, "robot_radius", 0.15))

    @property
    def walking(self) -> bool:
        return self._world.walking

    def _pose(self) -> tuple[float, float, float]:
        return self._world.drawn_pose()

    @property
    def position(self) -> np.ndarray:
        x, y, _ = self._pose()
        return np.array([x, y])

    @property
    def heading(self) -> float:
        return self._pose()[2]

    @property
    def arm_drawing(self) -> dict[str, Any] | None:
        """The NAO arm at the world's time (the page's ``arm`` field), if it has one."""
        arm = self._world.arm
        return None if arm is None else arm.state(self._world.time)

    def apply(self, command: str) -> None:  # the session carries commands out
        self._world.execute(Command("robot", {"label": command}))

    def step(self, dt: float) -> None:
        self._world.advance(dt)


class LiveGrid:
    """The grid robot's world, stepped by the wall clock (see the module).

    Parameters
    ----------
    plant : GridRobot, optional
        The robot (``bcicore session --paradigm p300 --plant grid`` builds plugin
        ``plant:grid`` through the registry); default: the task's robot. Without a
        gesture library it is given one learned from generated demonstrations (stored in
        ``store``).
    store : str
        Skill store (SQLite path) of the gestures.
    task : str or GridTask
        What the user is to do (``"fig4"``: the seed's Fig. 4 task).
    random_state : int
        Seeds the gesture demonstrations.
    max_trial_time : float
        Seconds after which a task run fails (timeout) and starts again (from where the
        robot stands).
    """

    layout = SESSION_GRID

    def __init__(self, plant: Any = None, store: str = ":memory:",
                 task: str | GridTask = "fig4", random_state: int | None = 0,
                 max_trial_time: float = 600.0):
        if plant is not None and not isinstance(plant, GridRobot):
            raise ValidationError("plant", "a GridRobot (bcicore_robot.grid_session), "
                                  "e.g. plugin plant:grid", type(plant).__name__)
        if isinstance(task, str):
            if task not in TASKS:
                raise ValidationError("task", f"one of {sorted(TASKS)} or a GridTask", task)
            task = TASKS[task]
        if not isinstance(task, GridTask):
            raise ValidationError("task", "a task name or a GridTask", type(task).__name__)
        if not (isinstance(max_trial_time, int | float) and max_trial_time > 0):
            raise ValidationError("max_trial_time", "positive seconds", max_trial_time)
        self.task = task
        self.robot = plant if plant is not None else task_robot(task)
        self._gestures = None
        if self.robot.gestures is None:
            self._gestures = learn_gestures(store, random_state=int(random_state or 0))
            self.robot.gestures = self._gestures
        self.bus = EventBus()
        self.plant = _DrawnRobot(self)
        library_arm = getattr(self.robot.gestures, "arm", None)
        #: What the page draws of the NAO arm (None without a gesture library's arm).
        self.arm = ArmDrawing(library_arm) if library_arm is not None else None
        self.max_trial_time = float(max_trial_time)
        self.time = 0.0
        self.busy_until = 0.0
        self.current: str | None = None
        self.trials: list[dict[str, Any]] = []
        self.n_commands = self.n_executed = self.n_dropped = self.n_correct = 0
        self.recent: deque[str] = deque(maxlen=RECENT)
        self._start = (self.robot.plant.position.copy(), float(self.robot.plant.heading))
        self._new_trial()

    # ------------------------------------------------------------------ the task
    def _new_trial(self) -> None:
        self.user = GridUser(self.task.commands)
        self._t0 = self.time
        self._c0 = (self.n_commands, self.n_executed, self.n_dropped, self.n_correct)

    def _end_trial(self, failure: str | None) -> None:
        c, e, d, k = (a - b for a, b in zip((self.n_commands, self.n_executed,
                                              self.n_dropped, self.n_correct), self._c0))
        self.trials.append({"trial": len(self.trials) + 1, "task": self.task.name,
                            "success": failure is None, "failure": failure,
                            "task_time": self.time - self._t0, "commands": c,
                            "executed": e, "dropped": d, "correct": k,
                            "steps_done": self.user.progress,
                            "steps": len(self.task.commands)})
        self._new_trial()  # the next run goes on from where the robot stands

    def cut_trial(self, reason: str) -> bool:
        """The session ends inside a run: record it as unfinished (not a success, its
        ``failure`` the ``reason``) if it has begun (a command, or a second of world
        time); True when recorded."""
        if self.n_commands == self._c0[0] and self.time - self._t0 < 1.0:
            return False
        self._end_trial(reason)
        return True

    # ------------------------------------------------------------------ driving
    @property
    def busy(self) -> bool:
        return self.time < self.busy_until

    def execute(self, command: Command) -> None:
        """Carry out a decided cell (``Command("robot", {"label": ...})``) unless the
        robot is busy (then it is dropped and counted: no stacking)."""
        label = command.args.get("label") if isinstance(command.args, dict) else None
        if command.name != "robot" or not isinstance(label, str):
            raise ValidationError("command", "a grid cell's robot command", command)
        self.n_commands += 1
        intended = self.user.intended
        row: dict[str, Any] = {"label": label, "intended": intended, "time": self.time,
                               "correct": label == intended}
        if self.busy:
            self.n_dropped += 1
            row.update(accepted=False, reason=f"robot busy with {self.current}")
            self.bus.publish("grid.command", row)
            return
        n_plays = len(self.robot.gesture_plays)
        entry = self.robot.execute(label, self.time)
        if self.arm is not None:  # the page draws the gesture (or the way back to rest)
            if len(self.robot.gesture_plays) > n_plays:
                self.arm.play(self.robot.gesture_plays[-1], self.time)
            elif label == "CPOSE" and entry.carried_out:
                self.arm.to_rest(self.time, float(entry.duration))
        self.n_correct += int(label == intended)
        self.busy_until = self.time + float(entry.duration)
        self.current = label
        if entry.carried_out:
            self.n_executed += 1
            self.recent.append(label)
            self.user.observe(label)
        row.update(accepted=True, carried_out=entry.carried_out, duration=entry.duration,
                   note=entry.note, next=self.user.intended)
        self.bus.publish("grid.command", row)
        if self.user.done:
            self._end_trial(None)

    def advance(self, dt: float) -> bool:
        """Move the world ``dt`` s; True when the page's robot status changed (the robot
        finished its command)."""
        if dt <= 0:
            return False
        was_busy = self.busy
        self.time += float(dt)
        if self.time - self._t0 > self.max_trial_time:
            self._end_trial("timeout")
            return True
        return was_busy and not self.busy

    def halt(self) -> None:
        """The safety stop: the world is not advanced meanwhile, the robot stands where
        it is (its command goes on after the resume)."""

    def resume(self, walking: bool) -> None:
        """A selection after a safety stop (the command in progress goes on)."""

    @property
    def walking(self) -> bool:
        return self.busy and self.current is not None and self.current[:1] == "@"

    def drawn_pose(self) -> tuple[float, float, float]:
        """The robot's pose at the world's time along the path its commands took."""
        path, t = self.robot.path, self.time
        if not path or t >= path[-1][0]:
            _, x, y, h = path[-1]
            return float(x), float(y), float(h)
        times = [p[0] for p in path]
        j = int(np.searchsorted(times, t, side="right"))
        if j == 0:
            _, x, y, h = path[0]
            return float(x), float(y), float(h)
        (t0, x0, y0, h0), (t1, x1, y1, h1) = path[j - 1], path[j]
        a = 0.0 if t1 <= t0 else min(1.0, (t - t0) / (t1 - t0))
        dh = math.remainder(h1 - h0, math.tau)
        return x0 + a * (x1 - x0), y0 + a * (y1 - y0), h0 + a * dh

    def pose(self) -> dict[str, Any]:
        x, y, h = self.drawn_pose()
        return {"t": self.time, "x": x, "y": y, "heading": h, "busy": self.busy,
                "command": self.current if self.busy else None}

    def status(self) -> dict[str, Any]:
        """What the page shows of the robot and the task (a follower reads it)."""
        return {"busy": self.busy, "command": self.current if self.busy else None,
                "executed": self.n_executed, "recent": list(self.recent),
                "dropped": self.n_dropped, "trial": len(self.trials) + 1,
                "task": self.task.name, "progress": self.user.progress,
                "steps": len(self.task.commands), "next": self.user.intended}

    def close(self) -> None:
        if self._gestures is not None:
            store = getattr(self._gestures, "store", None)
            if store is not None and hasattr(store, "close"):
                store.close()
        self.bus.close()


class GridTaskAttention:
    """The Fig. 4 user following the page: attends the cell its task wants next.

    It keeps a :class:`GridUser` on the commands the robot carried out (the grid
    message's ``robot`` status: how many, the latest ones), so a wrong command is
    corrected as the simulated session's user corrects it.

    Parameters
    ----------
    task : str or GridTask
        The task (``"fig4"``).
    """

    def __init__(self, task: str | GridTask = "fig4"):
        self.task = TASKS[task] if isinstance(task, str) else task
        if not isinstance(self.task, GridTask):
            raise ValidationError("task", f"one of {sorted(TASKS)} or a GridTask", task)
        self._user = GridUser(self.task.commands)
        self._seen = 0
        self._trial: Any = None

    def __call__(self, view: Any) -> str | None:
        grid = view.grid
        robot = None if grid is None else grid.get("robot")
        if not isinstance(robot, dict):
            return None
        if robot.get("trial") != self._trial:  # a new run of the task
            self._trial, self._user = robot.get("trial"), GridUser(self.task.commands)
            self._seen = int(robot.get("executed") or 0)
        n = int(robot.get("executed") or 0)
        recent = list(robot.get("recent") or [])
        new = n - self._seen
        if new > 0:
            for label in recent[-min(new, len(recent)):]:
                self._user.observe(label)
            self._seen = n
        return self._user.intended
