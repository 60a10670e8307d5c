"""The P300 grid session in wall-clock time, and the Fig. 4 user as a page follower.

Two parts of the live P300 experiment of ``bcicore``, which never imports this package:
it builds them by name (``bcicore session --paradigm p300 --world``, ``bcicore
virtual-subject --paradigm p300 --task session --attention``):

* :class:`LiveGrid`: the world of the live grid session
  (:class:`bcicore.live.session_p300.LiveP300Session`): the
  :class:`~bcicore_robot.grid_robot.GridRobot` (plugin ``plant:grid``: walks, turns,
  speaks, plays learned gestures) carries out one decided cell at a time;
  ``execute(command)`` takes a cell, ``advance(dt)`` moves the world ``dt`` s of
  wall-clock time. The seed's no-stacking rule: a cell decided while the robot is still
  busy with the previous one is dropped and counted, never queued. The robot's moves
  are simulated to their end when a command arrives (as the simulated session does);
  the page draws the pose they reach at the world's time, so the robot walks and turns
  on the page as long as its command takes, and the NAO arm plays its gesture there
  (:class:`~bcicore_robot.arm_drawing.ArmDrawing`: the joints by forward kinematics).
  A safety stop cancels the command under way, as a real robot's controller would: the
  robot stands where the page drew it, the arm holds its posture, and the command is
  not carried out (the task wants it again).
  The task (the seed's Fig. 4 task by default) is followed with
  :class:`~bcicore_robot.grid_user.GridUser`'s correction policy: each command is judged
  against what the task wants next.
* :class:`GridTaskAttention`: the Fig. 4 user (:class:`GridUser`) following the page as
  a read-only tab sees it: the robot's carried-out commands the grid message lists;
  it attends the cell the task wants next.
"""

from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np

from bcicore.errors import ValidationError
from bcicore.events import EventBus
from bcicore.interface.menu import Command

from .arm_drawing import ArmDrawing
from .grid_robot import GridRobot
from .grid_setup import learn_gestures, task_robot
from .grid_user import FIG4_TASK, SESSION_GRID, GridTask, GridUser
from .vocabulary import GRID_COMMANDS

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
        self.n_cancelled = 0
        self.done: list[str] = []  # the run's carried-out commands, in order
        self.recent: deque[str] = deque(maxlen=RECENT)
        self._start = (self.robot.plant.position.copy(), float(self.robot.plant.heading))
        self._new_trial()

    # ------------------------------------------------------------------ the task
    def _counts(self) -> tuple[int, ...]:
        return (self.n_commands, self.n_executed, self.n_dropped, self.n_correct,
                self.n_cancelled)

    def _new_trial(self) -> None:
        self.user = GridUser(self.task.commands)
        self.done = []
        self._t0 = self.time
        self._c0 = self._counts()

    def _end_trial(self, failure: str | None) -> None:
        c, e, d, k, x = (a - b for a, b in zip(self._counts(), self._c0))
        self.trials.append({"trial": len(self.trials) + 1, "task": self.task.name,
                            "success": failure is None, "failure": failure,
                            "task_time": self.time - self._t0, "commands": c,
                            "executed": e, "dropped": d, "correct": k, "cancelled": x,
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
            self.done.append(label)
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
        """The safety stop: the command under way is cancelled (the robot stands where it
        is drawn now, the arm holds its posture) and is no longer carried out: the task
        wants it again, and the page's robot status (``done``, ``executed``, ``recent``)
        no longer lists it. A ``grid.cancel`` event says which and after how long. The
        world is not advanced while stopped. Called again while stopped, nothing more
        happens."""
        cut = self.robot.cancel(self.time) if self.busy else None
        self.busy_until = min(self.busy_until, self.time)
        if cut is None:
            return
        if self.arm is not None:
            self.arm.stop(self.time)
        self.n_cancelled += 1
        self.n_executed -= 1
        if self.recent and self.recent[-1] == cut.command:
            self.recent.pop()
        if self.done and self.done[-1] == cut.command:
            self.done.pop()
        self.user = GridUser(self.task.commands)  # what the task wants without it
        for label in self.done:
            self.user.observe(label)
        self.bus.publish("grid.cancel", {"label": cut.command, "time": self.time,
                                         "ran": cut.duration, "reason": "safety stop",
                                         "next": self.user.intended})

    def resume(self, walking: bool) -> None:
        """A selection after a safety stop (the stop cancelled the command under way: the
        selection that resumes is carried out as any other)."""

    @property
    def walking(self) -> bool:
        return self.busy and self.current is not None and self.current[:1] == "@"

    def drawn_pose(self) -> tuple[float, float, float]:
        """The robot's pose at the world's time along the path its commands took."""
        return self.robot.pose_at(self.time)

    def pose(self) -> dict[str, Any]:
        x, y, h = self.drawn_pose()
        return {"t": self.time, "x": x, "y": y, "heading": h, "busy": self.busy,
                "command": self.current if self.busy else None}

    def status(self) -> dict[str, Any]:
        """What the page shows of the robot and the task (a follower reads it)."""
        return {"busy": self.busy, "command": self.current if self.busy else None,
                "executed": self.n_executed, "recent": list(self.recent),
                "done": list(self.done), "cancelled": self.n_cancelled,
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

    It keeps a :class:`GridUser` on the commands the robot carried out in the current
    run (the grid message's ``robot`` status: its ``done`` list, which a safety stop's
    cancelled command leaves), so a wrong command is corrected as the simulated
    session's user corrects it, and a cancelled one is asked for again.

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
        self._done: list[str] = []
        self._trial: Any = None

    def __call__(self, view: Any) -> str | None:
        grid = view.grid
        robot = None if grid is None else grid.get("robot")
        if not isinstance(robot, dict):
            return None
        done = robot.get("done")
        if not (isinstance(done, list)
                and all(isinstance(d, str) and d in GRID_COMMANDS for d in done)):
            return self._user.intended  # not a robot status this user can read
        if robot.get("trial") != self._trial or done != self._done:
            user = GridUser(self.task.commands)  # the run so far, replayed
            for label in done:
                user.observe(label)
            self._trial, self._done, self._user = robot.get("trial"), list(done), user
        return self._user.intended
