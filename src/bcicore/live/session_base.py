"""What the live sessions (SSVEP menu, P300 grid) share: the safety rules, the event log,
the runner, the run loop and the replay of a recording.

:class:`SessionBase` is the common part of :class:`~bcicore.live.session.LiveSession` and
:class:`~bcicore.live.session_p300.LiveP300Session`. A subclass sets ``world``,
``screens`` (with ``emergency``, ``halt(reason) -> Update`` and ``resume()``),
``server`` and ``detector`` before the page is served, and steps the world from the
page server's thread, calling :meth:`_check_safety` first.

Safety (checked every world step, before the world moves): the robot stops, the page
says why, and the world stands still while no decision arrived for ``stall`` s, the
decisions' windows were bad for more than ``quality`` s, no controlling tab is
connected (or it lost the focus or was hidden), or Escape was pressed; it resumes only
on a selection (:meth:`_resume_on_selection`).

:func:`replay_decisions` runs a recording's samples (and its markers, for a detector that
needs them) through a saved decoder in the live runner and compares the decisions with
those the session logged.
"""

from __future__ import annotations

import json
import logging
import math
import threading
import time
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np

from .._validation import check_int
from ..persistence import load_decoder
from ..stream.recording import (
    read_chunks,
    read_events,
    read_markers,
    read_recording,
    read_timestamps,
)
from ..stream.runner import OnlineRunner
from ..stream.sources import Marker

__all__ = ["SessionBase", "SessionPlant", "replay_decisions", "RecordedMarkers",
           "DROPPED_MARKERS", "percentiles", "Heartbeat"]

logger = logging.getLogger("bcicore.live")


def percentiles(values: list[float]) -> dict[str, float | None]:
    """p50 and p99 of the finite ``values`` (None when there are none)."""
    v = np.asarray([x for x in values if x == x], dtype=float)
    if not v.size:
        return {"p50": None, "p99": None, "n": 0}
    return {"p50": float(np.percentile(v, 50)), "p99": float(np.percentile(v, 99)),
            "n": int(v.size)}


class Heartbeat:
    """A source whose every chunk read is handed to ``on_chunk(x)`` first (a session's
    EEG liveness and sample check, for detectors that decide seldom)."""

    def __init__(self, source: Any, on_chunk: Callable[[np.ndarray], None]):
        self.source, self.on_chunk = source, on_chunk

    def read(self, timeout: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        x, ts = self.source.read(timeout=timeout)
        if np.size(x):
            self.on_chunk(np.asarray(x))
        return x, ts

    def __getattr__(self, name: str) -> Any:  # sfreq, ch_names, reconnect, ...
        return getattr(self.source, name)

    def close(self) -> None:
        self.source.close()


class SessionPlant:
    """What the page server steps and draws: the session's world plant, stepped by the
    session (its ``_tick``: the safety check, then the world), everything else the
    plant's own."""

    def __init__(self, session: SessionBase):
        self._session = session

    def step(self, dt: float) -> None:
        try:
            self._session._tick(dt)
        except Exception as exc:  # the world's own bug: the robot stops, the page says why
            self._session._world_failed(exc)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._session.world.plant, name)


class SessionBase:
    """The shared part of a live session (see the module)."""

    #: What a stall is the absence of (the SSVEP detector decides every hop).
    stall_what = "a decision"

    world: Any
    screens: Any
    server: Any
    detector: Any

    def _init_base(self, source: Any, recorder: Any, markers: Any, stall: float,
                   quality: float) -> None:
        self.source, self.recorder, self.markers = source, recorder, markers
        self.stall, self.quality = float(stall), float(quality)
        self.halted: str | None = None
        self._was_walking = False
        self._last_eeg: float | None = None
        self._bad_since: float | None = None
        self._seen_controller = False
        self._next_pose = 0.0
        self.n_decisions = 0
        self.n_selections = 0
        self.n_halts = 0
        self.sample_to_command: list[float] = []  # s: newest sample -> selection posted
        self.selections: list[dict[str, Any]] = []
        self._n_trials = 0
        self._trial_selections = 0
        self._stop = threading.Event()
        self._complete = False  # run() ended because what it was asked for was done
        self._runner: Any = None

    # ------------------------------------------------------------------ runner thread
    def _log(self, stream: str, payload: Any, t: float | None = None) -> None:
        if self.recorder is not None:
            try:
                self.recorder.log(stream, payload, time=t)
            except Exception:  # a closed recorder (the end): the session still stops
                logger.debug("event %s not recorded", stream)

    def _note_decision(self, live: Any) -> float:
        """Count and log one decision (EEG alive, window quality); returns the time."""
        now = time.monotonic()
        self._last_eeg = now
        self.n_decisions += 1
        scores = np.asarray(live.scores, dtype=float)
        if np.isfinite(scores).all():
            self._bad_since = None
        elif self._bad_since is None:
            self._bad_since = now
        self._log("decisions", {"time": live.time, "label": live.label,
                                "confident": bool(live.confident), "segment": live.segment,
                                "timestamp": live.timestamp, "scores": scores},
                  live.timestamp)
        return now

    # ------------------------------------------------------------------ server thread
    def _resume_on_selection(self, label: Any) -> None:
        """A selection resumes after a safety stop (the robot walks again if it did)."""
        if self.halted is not None:
            self._log("safety", {"event": "resumed", "after": self.halted,
                                 "selection": label})
            self.halted = None
            self.screens.resume()
            self.world.resume(self._was_walking)

    def _halt(self, reason: str) -> None:
        if self.halted is None:  # a new stop: what the robot did before it
            self.n_halts += 1
            self._was_walking = bool(self.world.walking)
        self.halted = reason
        self.world.halt()
        self._log("safety", {"event": "stopped", "reason": reason,
                             "pose": self.world.pose()})
        logger.warning("robot stopped: %s", reason)
        self.server.push(self.screens.halt(reason))

    def _world_failed(self, exc: BaseException) -> None:
        """A step of the world raised: a safety stop that says so (the page server would
        otherwise stop stepping, and the robot would stand without a word); a selection
        resumes it as any stop."""
        logger.error("the robot's world failed", exc_info=exc)
        self._halt(f"the robot's world failed ({type(exc).__name__}: {exc})"[:300])

    def _safety(self) -> str | None:
        now = time.monotonic()
        if self.screens.emergency:
            self.screens.emergency = False
            return "emergency key"
        if self._last_eeg is not None and now - self._last_eeg > self.stall:
            return f"EEG stalled ({now - self._last_eeg:.1f} s without {self.stall_what})"
        if self._bad_since is not None and now - self._bad_since > self.quality:
            return f"EEG quality failed for {now - self._bad_since:.1f} s"
        state = self.server.controller_state()
        if state["connected"]:
            self._seen_controller = True
        if self._seen_controller and not state["connected"]:
            return "the controlling tab closed"
        if state["connected"] and not state["focused"]:
            return "the controlling tab lost focus"
        return None

    def _tick(self, dt: float) -> None:
        """The page server's plant step (``SessionPlant``): each session's own."""
        raise NotImplementedError

    def _check_safety(self) -> bool:
        """Stop the robot for a new reason (or log a new one while stopped); True while
        it stands (the world must not move)."""
        reason = self._safety()
        if reason is not None and reason.split(" (")[0] != (self.halted or "").split(" (")[0]:
            self._halt(reason)
        return self.halted is not None

    def _note_trials(self) -> bool:
        """Log a trial the world ended (with its selections); True when one did."""
        if len(self.world.trials) == self._n_trials:
            return False
        self._n_trials = len(self.world.trials)
        trial = self.world.trials[-1]
        trial["selections"] = self.n_selections - self._trial_selections
        self._trial_selections = self.n_selections
        self._log("trials", trial)
        return True

    def _log_pose(self) -> None:
        now = time.monotonic()
        if now >= self._next_pose:
            self._next_pose = now + 0.5
            self._log("poses", self.world.pose())

    # ------------------------------------------------------------------ running
    def _on_decision(self, live: Any) -> None:  # pragma: no cover - the subclasses'
        raise NotImplementedError

    def start(self) -> str:
        """Serve the page and start the runner; returns the page's address."""
        url = self.server.start()
        source = self.source if self.recorder is None else self.recorder.tee(self.source)
        markers = self.markers
        if markers is not None and self.recorder is not None:
            markers = self.recorder.tee_markers(markers)
        self._runner = OnlineRunner(self._runner_source(source), self.detector,
                                    self._on_decision, markers=self._runner_markers(markers))
        if self.recorder is not None:  # the markers the detector never got: the replay's
            self.recorder.attach(self._runner.bus, {"bci.marker_dropped": DROPPED_MARKERS})
        self._runner.start()
        return url

    def _runner_source(self, source: Any) -> Any:
        """The EEG source the runner reads (the recorded one, or what it becomes)."""
        return source

    def _runner_markers(self, markers: Any) -> Any:
        """The marker source the runner reads (the recorded one, or what it becomes)."""
        return markers

    def run(self, duration: float | None = None,
            until: Callable[[Any], bool] | None = None) -> None:
        """Wait ``duration`` s (None: until :meth:`stop`) or until ``until(self)``."""
        end = math.inf if duration is None else time.monotonic() + float(duration)
        while not self._stop.is_set() and time.monotonic() < end:
            if until is not None and until(self):
                self._complete = True  # what was asked is done: no trial is cut short
                break
            if self._runner is not None and not self._runner.running:
                logger.warning("the runner ended (the stream is gone for good)")
                break
            self._stop.wait(0.1)

    def stop(self) -> None:
        self._stop.set()

    def _close_runner(self) -> dict[str, Any]:
        """Stop the runner and the page server; the figures both sessions report."""
        if self._runner is not None:
            self._runner.stop()
            try:
                self._runner.join(5.0)
            except Exception:
                logger.exception("the runner ended with an error")
        paint = [r["painted_ms"] for r in list(self.server.latencies)
                 if r.get("source") == "selection" and "painted_ms" in r]
        self.server.stop()  # the world stands from here: no tick moves it
        if not self._complete:
            try:
                if self.world.cut_trial("session ended"):
                    self._note_trials()  # the trial the session's end cut short counts too
            except Exception:  # a broken world must not cost the session's figures
                logger.exception("the trial the session's end cut short is not recorded")
        s2c = 1e3 * np.asarray([v for v in self.sample_to_command if math.isfinite(v)])
        return {"decisions": self.n_decisions, "selections": self.n_selections,
                "halts": self.n_halts, "trials": list(self.world.trials),
                "sample_to_command_ms": s2c.tolist(), "command_to_paint_ms": paint}


class RecordedMarkers:
    """Markers of a recording as a marker source: all of them at the first read (the
    runner places each on its sample as the samples come)."""

    def __init__(self, markers: Iterable[Marker]):
        self._markers = list(markers)

    def read(self, timeout: float | None = 0.0) -> list[Marker]:
        out, self._markers = self._markers, []
        return out

    def close(self) -> None:
        self._markers = []


#: The event stream of a session's recording with the markers its runner dropped (late,
#: or on no sample it fed the detector): ``{"topic", "data": {"timestamp", "code", "why"}}``.
DROPPED_MARKERS = "dropped_markers"


def _marker_key(timestamp: Any, code: Any) -> tuple[float, str]:
    # a recorded code is JSON: a (schedule, code) pair comes back as a list
    return float(timestamp), json.dumps(code, default=str)


class _AsLive:
    """The recorded markers as the live runner got them: those it dropped left out (they
    came too late live, and would come in time here), each of the others with the chunk
    it came with (``fed``: the samples recorded when it came; at once when unknown)."""

    def __init__(self, markers: Any, dropped: set[tuple[float, str]],
                 fed: dict[float, int]):
        self.markers, self.dropped, self.fed = markers, dropped, fed
        self.now = 0  # samples fed to the replay's runner, this chunk included
        self._held: list[Marker] = []

    def read(self, timeout: float | None = 0.0) -> list[Marker]:
        self._held += [m for m in self.markers.read(timeout=timeout)
                       if _marker_key(m.timestamp, m.code) not in self.dropped]
        due = [m for m in self._held if self.fed.get(float(m.timestamp), 0) <= self.now]
        self._held = [m for m in self._held if self.fed.get(float(m.timestamp), 0) > self.now]
        return due

    def close(self) -> None:
        self.markers.close()


def replay_decisions(folder, decoder, chunk: int | None = None, markers: Any = None,
                     detector: Callable[[Any], Any] | None = None) -> dict[str, Any]:
    """Run a session's recording through ``decoder`` and compare with its live decisions.

    The recorded samples go through an :class:`~bcicore.stream.runner.OnlineRunner`
    (its quality hold and gap handling included) with their recorded time stamps, in
    the chunks the live reader got (``eeg_chunks.i8``; ``chunk`` samples at a time when
    ``chunk`` is given or the recording has no chunk record), and ``markers`` (a marker
    source, e.g. :class:`RecordedMarkers`) when the detector needs them: each with the
    chunk it came with live (its ``fed`` in ``markers.jsonl``), less those the live
    runner dropped (the :data:`DROPPED_MARKERS` events). A detector whose output depends
    on how the samples and markers came (the P300 detector drops the flashes shown
    before the chunk that gave a decision; a marker that came late is placed late) is
    then given what it was given live: after a stalled process read a backlog in one
    chunk, 8-sample chunks gave other decisions. ``detector(saved_detector)`` may wrap
    the saved detector as the session did.

    Returns
    -------
    dict
        ``n_live``, ``n_replay``, ``matches`` (same number, and every decision with the
        same time, segment, label and confidence), ``first_mismatch`` (index or None),
        and ``replayed``: the replayed decisions (label, time, confident).
    """
    raw = read_recording(folder)
    data, stamps = raw.get_data(), read_timestamps(folder)
    saved = load_decoder(decoder, sfreq=float(raw.info["sfreq"]), ch_names=raw.ch_names)
    det = saved.detector if detector is None else detector(saved.detector)

    class _Recorded:
        sfreq = float(raw.info["sfreq"])
        ch_names = list(raw.ch_names)

        def read(self, timeout=None):  # never read: the replay calls process()
            raise NotImplementedError

        def close(self):
            pass

    got: list[Any] = []
    n = min(data.shape[1], stamps.size)
    ends = None if chunk is not None else read_chunks(folder)
    if ends is None or ends.size == 0:
        step = 8 if chunk is None else check_int(chunk, "chunk", 1)
        ends = np.arange(step, n + step, step).clip(max=n)
    ends = np.unique(np.append(ends[(ends > 0) & (ends < n)], n))
    fed: dict[float, int] = {}
    for m in read_markers(folder):
        if isinstance(m.get("fed"), int) and chunk is None:
            ts = float(m["timestamp"])
            fed[ts] = min(fed.get(ts, m["fed"]), m["fed"])
    dropped = {_marker_key(e["payload"]["data"]["timestamp"], e["payload"]["data"]["code"])
               for e in read_events(folder, DROPPED_MARKERS)}
    as_live = None if markers is None else _AsLive(markers, dropped, fed)
    runner = OnlineRunner(_Recorded(), det, got.append, markers=as_live)
    a = 0
    for b in ends.tolist():
        if as_live is not None:
            as_live.now = b
        runner.process(data[:, a:b], stamps[a:b])
        a = b
    runner.close()
    live = [e["payload"] for e in read_events(folder, "decisions")]

    def key(time_: float, segment: int, label: Any, confident: bool) -> tuple:
        lab = None if label is None else (label if isinstance(label, str)
                                          else round(float(label), 6))
        return (round(float(time_), 6), int(segment), lab, bool(confident))

    want = [key(d["time"], d["segment"], d["label"], d["confident"]) for d in live]
    have = [key(d.time, d.segment, d.label, d.confident) for d in got[:len(want)]]
    mismatch = next((i for i, (x, y) in enumerate(zip(want, have)) if x != y), None)
    if mismatch is None and len(have) < len(want):
        mismatch = len(have)
    return {"n_live": len(want), "n_replay": len(got), "matches": mismatch is None and
            len(want) > 0, "first_mismatch": mismatch,
            "replayed": [{"label": d.label, "time": d.time, "confident": bool(d.confident)}
                         for d in got]}
