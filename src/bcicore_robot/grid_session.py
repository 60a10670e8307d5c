"""The P300 grid session: flashes -> detector -> event bus -> walking, speaking, gesturing robot.

The P300 seed (seed 001) drives a humanoid from a 4x4 grid of commands. A
:class:`GridSession` runs that loop in simulated time:

1. a stream simulator (:mod:`bcicore.simulate.p300_stream`: synthetic ERPs, or a real
   recording replayed) flashes the grid's rows and columns while the simulated
   :class:`~bcicore_robot.grid_user.GridUser` attends the command it wants;
2. a :class:`~bcicore.p300.online.P300StreamDetector` turns EEG chunks and flash
   markers into a selection (dynamic stopping, at most ``n_repetitions``);
3. the selection is published on an :class:`~bcicore.interface.events.EventBus` to which
   the robot is subscribed with the seed's no-stacking policy (``"drop"``): a selection
   that arrives while the robot is still carrying out the previous one is dropped and
   counted, never queued;
4. the :class:`GridRobot` walks on a :class:`~bcicore_robot.plants.navigation.HomePlant`,
   speaks (:mod:`bcicore_robot.speech`) or plays a learned gesture
   (:class:`~bcicore_robot.gestures.GestureLibrary`, which reloads a gesture retrained
   while the session runs at its next call).

The robot's handler runs in the bus's worker thread, exactly as it would live; its
actions take simulated time by waiting on a :class:`SimulatedClock` that the session
loop advances chunk by chunk, so the busy periods (and hence the drops) are those of
simulated time and the run is deterministic.
"""

from __future__ import annotations

import math
import threading
import time as _time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from bcicore.errors import BcicoreError, ValidationError
from bcicore.interface.events import Event, EventBus
from bcicore.p300.stopping import wolpaw_bits
from bcicore.protocols import StreamEvent

from .grid_robot import ExecutedCommand, GridRobot
from .grid_user import SESSION_GRID, GridTask, GridUser
from .vocabulary import GRID_COMMANDS, check_command

__all__ = ["SimulatedClock", "SessionError", "ExecutedCommand", "GridRobot", "GridSelection",
           "GridSessionResult", "GridSession", "reference_poses"]


class SessionError(BcicoreError):
    """The simulated session's threads did not keep step (a handler hung or failed)."""


# ---------------------------------------------------------------------------------------
# Simulated time shared by the session loop and the robot's handler thread


class SimulatedClock:
    """Session time that the loop advances and that robot actions wait on.

    The session loop calls :meth:`advance`; an action in a bus worker calls
    :meth:`begin`, :meth:`sleep_until` (as a live robot would sleep while it walks) and
    :meth:`end`. :meth:`advance` returns only once every action has either finished or
    sleeps until a later time, so the loop and the handler move in lock step. It is the
    bus's clock too (``EventBus(clock=clock)``).

    Parameters
    ----------
    timeout : float
        Wall-clock seconds :meth:`advance` waits for a handler before raising
        :class:`SessionError` (a safety net against a hung handler, never a timing).
    """

    def __init__(self, timeout: float = 120.0):
        self._now = 0.0
        self._cond = threading.Condition()
        self._expected = 0  # handlers about to begin
        self._running = 0   # handlers running (not sleeping)
        self._wakes: list[float] = []
        self.timeout = float(timeout)

    def __call__(self) -> float:
        return self._now

    @property
    def now(self) -> float:
        """Session time (s)."""
        return self._now

    @property
    def idle(self) -> bool:
        """No handler runs, sleeps or is about to begin."""
        with self._cond:
            return self._expected == 0 and self._running == 0 and not self._wakes

    def expect(self) -> None:
        """A handler is about to begin (call before publishing its event)."""
        with self._cond:
            self._expected += 1

    def cancel(self) -> None:
        """The expected handler will not run (its event was dropped)."""
        with self._cond:
            self._expected -= 1
            self._cond.notify_all()

    def begin(self) -> None:
        """(handler thread) An expected handler starts."""
        with self._cond:
            self._expected = max(0, self._expected - 1)
            self._running += 1
            self._cond.notify_all()

    def end(self) -> None:
        """(handler thread) The handler is done."""
        with self._cond:
            self._running -= 1
            self._cond.notify_all()

    def sleep_until(self, t: float) -> None:
        """(handler thread) Wait until session time ``t``."""
        with self._cond:
            self._running -= 1
            self._wakes.append(t)
            self._cond.notify_all()
            while self._now < t:
                self._cond.wait()
            self._wakes.remove(t)
            self._running += 1

    def advance(self, t: float) -> None:
        """Move time to ``t`` (s) and wait until every handler has caught up."""
        deadline = _time.monotonic() + self.timeout
        with self._cond:
            self._now = max(self._now, float(t))
            self._cond.notify_all()
            while (self._expected > 0 or self._running > 0
                   or any(w <= self._now for w in self._wakes)):
                remaining = deadline - _time.monotonic()
                if remaining <= 0:
                    raise SessionError(
                        f"clock: a handler did not keep step within {self.timeout} s of "
                        f"wall time at session time {self._now:.2f} s")
                self._cond.wait(remaining)


# ---------------------------------------------------------------------------------------
# The robot: walking on the navigation plant, speech, gestures on the arm


# ---------------------------------------------------------------------------------------
# The session


@dataclass(frozen=True)
class GridSelection:
    """One selection of the detector (the payload of ``grid.selection`` events).

    Attributes
    ----------
    index : int
        Order among the session's selections, from 0.
    time : float
        Session time (s) of the decision.
    label : str
        The selected command.
    intended : str or None
        The command the user attended.
    repetitions : float
        Flashes scored for it, in repetitions (every row and column once = 1).
    duration : float
        Seconds from the start of its flashes to the decision.
    accepted : bool or None
        Filled in by the session: the robot took it (False: dropped, robot busy).
    """

    index: int
    time: float
    label: str
    intended: str | None
    repetitions: float
    duration: float
    accepted: bool | None = None

    @property
    def correct(self) -> bool:
        return self.label == self.intended


@dataclass
class GridSessionResult:
    """What a grid session measured (``to_dict`` for JSON).

    ``selections`` counts every detector selection (dropped ones included);
    ``accuracy`` is the fraction equal to the command the user attended;
    ``itr_bits_per_min`` is Wolpaw's bits per selection at that accuracy over 16 cells
    (:func:`bcicore.p300.stopping.wolpaw_bits`) times selections per minute of session
    time (pauses and robot time included).
    """

    completed: bool
    selections: int
    executed: int
    dropped_events: int
    ignored_while_paused: int
    accuracy: float
    repetitions_mean: float
    itr_bits_per_min: float
    time_s: float
    task_steps_done: int
    task_steps: int
    position_errors_m: list
    aborted_trials: int
    ignored_markers: int
    user_errors: int
    selection_log: list = field(repr=False, default_factory=list)
    robot_log: list = field(repr=False, default_factory=list)
    path: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 4)))

    def to_dict(self, logs: bool = False) -> dict:
        out = {k: v for k, v in asdict(self).items()
               if k not in ("selection_log", "robot_log", "path")}
        if logs:
            out["selection_log"] = [asdict(s) for s in self.selection_log]
            out["robot_log"] = [asdict(e) for e in self.robot_log]
        return out


class GridSession:
    """A simulated P300 grid session: stream -> detector -> bus -> robot, user in the loop.

    Parameters
    ----------
    stream : P300StreamSimulator
        :class:`~bcicore.simulate.p300_stream.SyntheticP300Stream` or
        :class:`~bcicore.simulate.p300_stream.ReplayP300Stream` on the session's grid.
    detector : P300StreamDetector or sequence of them
        One detector, or one per stream segment (cross-fitted classifiers for a replay:
        segment ``k`` of the recording is decoded by ``detector[k]``).
    robot : GridRobot
    user : GridUser
    task : GridTask, optional
        Judges completion (positions of the interactions and the end); None = the user
        finishing their commands is completion.
    layout : rows of str
        The flashed grid (default :data:`~bcicore_robot.grid_user.SESSION_GRID`); must
        be the detector's grid.
    pause : float
        Seconds between a selection and the next trial's first flash (feedback).
    chunk : float
        Seconds of EEG per loop step.
    max_time : float
        The session gives up after this many seconds of session time.
    bus : EventBus, optional
        Default: a new bus on the session's clock (closed by :meth:`run`).
    random_state : int, Generator or None
        Flash orders.
    """

    def __init__(self, stream: Any, detector: Any, robot: GridRobot, user: GridUser,
                 task: GridTask | None = None, layout: Sequence[Sequence[str]] = SESSION_GRID,
                 pause: float = 1.0, chunk: float = 0.1, max_time: float = 900.0,
                 bus: EventBus | None = None, clock: SimulatedClock | None = None,
                 random_state=None, reference: Sequence[tuple[float, float]] | None = None):
        cells = [c for row in layout for c in row]
        for c in cells:
            check_command(c)
        self.detectors = list(detector) if isinstance(detector, Sequence) else [detector]
        if not self.detectors:
            raise ValidationError("detector", "a P300StreamDetector or a non-empty list", [])
        for det in self.detectors:
            if tuple(det.classes_) != tuple(cells):
                raise ValidationError("detector", f"a detector on the layout's grid {cells}",
                                      list(det.classes_))
        if tuple(c for row in stream.grid.labels for c in row) != tuple(cells):
            raise ValidationError("stream", "a stream flashing the layout's grid",
                                  stream.grid.labels)
        if robot.gestures is not None:
            learned = set(robot.gestures.gestures())
            missing = [c for c in cells if GRID_COMMANDS[c].kind == "gesture"
                       and c not in learned]
            if missing:
                robot.gestures.version(missing[0])  # raises: no demonstrations / no model
        elif any(GRID_COMMANDS[c].kind == "gesture" for c in user.commands):
            raise ValidationError("robot", "a GridRobot with a GestureLibrary for the "
                                  "task's gestures", "gestures=None")
        for name, v in (("pause", pause), ("chunk", chunk), ("max_time", max_time)):
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ValidationError(name, "a positive number of seconds", v)
        self.stream, self.robot, self.user, self.task = stream, robot, user, task
        self.layout = tuple(tuple(r) for r in layout)
        self.pause, self.max_time = float(pause), float(max_time)
        self.n_chunk = max(1, int(round(chunk * stream.sfreq)))
        self.clock = clock if clock is not None else SimulatedClock()
        self._own_bus = bus is None
        self.bus = bus if bus is not None else EventBus(clock=self.clock)
        self.robot.bus = self.bus
        self.rng = np.random.default_rng(random_state)
        self.reference = None if reference is None else [tuple(p) for p in reference]
        self._scheduled: list[tuple[float, Callable[[GridSession], Any]]] = []
        self.events: list[Event] = []
        self.selections: list[GridSelection] = []
        self.task_poses: list[tuple[float, float]] = []
        self._n_codes = len(stream.grid.informative_codes)

    def schedule(self, time: float, callback: Callable[[GridSession], Any]) -> None:
        """Call ``callback(session)`` once session time reaches ``time`` (s), between chunks
        (e.g. to retrain a gesture while the session runs)."""
        self._scheduled.append((float(time), callback))
        self._scheduled.sort(key=lambda tc: tc[0])

    # -- the robot's side of the bus (runs in the bus worker thread)
    def _on_selection(self, event: Event) -> None:
        self.clock.begin()
        try:
            entry = self.robot.execute(event.payload.label, self.clock.now)
            self.clock.sleep_until(entry.time + entry.duration)
        finally:
            self.clock.end()

    def _record(self, event: Event) -> None:
        self.events.append(event)

    # -- the loop
    def run(self) -> GridSessionResult:
        """Run until the user's task is done (and the robot idle), ``max_time`` or the
        end of a replayed recording."""
        robot_sub = self.bus.subscribe("grid.selection", self._on_selection, policy="drop",
                                       name="robot")
        log_sub = self.bus.subscribe("*", self._record, policy="queue", maxsize=100000,
                                     name="log")
        stream, sfreq = self.stream, self.stream.sfreq
        in_trial, next_trial_at = False, 0.0
        det = self.detectors[0]
        offset, segment, trial_start, intended = 0, 0, 0.0, None
        sent: list[int] = []
        self.aborted_trials = 0
        try:
            while True:
                t = stream.n_samples / sfreq
                while self._scheduled and self._scheduled[0][0] <= t:
                    self._scheduled.pop(0)[1](self)
                if self.user.done and not in_trial and self.clock.idle:
                    break
                if t >= self.max_time or getattr(stream, "exhausted", False):
                    break
                if not in_trial and t >= next_trial_at and not self.user.done:
                    intended = self.user.intended
                    stream.attend(intended)
                    segment = int(getattr(stream, "segment", 0))
                    det = self.detectors[min(segment, len(self.detectors) - 1)]
                    det.reset()
                    offset, sent, trial_start = stream.n_samples, [], t
                    stream.start_trial(det.n_repetitions, random_state=self.rng)
                    in_trial = True
                chunk, events = stream.read(self.n_chunk)
                decisions = []
                if in_trial and chunk.shape[1]:
                    ev = [StreamEvent(s - offset, c) for s, c in events]
                    sent += [e.sample for e in ev if isinstance(e.code, int | np.integer)]
                    decisions = det.update(chunk, ev)
                t = stream.n_samples / sfreq
                self.clock.advance(t)
                self._check_robot(robot_sub)
                if in_trial and not decisions and (
                        int(getattr(stream, "segment", 0)) != segment
                        or (not stream.trial_active and sent
                            and stream.n_samples - offset - sent[-1] > det.n_times + sfreq)):
                    in_trial = False  # lost: the segment changed, or no decision came
                    self.aborted_trials += 1
                    stream.stop_trial()
                    continue
                if decisions:
                    in_trial = False
                    stream.stop_trial()
                    next_trial_at = t + self.pause
                    last = int(round(decisions[0].time * sfreq))
                    n_scored = sum(s + det.n_times - 1 <= last for s in sent)
                    sel = GridSelection(len(self.selections), t, str(decisions[0].label),
                                        intended, n_scored / self._n_codes, t - trial_start)
                    self._deliver(sel, robot_sub)
            self.clock.advance(math.inf)  # release an action still running at the end
        finally:
            if self._own_bus:
                self.bus.close()
            else:
                robot_sub.cancel()
                log_sub.cancel()
        return self._result(robot_sub.dropped)

    def _check_robot(self, sub: Any) -> None:
        if self.clock.idle:
            sub.wait_idle(self.clock.timeout)  # the worker has returned: not busy any more
        if sub.errors:
            raise sub.last_error

    def _deliver(self, sel: GridSelection, sub: Any) -> None:
        dropped = sub.dropped
        n_log = len(self.robot.log)
        self.clock.expect()
        self.bus.publish("grid.selection", sel, time=sel.time)
        accepted = sub.dropped == dropped
        if not accepted:
            self.clock.cancel()
        else:
            self.clock.advance(sel.time)  # the robot starts now (and is then asleep)
            self._check_robot(sub)
        self.selections.append(GridSelection(**{**asdict(sel), "accepted": accepted}))
        executed = None
        if accepted and len(self.robot.log) > n_log and self.robot.log[-1].carried_out:
            executed = self.robot.log[-1]
        before = self.user.progress
        self.user.observe(None if executed is None else executed.command)
        if executed is not None and self.user.progress > before:
            self.task_poses.append((executed.x, executed.y))

    # -- results
    def _result(self, dropped: int) -> GridSessionResult:
        sels = self.selections
        n = len(sels)
        acc = float(np.mean([s.correct for s in sels])) if n else 0.0
        t_end = self.stream.n_samples / self.stream.sfreq
        n_cells = sum(len(r) for r in self.layout)
        itr = wolpaw_bits(n_cells, acc) * n / (t_end / 60.0) if n and t_end > 0 else 0.0
        errors = self._position_errors()
        done = self.user.done
        tol = self.task.tolerance if self.task is not None else math.inf
        completed = bool(done and (not errors or max(errors) <= tol))
        return GridSessionResult(
            completed=completed, selections=n,
            executed=sum(e.carried_out for e in self.robot.log),
            dropped_events=int(dropped),
            ignored_while_paused=sum(not e.carried_out for e in self.robot.log),
            accuracy=acc,
            repetitions_mean=float(np.mean([s.repetitions for s in sels])) if n else 0.0,
            itr_bits_per_min=float(itr), time_s=float(t_end),
            task_steps_done=self.user.progress, task_steps=len(self.user.commands),
            position_errors_m=errors, aborted_trials=self.aborted_trials,
            ignored_markers=sum(d.n_ignored_events for d in self.detectors),
            user_errors=self.user.n_errors, selection_log=list(sels),
            robot_log=list(self.robot.log), path=np.array(self.robot.path).reshape(-1, 4))

    def _position_errors(self) -> list:
        """Distance (m) between where each task step ran and where an error-free run
        puts it, plus the final position (needs ``reference``)."""
        if self.reference is None:
            return []
        pts = list(self.task_poses)
        if self.user.done:
            pts.append(tuple(self.robot.plant.position))
        return [float(math.dist(p, r)) for p, r in zip(pts, self.reference, strict=False)]


def reference_poses(robot_factory: Callable[[], GridRobot], commands: Sequence[str],
                    ) -> list[tuple[float, float]]:
    """Where an error-free run is at each task command, and at the end (m).

    ``robot_factory`` builds a fresh robot like the session's (gestures are not played:
    only walks and turns move it).
    """
    robot = robot_factory()
    robot.gestures = None
    out = []
    for c in commands:
        x, y = robot.plant.position
        out.append((float(x), float(y)))
        if GRID_COMMANDS[c].kind in ("walk", "turn"):
            robot.execute(c)
    x, y = robot.plant.position
    out.append((float(x), float(y)))
    return out

