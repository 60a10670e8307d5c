"""The P300 calibration run: cued copy-spelling sequences on the page, recorded as they
arrive.

:class:`P300CalibrationProtocol` says what is run (defaults: the seed's calibration, 5
cued cells ("sequences") of the 4x4 grid, each with 3 repetitions of every row and
column flash, 100 ms flashes 100 ms apart). :func:`run_sequences` paces the sequences on
the page (:class:`~bcicore.app.calibration.P300CalibrationGrid`) through
:func:`~bcicore.live.calibrate.drive_trials`, the loop the SSVEP calibration runs too
(the recorder's thread, the page wait, stall and Ctrl-C handling): the driver publishes
each sequence's cue (``{"kind": "cue", "trial", "cell", "codes"}``) and the schedule it
plays (``{"kind": "flashes", "trial", "schedule"}``) as LSL markers; the page publishes
every flash's frame-exact onset (``{"kind": "flash", "id", "index", "code"}``).
:func:`p300_flashes` reads the flashes back from the recording folder, each with its
sequence, repetition and target status (its row or column holds the cued cell).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from .._validation import check_int
from ..app.markers import clock as server_clock
from ..p300.speller import CommandGrid, FlashSchedule
from ..stream.recording import read_markers, read_timestamps
from .calibrate import (
    CalibrationResult,
    check_seconds,
    drive_trials,
    marker_code,
    recording_sfreq,
    show_cue,
    sleep_unless,
)

__all__ = ["P300CalibrationProtocol", "run_sequences", "p300_flashes", "Flashes"]

#: Seconds to wait, beyond a schedule's own length, for the page to play it (a busy
#: machine draws frames late; the page plays every frame of the schedule).
PLAY_MARGIN = 30.0


@dataclass
class P300CalibrationProtocol:
    """What a P300 calibration runs.

    Parameters
    ----------
    n_sequences : int
        Cued cells, one flash schedule each (the seed: 5).
    n_repetitions : int
        Repetitions of every row and column flash in a sequence (the seed: 3).
    cue, pause : float
        Seconds the cue is shown before the flashes, and of pause after them.
    flash_duration, isi, min_gap : float
        The flash schedule (:class:`~bcicore.p300.speller.FlashSchedule`; the seed's
        0.1, 0.1 and 0.6 s).
    random_state : int
        Seeds the cued cells (drawn without replacement until every cell was cued) and
        the flash orders.
    """

    n_sequences: int = 5
    n_repetitions: int = 3
    cue: float = 1.0
    pause: float = 1.0
    flash_duration: float = 0.1
    isi: float = 0.1
    min_gap: float = 0.6
    random_state: int = 0
    grid: CommandGrid = field(default_factory=CommandGrid, repr=False)

    def __post_init__(self):
        check_int(self.n_sequences, "n_sequences", 1)
        check_int(self.n_repetitions, "n_repetitions", 1)
        check_seconds(self, ("cue", "pause"))
        FlashSchedule(self.grid, self.n_repetitions, self.flash_duration, self.isi,
                      self.min_gap, random_state=0)  # validates the timing

    def order(self) -> list[str]:
        """The cued cell of every sequence."""
        rng = np.random.default_rng(self.random_state)
        cells = [lab for row in self.grid.labels for lab in row]
        out: list[str] = []
        while len(out) < self.n_sequences:
            out += [cells[i] for i in rng.permutation(len(cells))]
        return out[:self.n_sequences]

    @property
    def n_trials(self) -> int:
        return self.n_sequences

    @property
    def n_codes(self) -> int:
        """Flashes of one repetition (every informative row and column once)."""
        return len(self.grid.informative_codes)

    @property
    def sequence_seconds(self) -> float:
        """Nominal seconds of one sequence: cue, flashes, pause."""
        flashes = self.n_codes * self.n_repetitions * (self.flash_duration + self.isi)
        return self.cue + flashes + self.pause

    def to_dict(self) -> dict[str, Any]:
        d = {k: v for k, v in asdict(self).items() if k != "grid"}
        return {"paradigm": "p300", **d, "grid": [list(r) for r in self.grid.labels]}


def run_sequences(server: Any, screens: Any, protocol: P300CalibrationProtocol, *,
                  source: Any = None, markers: Any = None, page_timeout: float = 60.0,
                  on_trial: Callable[[int, int, str], None] | None = None,
                  clock: Callable[[], float] | None = None) -> CalibrationResult:
    """Show ``protocol``'s cued sequences on the page; record ``source``/``markers``.

    Parameters
    ----------
    server : AppServer
        Serving ``screens`` (a :class:`~bcicore.app.calibration.P300CalibrationGrid`).
    protocol : P300CalibrationProtocol
    source, markers, page_timeout :
        As :func:`~bcicore.live.calibrate.drive_trials`.
    on_trial : callable, optional
        ``on_trial(sequence, n_sequences, cell)`` as each sequence starts (progress).

    Returns
    -------
    CalibrationResult
        ``stopped`` also says when the page did not play a sequence's flashes within
        their length plus :data:`PLAY_MARGIN` s (the controlling tab gone).
    """
    now = clock or server_clock
    order = protocol.order()
    flash_seconds = protocol.sequence_seconds - protocol.cue - protocol.pause

    def play(k: int, label: str, stop: Any, result: CalibrationResult) -> None:
        if on_trial is not None:
            on_trial(k, len(order), label)
        cue = {"kind": "cue", "trial": k, "cell": label,
               "codes": list(protocol.grid.codes_of(label))}
        if not show_cue(server, screens.cue(k, len(order), label), cue, protocol.cue, stop,
                        result, now):
            return
        schedule = screens.schedule_id + 1  # the grid plays one schedule per flash()
        server.markers.push({"kind": "flashes", "trial": k, "schedule": schedule}, now())
        server.push(screens.flash())
        end = time.monotonic() + flash_seconds + PLAY_MARGIN
        while screens.played < schedule and not stop.is_set():
            if time.monotonic() > end:
                result.stopped = (f"the page did not play the flashes of sequence {k} "
                                  f"within {flash_seconds + PLAY_MARGIN:g} s")
                stop.set()
                return
            time.sleep(0.02)
        if stop.is_set():
            return
        server.push(screens.pause())
        result.n_shown = k
        sleep_unless(protocol.pause, stop)

    return drive_trials(server, screens, order, play, source=source, markers=markers,
                        page_timeout=page_timeout)


@dataclass
class Flashes:
    """The flashes found in a P300 calibration recording (page onsets only)."""

    onsets: np.ndarray      # onset of each flash, in samples
    codes: np.ndarray       # stimulus code
    trial: np.ndarray       # sequence number (1-based)
    repetition: np.ndarray  # repetition (0-based) within its sequence
    target: np.ndarray      # bool: its row or column holds the cued cell
    cells: dict[int, str]   # the cued cell of every sequence
    n_cued: int             # sequences cued (complete or not)


def p300_flashes(folder, tmax: float = 0.6, n_codes: int | None = None,
                 grid: CommandGrid | None = None) -> Flashes:
    """The flashes of a recording whose epoch (``tmax`` s after the onset) is complete.

    Parameters
    ----------
    folder : path
        A P300 calibration recording.
    tmax : float
        Seconds of EEG a flash needs after its onset.
    n_codes : int, optional
        Flashes per repetition (default: the grid's informative codes).
    grid : CommandGrid, optional
        Default: the seed's 4x4 grid.
    """
    grid = CommandGrid() if grid is None else grid
    per_rep = len(grid.informative_codes) if n_codes is None else int(n_codes)
    stamps = read_timestamps(folder)
    cues: dict[int, tuple[str, set[int]]] = {}
    schedules: dict[int, int] = {}
    seen: set[tuple[int, int]] = set()
    rows = []
    for m in read_markers(folder):
        code = marker_code(m)
        if code is None:
            continue
        kind = code.get("kind")
        if kind == "cue" and isinstance(code.get("trial"), int):
            cues[code["trial"]] = (str(code.get("cell")), set(code.get("codes") or ()))
        elif kind == "flashes" and isinstance(code.get("schedule"), int):
            schedules[code["schedule"]] = int(code["trial"])
        elif kind == "flash" and isinstance(code.get("id"), int):
            key = (code["id"], int(code.get("index", -1)))
            if key not in seen:  # one onset a flash
                seen.add(key)
                rows.append((float(m["timestamp"]), code["id"], key[1], int(code["code"])))
    n = int(round(tmax * recording_sfreq(folder)))
    kept = []
    for ts, schedule, index, c in sorted(rows):
        trial = schedules.get(schedule)
        if trial is None or trial not in cues or stamps.size == 0:
            continue
        s = int(np.searchsorted(stamps, ts))
        if 0 < s and s + n <= stamps.size:
            kept.append((s, c, trial, index // per_rep, c in cues[trial][1]))
    cols: list[Any] = list(zip(*kept)) if kept else [()] * 5
    return Flashes(np.asarray(cols[0], np.int64), np.asarray(cols[1], np.int64),
                   np.asarray(cols[2], np.int64), np.asarray(cols[3], np.int64),
                   np.asarray(cols[4], bool), {k: v[0] for k, v in cues.items()},
                   len(cues))
