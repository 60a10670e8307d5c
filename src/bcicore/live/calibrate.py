"""The SSVEP calibration run: cued trials on the page, recorded as they arrive.

:class:`CalibrationProtocol` says what is run (defaults: the ssvep-exo protocol, 8 trials
per class of 13, 17, 21 Hz and rest, 5 s of flicker, 3 s of pause). :func:`run_trials`
paces the trials on the page (:class:`~bcicore.app.calibration.CalibrationScreens`)
while a background thread records the EEG source and the marker stream
(:class:`~bcicore.stream.recorder.Recorder`): the driver publishes each trial's cue and
its own flicker time as LSL markers (``{"kind": "cue", ...}``, ``{"kind": "flicker",
...}``), the page publishes the frame-exact flicker onset (``ssvep_start`` with the
trial's screen number) and end. :func:`calibration_trials` reads the trials back from the
recording folder: the page's onset where it arrived, the driver's otherwise.

Failure behaviour: an EEG stream that stalls (the amplifier unplugged) ends the run at
the next phase with the trials complete so far (:class:`CalibrationResult`,
``stopped="eeg stalled: ..."``); Ctrl-C ends it the same way (``stopped="interrupted"``);
in both cases the recording is closed and readable.
"""

from __future__ import annotations

import json
import logging
import math
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._validation import check_int, check_positive
from ..app.markers import clock as server_clock
from ..errors import StreamTimeoutError, ValidationError
from ..stream.recording import read_markers, read_timestamps

__all__ = ["CalibrationProtocol", "CalibrationResult", "run_trials", "drive_trials",
           "calibration_trials", "marker_code", "recording_sfreq", "Trials",
           "check_seconds", "sleep_unless", "show_cue"]

logger = logging.getLogger("bcicore.live")


@dataclass
class CalibrationProtocol:
    """What a calibration runs.

    Parameters
    ----------
    freqs : tuple of float
        Tile frequencies (Hz), one class each.
    n_per_class : int
        Trials per class (rest included when ``rest``).
    rest : bool
        Rest trials (look at the fixation cross) as a class of their own.
    duration, pause, cue : float
        Seconds of flicker, of pause after it, and of the cue before it.
    random_state : int
        Seeds the trial order (classes shuffled in blocks: every block of one trial
        per class holds each class once).
    """

    freqs: tuple[float, ...] = (13.0, 17.0, 21.0)
    n_per_class: int = 8
    rest: bool = True
    duration: float = 5.0
    pause: float = 3.0
    cue: float = 1.0
    random_state: int = 0

    def __post_init__(self):
        self.freqs = tuple(float(f) for f in self.freqs)
        if not self.freqs or not all(math.isfinite(f) and f > 0 for f in self.freqs):
            raise ValidationError("freqs", "positive frequencies in Hz", self.freqs)
        check_int(self.n_per_class, "n_per_class", 1)
        check_positive(self.duration, "duration")
        check_seconds(self, ("pause", "cue"))

    @property
    def classes(self) -> list[int | None]:
        """Tile index of each class (None: rest)."""
        return [*range(len(self.freqs)), *([None] if self.rest else [])]

    def order(self) -> list[int | None]:
        """The cue of every trial, in blocks holding each class once."""
        rng = np.random.default_rng(self.random_state)
        out: list[int | None] = []
        for _ in range(self.n_per_class):
            block = list(self.classes)
            out += [block[i] for i in rng.permutation(len(block))]
        return out

    @property
    def n_trials(self) -> int:
        return self.n_per_class * len(self.classes)

    def to_dict(self) -> dict[str, Any]:
        return {"paradigm": "ssvep", **asdict(self), "freqs": list(self.freqs)}


@dataclass
class CalibrationResult:
    """What :func:`run_trials` ran: trials shown, and why it stopped early (or None)."""

    n_shown: int = 0
    stopped: str | None = None
    cues: list[dict[str, Any]] = field(default_factory=list)


def check_seconds(protocol: Any, names: tuple[str, ...]) -> None:
    """Refuse a protocol whose attributes ``names`` are not non-negative seconds."""
    for name in names:
        v = getattr(protocol, name)
        if isinstance(v, bool) or not (isinstance(v, int | float) and math.isfinite(v)
                                       and v >= 0):
            raise ValidationError(name, "non-negative seconds", v)


def sleep_unless(seconds: float, stop: threading.Event) -> None:
    """Wait ``seconds``, or less once ``stop`` is set."""
    if seconds > 0:
        stop.wait(seconds)


def run_trials(server: Any, screens: Any, protocol: CalibrationProtocol, *,
               source: Any = None, markers: Any = None, page_timeout: float = 60.0,
               on_trial: Callable[[int, int, int | None], None] | None = None,
               clock: Callable[[], float] | None = None) -> CalibrationResult:
    """Show ``protocol``'s trials on the page; record ``source``/``markers`` meanwhile.

    Parameters
    ----------
    server : AppServer
        Serving ``screens`` (a :class:`~bcicore.app.calibration.CalibrationScreens`).
    protocol : CalibrationProtocol
    source, markers : optional
        Read continuously in a background thread (a recorder's ``tee`` of the EEG
        source and of the marker source: reading them records them).
    page_timeout : float
        Seconds to wait for a controlling tab whose clock is synchronised.
    on_trial : callable, optional
        ``on_trial(trial, n_trials, cue)`` as each trial starts (progress).
    """
    now = clock or server_clock
    order = protocol.order()

    def play(k: int, index: int | None, stop: threading.Event,
             result: CalibrationResult) -> None:
        if on_trial is not None:
            on_trial(k, len(order), index)
        freq = 0.0 if index is None else protocol.freqs[index]
        if not show_cue(server, screens.cue(k, len(order), index),
                        {"kind": "cue", "trial": k, "cue": index, "freq": freq},
                        protocol.cue, stop, result, now):
            return
        server.push(screens.flicker())
        server.markers.push({"kind": "flicker", "trial": k, "freq": freq}, now())
        sleep_unless(protocol.duration, stop)
        server.push(screens.pause())
        result.n_shown = k
        sleep_unless(protocol.pause, stop)

    return drive_trials(server, screens, order, play, source=source, markers=markers,
                        page_timeout=page_timeout)


def show_cue(server: Any, update: Any, cue: dict[str, Any], seconds: float,
             stop: threading.Event, result: CalibrationResult,
             now: Callable[[], float]) -> bool:
    """Show a trial's cue screen, publish its marker, wait ``seconds``; False if the run
    was stopped meanwhile."""
    server.push(update)
    server.markers.push(cue, now())
    result.cues.append(cue)
    sleep_unless(seconds, stop)
    return not stop.is_set()


def drive_trials(server: Any, screens: Any, order: list[Any],
                 play: Callable[[int, Any, threading.Event, CalibrationResult], None], *,
                 source: Any = None, markers: Any = None,
                 page_timeout: float = 60.0) -> CalibrationResult:
    """Run a calibration's trials on the page while a thread records the streams.

    What every calibration shares (SSVEP trials, P300 sequences): wait for a controlling
    tab whose clock is synchronised, call ``play(trial, item, stop, result)`` for every
    item of ``order`` (1-based trials; ``play`` returns early once ``stop`` is set and
    counts complete trials in ``result.n_shown``), and show the page's ``done`` screen at
    the end. A background thread reads ``source`` and ``markers`` (a recorder's tees:
    reading records) all along; a stalled stream sets ``stop`` and ends the run at the
    next phase (``stopped="eeg stalled: ..."``), Ctrl-C ends it the same way
    (``stopped="interrupted"``).

    Raises
    ------
    StreamTimeoutError
        No controlling tab within ``page_timeout`` s, or the stream stalled before the
        first trial.
    """
    result = CalibrationResult()
    stop = threading.Event()
    stalled: list[str] = []

    def pump() -> None:
        while not stop.is_set():
            try:
                if source is not None:
                    source.read(timeout=0.05)
                else:
                    time.sleep(0.05)
                if markers is not None:
                    markers.read(timeout=0.0)
            except StreamTimeoutError as exc:
                stalled.append(str(exc))
                stop.set()
            except Exception as exc:  # a closed recorder: nothing more to record
                stalled.append(f"{type(exc).__name__}: {exc}")
                stop.set()

    pumper = threading.Thread(target=pump, name="bcicore-calibration-recorder", daemon=True)
    pumper.start()
    try:
        end = time.monotonic() + page_timeout
        while not server.controller_state()["synced"]:
            if stop.is_set() or time.monotonic() > end:
                raise StreamTimeoutError(
                    f"no page controls the calibration after {page_timeout:g} s: open "
                    f"{server.url} in a browser" if not stop.is_set() else
                    f"the EEG stream stalled before the first trial: {stalled[0]}")
            time.sleep(0.05)
        for k, item in enumerate(order, start=1):
            if stop.is_set():
                break
            play(k, item, stop, result)
    except KeyboardInterrupt:
        result.stopped = "interrupted"
    finally:
        try:
            server.push(screens.done())
        except Exception:  # the page server is already gone
            pass
        # a last look at the stream: samples of the last pause and late markers
        if not stop.is_set():
            time.sleep(0.3)
        stop.set()
        pumper.join(5.0)
    if stalled and result.stopped is None:
        result.stopped = f"eeg stalled: {stalled[0]}"
    return result


@dataclass
class Trials:
    """The trials found in a calibration recording."""

    onsets: np.ndarray          # flicker onset of each trial, in samples
    freqs: np.ndarray           # Hz, 0.0 = rest
    trial: np.ndarray           # trial number (1-based) of each
    page_onset: np.ndarray      # bool: the onset is the page's frame time
    n_cued: int                 # trials cued (complete or not)


def marker_code(marker: dict) -> dict | None:
    """The JSON object a recorded marker carries (the page's and the driver's events),
    None for any other code."""
    code = marker.get("code")
    if isinstance(code, dict):
        return code
    if isinstance(code, str) and code.startswith("{"):
        try:
            value = json.loads(code)
        except json.JSONDecodeError:
            return None
        return value if isinstance(value, dict) else None
    return None


def calibration_trials(folder, duration: float) -> Trials:
    """The complete trials (``duration`` s of EEG after the onset) of a recording."""
    stamps = read_timestamps(folder)
    cues: dict[int, float] = {}
    driver: dict[int, float] = {}
    page: dict[int, float] = {}
    for m in read_markers(folder):
        code = marker_code(m)
        if code is None:
            continue
        kind, ts = code.get("kind"), float(m["timestamp"])
        if kind == "cue" and isinstance(code.get("trial"), int):
            cues[code["trial"]] = float(code.get("freq") or 0.0)
        elif kind == "flicker" and isinstance(code.get("trial"), int):
            driver.setdefault(code["trial"], ts)
        elif kind == "ssvep_start" and isinstance(code.get("screen"), int):
            page.setdefault(code["screen"], ts)
    n = int(round(duration * float(recording_sfreq(folder))))
    rows = []
    for k, freq in sorted(cues.items()):
        t = page.get(k, driver.get(k))
        if t is None or stamps.size == 0:
            continue
        s = int(np.searchsorted(stamps, t))
        if s + n <= stamps.size and s > 0:
            rows.append((s, freq, k, k in page))
    if not rows:
        return Trials(np.zeros(0, np.int64), np.zeros(0), np.zeros(0, np.int64),
                      np.zeros(0, bool), len(cues))
    cols = list(zip(*rows))
    return Trials(np.asarray(cols[0], np.int64), np.asarray(cols[1], float),
                  np.asarray(cols[2], np.int64), np.asarray(cols[3], bool), len(cues))


def recording_sfreq(folder) -> float:
    """Sampling rate (Hz) of a recording folder, from its sidecar."""
    with open(Path(folder) / "recording.json") as fh:
        return float(json.load(fh)["sfreq"])
