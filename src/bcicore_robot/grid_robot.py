"""The grid robot: carries out the 4x4 grid's commands on a walking, speaking, gesturing
humanoid, and cuts the command under way at a safety stop.

:class:`GridRobot` walks on a :class:`~bcicore_robot.plants.navigation.HomePlant`,
speaks (:mod:`bcicore_robot.speech`) or plays a learned gesture
(:class:`~bcicore_robot.gestures.GestureLibrary`); each command's moves are simulated to
their end when it arrives, and :attr:`GridRobot.path` logs the poses they pass in the
caller's time, so a drawing (or a safety stop) can find the pose at any moment.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from bcicore.errors import ValidationError
from bcicore.interface.events import EventBus

from .plants.navigation import PHYSICS_DT, HomePlant
from .speech import UTTERANCES, Speaker
from .vocabulary import GRID_COMMANDS, GRID_VOCABULARY, check_command

__all__ = ["ExecutedCommand", "GridRobot"]


@dataclass(frozen=True)
class ExecutedCommand:
    """One command that reached the robot.

    Attributes
    ----------
    time : float
        Session time (s) it arrived.
    command : str
    carried_out : bool
        False when the robot ignored it (paused).
    duration : float
        Seconds the robot was busy with it.
    x, y, heading : float
        Robot pose (m, m, rad) when it arrived.
    note : str
        What was done (utterance text, gesture version, ...).
    cancelled : bool
        A safety stop cut it (``duration`` is then the seconds it ran).
    """

    time: float
    command: str
    carried_out: bool
    duration: float
    x: float
    y: float
    heading: float
    note: str = ""
    cancelled: bool = False


class GridRobot:
    """Carries out grid commands: walks on a HomePlant, speaks, gestures with the arm.

    The plant walks only forwards, so a backward walk and a side-step turn on the spot,
    walk and turn back (the pose afterwards is that of a NAO's backward or sideways
    walk). Turns are relative to the *desired* heading, so that turns undone by their
    opposites restore the heading exactly.

    It is a :class:`bcicore.protocols.CommandedPlant` whose commands are the grid's
    labels (:data:`bcicore_robot.vocabulary.GRID_COMMANDS`): :meth:`apply` carries a
    command out at once (its moves simulated to their end, as :meth:`execute` does for
    the session), :attr:`time` is the caller's clock, and :meth:`step` advances it,
    the plant catching up once the moves it ran ahead with are over.

    Parameters
    ----------
    plant : HomePlant
        Stopped at the start by the robot (it walks only while a walk runs).
    gestures : GestureLibrary, optional
        Needed for gesture commands.
    speaker : Speaker, optional
    step_length, side_step : float
        Metres of ``@FWRD``/``@BACK`` and of ``@LEFT``/``@RGHT``.
    bus : EventBus, optional
        Utterances (``robot.utterance``) and gestures (``robot.gesture``) are published on it.
    clock : callable, optional
        Session time for the path log (default: plant time).
    """

    def __init__(self, plant: HomePlant, gestures: Any = None, speaker: Speaker | None = None,
                 step_length: float = 0.6, side_step: float = 0.3, bus: EventBus | None = None,
                 clock: Callable[[], float] | None = None):
        if not isinstance(plant, HomePlant):
            raise ValidationError("plant", "a HomePlant", type(plant).__name__)
        for name, v in (("step_length", step_length), ("side_step", side_step)):
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ValidationError(name, "a positive distance (m)", v)
        if gestures is not None and not (callable(getattr(gestures, "gestures", None))
                                         and callable(getattr(gestures, "reproduce", None))):
            raise ValidationError("gestures", "None or a GestureLibrary (gestures(), "
                                  "reproduce(name))", gestures)
        if speaker is not None and not callable(getattr(speaker, "say", None)):
            raise ValidationError("speaker", "None or a Speaker (say(text, time))", speaker)
        self.plant = plant
        self.gestures = gestures
        self.speaker = speaker if speaker is not None else Speaker()
        self.step_length = float(step_length)
        self.side_step = float(side_step)
        self.bus = bus
        self.paused = False
        self.log: list[ExecutedCommand] = []
        self.gesture_plays: list[Any] = []
        self._t0 = 0.0
        plant.apply("stop")
        self.path: list[tuple[float, float, float, float]] = []
        self._mark()
        self._clock = 0.0  # the Plant protocol's time (apply/step)
        self._plant_start = plant.time

    # -- the Plant protocol (bcicore.protocols.CommandedPlant)
    #: Grid labels are its commands; the menu's walks and turns are grid commands.
    vocabulary = GRID_VOCABULARY

    @property
    def commands(self) -> tuple[str, ...]:
        """The grid commands it carries out without a gesture library."""
        return tuple(c for c, spec in GRID_COMMANDS.items() if spec.kind != "gesture")

    @property
    def time(self) -> float:
        """Seconds since construction on the caller's clock (advanced by :meth:`step`)."""
        return self._clock

    @property
    def position(self) -> np.ndarray:
        """Robot centre (m), shape (2,)."""
        return self.plant.position

    @property
    def room(self) -> Any:
        """The plant's room (what the page's top view draws)."""
        return self.plant.room

    @property
    def heading(self) -> float:
        """Current heading (rad)."""
        return self.plant.heading

    def apply(self, command: str) -> None:
        """Carry out grid command ``command`` now (:meth:`execute` at :attr:`time`)."""
        self.execute(command, self._clock)

    def step(self, dt: float) -> None:
        """Advance :attr:`time` by ``dt`` s; the plant steps up to it unless a command's
        moves already took it further."""
        if isinstance(dt, bool) or not isinstance(dt, int | float) or not math.isfinite(dt) \
                or dt < 0:
            raise ValidationError("dt", "a non-negative finite number of seconds", dt)
        self._clock += float(dt)
        lag = self._plant_start + self._clock - self.plant.time
        if lag > 0:
            self.plant.step(lag)
            self._mark()

    # -- helpers
    def _mark(self) -> None:
        x, y = self.plant.position
        self.path.append((self._t0 + self.plant.time, float(x), float(y), self.plant.heading))

    def _run(self, seconds: float) -> None:
        end = self.plant.time + seconds
        while self.plant.time < end - 1e-9:
            self.plant.step(min(0.1, end - self.plant.time))
            self._mark()

    def _turn_to(self, heading: float) -> None:
        self.plant.steer(heading)
        for _ in range(int(10.0 / PHYSICS_DT)):  # a half turn takes 2 s at pi/2 rad/s
            if self.plant.heading == self.plant.desired_heading:
                break
            self.plant.step(PHYSICS_DT)
        self._mark()

    def _walk(self, distance: float, direction: float = 0.0) -> None:
        base = self.plant.desired_heading
        if direction:
            self._turn_to(base + direction)
        self.plant.apply("go")
        self._run(distance / self.plant.speed)
        self.plant.apply("stop")
        if direction:
            self._turn_to(base)

    # -- commands
    def execute(self, command: str, time: float = 0.0) -> ExecutedCommand:
        """Carry out ``command`` arriving at session time ``time``; returns the log entry.

        Raises
        ------
        ValidationError
            For a command that is not a grid command, or a gesture the library cannot
            play (no demonstrations, not learned).
        """
        spec = check_command(command)
        x, y = self.plant.position
        pose = (float(x), float(y), self.plant.heading)
        self._t0 = float(time) - self.plant.time
        self._mark()  # stood here until now: the drawing does not glide from the last pose
        if self.paused and command != "RESUM":
            entry = ExecutedCommand(float(time), command, False, 0.0, *pose, "ignored (paused)")
            self.log.append(entry)
            return entry
        start = self.plant.time
        duration, note = 0.0, ""
        if spec.kind == "walk":
            sign = {"@FWRD": (1.0, 0.0), "@BACK": (1.0, math.pi), "@LEFT": (0.0, math.pi / 2),
                    "@RGHT": (0.0, -math.pi / 2)}[command]
            self._walk(self.step_length if sign[0] else self.side_step, sign[1])
        elif spec.kind == "turn":
            turn = self.plant.turn_angle if command == "@TRNL" else -self.plant.turn_angle
            self._turn_to(self.plant.desired_heading + turn)
        elif spec.kind == "speech":
            utt = self.speaker.say(UTTERANCES[command], time)
            duration, note = utt.duration, utt.text
            if self.bus is not None:
                self.bus.publish("robot.utterance", utt, time=float(time))
            if self.gestures is not None and command in self.gestures.gestures():
                duration = max(duration, self._gesture(command, time))
                note += f" + gesture v{self.gesture_plays[-1].version}"
        elif spec.kind == "gesture":
            duration = self._gesture(command, time)
            note = f"v{self.gesture_plays[-1].version}"
        elif command == "PAUSE":
            self.paused, duration, note = True, 0.3, "paused"
        elif command == "RESUM":
            note = "resumed" if self.paused else "not paused: nothing to resume"
            self.paused, duration = False, 0.3
        else:  # CPOSE
            duration, note = 1.0, "arm to rest posture"
        duration = max(duration, self.plant.time - start)
        entry = ExecutedCommand(float(time), command, True, float(duration), *pose, note)
        self.log.append(entry)
        return entry

    def pose_at(self, time: float) -> tuple[float, float, float]:
        """The pose (m, m, rad) at session time ``time`` along :attr:`path` (the moves of a
        command are simulated to their end on arrival: this is where it is meanwhile)."""
        path, t = self.path, float(time)
        times = [p[0] for p in path]
        j = int(np.searchsorted(times, t, side="right"))
        if j == 0 or j == len(path):
            _, x, y, h = path[0] if j == 0 else path[-1]
            return float(x), float(y), float(h)
        (t0, x0, y0, h0), (t1, x1, y1, h1) = path[j - 1], path[j]
        a = 0.0 if t1 <= t0 else min(1.0, (t - t0) / (t1 - t0))
        return (x0 + a * (x1 - x0), y0 + a * (y1 - y0),
                h0 + a * math.remainder(h1 - h0, math.tau))

    def cancel(self, time: float) -> ExecutedCommand | None:
        """A safety stop at session time ``time`` cuts the command under way: the robot
        stands at the pose it had reached (:meth:`pose_at`), facing where it faced, the
        path ends there and the command's log entry is marked ``cancelled`` with the
        seconds it ran. Returns that entry; None when no command was under way, or it
        was ``PAUSE``/``RESUM`` (nothing changes). Speech already said and a gesture's
        record stay as they were."""
        if isinstance(time, bool) or not isinstance(time, int | float) \
                or not math.isfinite(time):
            raise ValidationError("time", "a finite session time (s)", time)
        t = float(time)
        last = self.log[-1] if self.log else None
        if last is None or not last.carried_out or last.cancelled \
                or last.command in ("PAUSE", "RESUM") \
                or not last.time <= t < last.time + last.duration:
            return None  # (a pause or resume took effect at once: nothing to cut)
        x, y, h = self.pose_at(t)
        self.path = [p for p in self.path if p[0] < t] + [(t, x, y, h)]
        self.plant.place(x, y, h)
        self._t0 = t - self.plant.time  # the path's clock: session time at the plant's
        self._plant_start = self.plant.time - self._clock  # step() catches up from here
        entry = replace(last, duration=t - last.time, cancelled=True,
                        note=(f"{last.note}; " if last.note else "")
                        + f"cancelled by a safety stop after {t - last.time:.2f} s")
        self.log[-1] = entry
        return entry

    def _gesture(self, name: str, time: float) -> float:
        if self.gestures is None:
            raise ValidationError("gestures", f"a GestureLibrary to play {name!r}", None)
        play = self.gestures.reproduce(name)  # newest model version: retraining applies
        self.gesture_plays.append(play)
        if self.bus is not None:
            self.bus.publish("robot.gesture", play, time=float(time))
        return float(play.duration)
