"""Continuous P300 streams with flash markers for an attended grid cell.

Two simulators stream EEG chunk by chunk together with the row/column flash markers a
speller would send, so that a :class:`~bcicore.p300.online.P300StreamDetector` sees what
it would see live (overlapping ERPs, continuous background, markers as
:class:`~bcicore.protocols.StreamEvent`):

* :class:`SyntheticP300Stream`: continuous synthetic EEG (1/f background plus alpha,
  spatially correlated) in which every flash evokes a visual P1/N1 and every flash of the
  attended cell's row or column adds an N2/P3 whose size is the user's signal-to-noise
  ratio ``snr`` (P3 peak over background standard deviation). Flashes follow a
  :class:`~bcicore.p300.speller.FlashSchedule`.
* :class:`ReplayP300Stream`: a real recording (e.g. p300-unicorn) replayed sample for
  sample. The recording's own flash times and target/non-target labels are kept; each
  recorded flash is given the stimulus code of a grid row or column that holds the cell
  the simulated user attends (a recorded *target* flash) or does not hold it (a recorded
  *non-target* flash), so the ERPs are real and the marker schedule is a consistent
  row/column schedule. See :class:`ReplayP300Stream` for the mapping and its limits.

Both share :class:`P300StreamSimulator`'s interface: :meth:`~P300StreamSimulator.attend`,
:meth:`~P300StreamSimulator.start_trial`, :meth:`~P300StreamSimulator.stop_trial`,
:meth:`~P300StreamSimulator.read` and the :attr:`~P300StreamSimulator.flashes` log.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import signal

from .. import plugins
from .._validation import check_int, check_positive
from ..errors import ValidationError
from ..io.epochs import epochs_from_events
from ..p300.calibration import CalibratedP300
from ..p300.online import P300StreamDetector
from ..p300.speller import CommandGrid, FlashSchedule
from ..p300.stopping import itr_optimal_threshold
from ..protocols import StreamEvent
from .p300 import erp_bump, p300_topography

__all__ = ["FlashRecord", "P300StreamSimulator", "SyntheticP300Stream", "ReplayP300Stream",
           "record_calibration", "CALIBRATION_SETTINGS", "train_detector",
           "measure_selection_accuracy",
           "SNR_ACCURACY_TABLE", "snr_for_selection_accuracy"]

#: Pink-noise filter (poles and zeros interlaced along the unit interval so that the
#: response falls 3 dB per octave over about three decades of the normalised band;
#: J. O. Smith, *Spectral Audio Signal Processing*, "Example: Synthesis of 1/f Noise").
_PINK_B = np.array([0.049922035, -0.095993537, 0.050612699, -0.004408786])
_PINK_A = np.array([1.0, -2.494956002, 2.017265875, -0.522189400])
_ERP_SECONDS = 0.8  # every evoked component has decayed by then


@dataclass(frozen=True)
class FlashRecord:
    """One flash marker sent by a simulator.

    Attributes
    ----------
    sample : int
        Onset, in samples since the stream started.
    code : int
        Stimulus code (grid rows 1..R, columns R+1..R+C).
    target : bool
        The flashed row/column held the attended cell.
    attended : str or None
        The cell the user attended at the flash.
    recorded : int
        Index of the recorded flash whose EEG this is (replay), -1 for synthetic flashes.
    """

    sample: int
    code: int
    target: bool
    attended: str | None
    recorded: int = -1


class P300StreamSimulator:
    """What both simulators share: attention, trials of flashes, chunked reading.

    Subclasses implement :meth:`_samples` (the EEG) and :meth:`_flashes_in` (the markers
    whose onsets fall in a block of samples).

    Attributes
    ----------
    sfreq : float
    ch_names : list of str
    grid : CommandGrid
    n_samples : int
        Samples streamed so far; the next chunk starts at this sample.
    flashes : list of FlashRecord
        Every marker sent, in order.
    """

    def __init__(self, grid: CommandGrid | None, sfreq: float, ch_names: Sequence[str]):
        self.grid = CommandGrid() if grid is None else grid
        if not isinstance(self.grid, CommandGrid):
            raise ValidationError("grid", "a CommandGrid", type(self.grid).__name__)
        self.sfreq = check_positive(sfreq, "sfreq")
        self.ch_names = list(ch_names)
        self.n_samples = 0
        self.flashes: list[FlashRecord] = []
        self._attended: str | None = None
        self._trial = False

    # -- attention and trials
    @property
    def attended(self) -> str | None:
        """The cell the user attends (None: the user looks at no cell)."""
        return self._attended

    def attend(self, label: str | None) -> None:
        """The user attends cell ``label`` from the next sample on (None = no cell)."""
        if label is not None:
            self.grid.position(label)  # raises ValidationError for a label not in the grid
        self._attended = label

    @property
    def trial_active(self) -> bool:
        """True while the grid flashes for a selection."""
        return self._trial

    def start_trial(self, n_repetitions: int, random_state=None) -> None:
        """Start flashing for one selection: at most ``n_repetitions`` repetitions."""
        check_int(n_repetitions, "n_repetitions", 1)
        self._trial = True
        self._begin(int(n_repetitions), random_state)

    def stop_trial(self) -> None:
        """Stop flashing (a selection was made); the EEG goes on."""
        self._trial = False

    def _begin(self, n_repetitions: int, random_state) -> None:  # pragma: no cover
        raise NotImplementedError

    # -- streaming
    def read(self, n_samples: int) -> tuple[np.ndarray, list[StreamEvent]]:
        """The next ``n_samples`` of EEG and the flash markers whose onsets lie in them.

        Returns
        -------
        chunk : ndarray, shape (n_channels, n_samples)
            Volts (fewer samples only when a recording ends).
        events : list of StreamEvent
            ``sample`` counted from the first sample of the stream.
        """
        n = check_int(n_samples, "n_samples", 1)
        first = self.n_samples
        chunk = self._samples(first, n)
        got = chunk.shape[1]
        events = [StreamEvent(f.sample, f.code) for f in self._flashes_in(first, first + got)]
        self.n_samples = first + got
        return chunk, events

    def _samples(self, first: int, n: int) -> np.ndarray:  # pragma: no cover
        raise NotImplementedError

    def _flashes_in(self, first: int, stop: int) -> list[FlashRecord]:  # pragma: no cover
        raise NotImplementedError

    def _is_target(self, code: int) -> bool:
        return self._attended is not None and code in self.grid.codes_of(self._attended)


class SyntheticP300Stream(P300StreamSimulator):
    """Continuous synthetic EEG with row/column flashes and a per-user P300 size.

    The background is 1/f noise (:data:`_PINK_B`/:data:`_PINK_A` filter) plus a 10 Hz
    alpha rhythm at half its amplitude, mixed across channels with correlation
    ``0.6 ** |i - j|`` (neighbouring electrodes share sources), scaled to
    ``noise_std`` per channel. Filters keep their state from chunk to chunk, so the
    stream is the same however it is chunked. Every flash adds the exogenous P1 (100 ms)
    and N1 (170 ms), strongest at the back; a flash of the attended cell's row or column
    adds the N2 and the P3 (peak ``latency`` s, trial-to-trial jitter
    ``latency_jitter`` s, log-normal amplitude, sd 0.3), as in
    :func:`bcicore.simulate.p300.p300_epochs` (Polich 2007; Luck 2014).

    Parameters
    ----------
    snr : float
        Mean P3 peak (on the channel of largest gain) over the background's standard
        deviation: the user's signal-to-noise ratio.
    grid : CommandGrid, optional
        Default: the seed's 4x4 robot grid.
    sfreq : float
        Hz.
    n_channels : int
        Channels, ordered front to back.
    noise_std : float
        Background standard deviation (V).
    latency, latency_jitter : float
        P3 peak latency and its standard deviation (s).
    flash_duration, isi, min_gap : float
        Flash schedule (s): the seed's 0.1, 0.1 and 0.6.
    random_state : int, Generator or None
    """

    def __init__(self, snr: float = 0.5, grid: CommandGrid | None = None,
                 sfreq: float = 250.0, n_channels: int = 8, noise_std: float = 10e-6,
                 latency: float = 0.32, latency_jitter: float = 0.03,
                 flash_duration: float = 0.1, isi: float = 0.1, min_gap: float = 0.6,
                 random_state=None):
        super().__init__(grid, sfreq, [f"EEG{i + 1}" for i in range(
            check_int(n_channels, "n_channels", 1))])
        if isinstance(snr, bool) or not np.isfinite(snr) or snr < 0:
            raise ValidationError("snr", "a finite signal-to-noise ratio >= 0", snr)
        self.snr = float(snr)
        self.noise_std = check_positive(noise_std, "noise_std")
        self.latency = check_positive(latency, "latency")
        self.latency_jitter = float(latency_jitter)
        self.flash_duration, self.isi, self.min_gap = flash_duration, isi, min_gap
        FlashSchedule(self.grid, 1, flash_duration, isi, min_gap)  # validates the timing
        # separate generators: the background is drawn in fixed blocks and the ERPs flash
        # by flash, so the stream does not depend on how it is chunked
        seeds = np.random.default_rng(random_state).integers(2 ** 63, size=3)
        self._rng, self._noise_rng, self._erp_rng = (np.random.default_rng(int(v))
                                                     for v in seeds)
        nc = len(self.ch_names)
        idx = np.arange(nc)
        self._mix = np.linalg.cholesky(0.6 ** np.abs(idx[:, None] - idx[None, :]))
        self._p3_gain, self._visual_gain = p300_topography(nc)
        self._alpha_b, self._alpha_a = signal.butter(2, [8.5, 11.5], btype="bandpass",
                                                     fs=self.sfreq)
        self._zi_pink = np.zeros((nc, len(_PINK_A) - 1))
        self._zi_alpha = np.zeros((nc, len(self._alpha_a) - 1))
        self._erp_len = int(round(_ERP_SECONDS * self.sfreq))
        self._t = np.arange(self._erp_len) / self.sfreq
        self._overlay = np.zeros((nc, 0))  # evoked activity from self.n_samples on
        self._block = np.zeros((nc, 0))  # background drawn but not streamed yet
        self._scale = np.ones(2)
        warm = self._background(int(20 * self.sfreq))  # settle the filters, measure scale
        self._scale = np.array([1.0 / warm[0].std(), 0.5 / warm[1].std()])
        self._queue: list[tuple[int, int]] = []  # (onset sample, code) not yet streamed
        self._pending: list[FlashRecord] = []

    def _background(self, n: int) -> np.ndarray:
        nc = len(self.ch_names)
        white = self._noise_rng.standard_normal((2, nc, n))
        pink, self._zi_pink = signal.lfilter(_PINK_B, _PINK_A, white[0], axis=1,
                                             zi=self._zi_pink)
        alpha, self._zi_alpha = signal.lfilter(self._alpha_b, self._alpha_a, white[1],
                                               axis=1, zi=self._zi_alpha)
        return np.stack([pink, alpha])

    def _draw_background(self, n: int) -> np.ndarray:
        """The next ``n`` background samples (unit variance), drawn in 1 s blocks."""
        block = int(round(self.sfreq))
        while self._block.shape[1] < n:
            bg = self._background(block)
            x = self._mix @ (self._scale[0] * bg[0] + self._scale[1] * bg[1])
            # rows of the Cholesky factor have unit norm; pink + alpha have variance 1.25
            self._block = np.concatenate([self._block, x / np.sqrt(1.25)], axis=1)
        out, self._block = self._block[:, :n], self._block[:, n:]
        return out

    def _begin(self, n_repetitions: int, random_state) -> None:
        rng = self._rng if random_state is None else np.random.default_rng(random_state)
        sched = FlashSchedule(self.grid, n_repetitions, self.flash_duration, self.isi,
                              self.min_gap, random_state=rng)
        start = self.n_samples
        onsets = start + np.round(sched.onsets * self.sfreq).astype(np.int64)
        self._queue = list(zip(onsets.tolist(), sched.codes.tolist(), strict=True))

    def stop_trial(self) -> None:
        super().stop_trial()
        self._queue = [(s, c) for s, c in self._queue if s < self.n_samples]

    def flash(self, sample: int, code: int) -> None:
        """A flash this stream did not schedule (a page's): evoke its ERP at ``sample``.

        The flash is a target when ``code`` is a row or column of the cell attended when
        its sample is streamed. A flash whose onset was streamed already (a marker that
        arrived late) adds the part of its ERP still to come.

        Parameters
        ----------
        sample, code : int
            As :class:`FlashRecord`'s: the onset (samples since the stream started) and
            the row or column flashed.
        """
        check_int(sample, "sample", 0)
        check_int(code, "code", 1, self.grid.n_codes)
        self._queue.append((int(sample), int(code)))
        self._queue.sort()

    def _flashes_in(self, first: int, stop: int) -> list[FlashRecord]:
        out = [f for f in self._pending if first <= f.sample < stop]
        self._pending = [f for f in self._pending if f.sample >= stop]
        return out

    def _samples(self, first: int, n: int) -> np.ndarray:
        x = self._draw_background(n)
        need = n + self._erp_len
        if self._overlay.shape[1] < need:
            self._overlay = np.concatenate(
                [self._overlay, np.zeros((x.shape[0], need - self._overlay.shape[1]))], axis=1)
        self._pending = []
        while self._queue and self._queue[0][0] < first + n:
            onset, code = self._queue.pop(0)
            target = self._is_target(code)
            rec = FlashRecord(onset, code, target, self._attended)
            self.flashes.append(rec)
            self._pending.append(rec)
            i = onset - first
            erp = self._erp(target)[:, max(0, -i):]  # a late flash: what is still to come
            j = max(0, i)
            self._overlay[:, j:j + erp.shape[1]] += erp
        if not self._queue:
            self._trial = False  # the schedule is spent
        out = self.noise_std * x + self._overlay[:, :n]
        self._overlay = self._overlay[:, n:]
        return out

    def _erp(self, target: bool) -> np.ndarray:
        """Evoked activity (V) of one flash, shape (n_channels, erp samples)."""
        rng, t = self._erp_rng, self._t
        amp = self.snr * self.noise_std
        jit = 0.01 * rng.standard_normal(1)
        visual = 0.4 * erp_bump(t, 0.10 + jit, 0.02) - 0.6 * erp_bump(t, 0.17 + jit, 0.03)
        erp = visual[0][None, :] * self._visual_gain[:, None]
        if target:
            lat = self.latency + self.latency_jitter * rng.standard_normal(1)
            a = rng.lognormal(0.0, 0.3)
            p3 = erp_bump(t, lat, 0.07)[0]
            n2 = -0.4 * erp_bump(t, lat - 0.08, 0.03)[0]
            erp = erp + a * (p3[None, :] * self._p3_gain[:, None]
                             + n2[None, :] * (0.5 + 0.5 * self._p3_gain)[:, None])
        return amp * erp


class ReplayP300Stream(P300StreamSimulator):
    """A recorded P300 session replayed, its flashes re-labelled for an attended grid cell.

    The recording's EEG is streamed unchanged from ``start`` to ``stop`` (samples). Its
    flashes keep their onsets and their recorded target/non-target status; what changes
    is which grid row or column each one is said to have flashed. While a trial runs and
    the user attends cell (r, c), walking through the recorded flashes in order:

    * a recorded **target** flash gets row code r or column code c (a group holding the
      attended cell), a recorded **non-target** flash gets one of the other rows or
      columns (a group not holding it);
    * every code is used once per repetition (as in a row/column schedule), and a code is
      only given if its previous flash is at least ``min_gap`` s earlier;
    * a recorded flash that no code fits (its kind is used up in this repetition, or the
      gap rule forbids the codes left) is not marked: its EEG plays, no marker is sent
      (counted in :attr:`n_unmarked`).

    So the markers form a consistent row/column schedule in which exactly the attended
    cell's row and column carry real target ERPs. While the user attends no cell, every
    code is a non-target: recorded non-target flashes are marked with any code and
    recorded target flashes are left unmarked.

    Limits: the recorded target ratio (p300-unicorn: 1 in 8) is half a 4x4 row/column
    grid's (2 in 8), so about half the recorded non-target flashes go unmarked and a
    repetition takes about 16 recorded flashes (about 2.8 s at the recording's 176 ms
    onset-to-onset) instead of 8 x 200 ms; the onset spacing is the recording's, not the
    seed's 200 ms. The recorded subject attended a symbol of their own speller: the EEG's
    P300s are real but their timing relative to the grid is the recording's (target
    flashes can come 176 ms apart). Unmarked flashes still evoke responses in the EEG,
    as flashes of neighbouring items do in a real speller.

    Parameters
    ----------
    data : ndarray, shape (n_channels, n_samples)
        The continuous recording (V).
    sfreq : float
    onsets : array of int
        Recorded flash onsets (samples), increasing.
    is_target : array of bool
        Recorded target status of each flash.
    grid : CommandGrid, optional
    start, stop : int, optional
        Sample range to replay (default: all).
    segments : sequence of int, optional
        Sample indices where new segments start (e.g. the recording's characters, for
        cross-fitted classifiers); :attr:`segment` tells which one is being read.
    ch_names : list of str, optional
    min_gap : float
        Seconds between two flashes given one code.
    random_state : int, Generator or None
        Draws the code among those that fit.
    """

    def __init__(self, data, sfreq: float, onsets, is_target, grid: CommandGrid | None = None,
                 start: int = 0, stop: int | None = None, segments: Sequence[int] = (),
                 ch_names: Sequence[str] | None = None, min_gap: float = 0.6,
                 random_state=None):
        arr = np.asarray(data, dtype=np.float64)
        if arr.ndim != 2 or arr.shape[1] < 2:
            raise ValidationError("data", "a 2-D (n_channels, n_samples) recording",
                                  arr.shape)
        if not np.isfinite(arr).all():
            raise ValidationError("data", "finite samples", "NaN/inf in the recording")
        names = ch_names if ch_names is not None else [f"ch{i + 1}" for i in
                                                       range(arr.shape[0])]
        if len(names) != arr.shape[0]:
            raise ValidationError("ch_names", f"{arr.shape[0]} names", len(names))
        super().__init__(grid, sfreq, names)
        ons = np.asarray(onsets)
        tgt = np.asarray(is_target, dtype=bool)
        if ons.ndim != 1 or ons.size == 0 or ons.shape != tgt.shape:
            raise ValidationError("onsets", "a non-empty 1-D array with one is_target each",
                                  f"onsets {ons.shape}, is_target {tgt.shape}")
        if np.any(np.diff(ons) <= 0):
            raise ValidationError("onsets", "strictly increasing sample indices", "unsorted")
        stop = arr.shape[1] if stop is None else int(stop)
        if not 0 <= int(start) < stop <= arr.shape[1]:
            raise ValidationError("start/stop", f"0 <= start < stop <= {arr.shape[1]}",
                                  (start, stop))
        self.data = arr
        self.start, self.stop = int(start), stop
        keep = (ons >= self.start) & (ons < self.stop)
        self._index = np.flatnonzero(keep)  # recorded flash numbers replayed
        self._onsets = ons[keep].astype(np.int64) - self.start
        self._target = tgt[keep]
        self.segments = np.unique(np.r_[0, np.asarray(segments, dtype=np.int64) - self.start])
        self.segments = self.segments[(self.segments >= 0)
                                      & (self.segments < self.stop - self.start)]
        self.min_gap = float(min_gap)
        self._gap = int(np.ceil(self.min_gap * self.sfreq))
        self._rng = np.random.default_rng(random_state)
        self._next = 0  # next recorded flash (into self._onsets)
        self._codes = np.array(self.grid.informative_codes, dtype=np.int64)
        self._last = {int(c): -(10 ** 12) for c in self._codes}
        self.n_unmarked = 0
        self._begin(1, None)
        self._trial = False

    @property
    def n_total(self) -> int:
        """Samples the replay holds."""
        return self.stop - self.start

    @property
    def exhausted(self) -> bool:
        """True once every sample has been streamed."""
        return self.n_samples >= self.n_total

    @property
    def segment(self) -> int:
        """Index of the segment the next sample belongs to."""
        return int(np.searchsorted(self.segments, self.n_samples, side="right") - 1)

    def _begin(self, n_repetitions: int, random_state) -> None:
        if random_state is not None:
            self._rng = np.random.default_rng(random_state)
        self._reps_left = n_repetitions
        self._used: set[int] = set()

    def _samples(self, first: int, n: int) -> np.ndarray:
        a = self.start + first
        return self.data[:, a:min(a + n, self.stop)]

    def _flashes_in(self, first: int, stop: int) -> list[FlashRecord]:
        out = []
        seg_end = self.segments[self.segment + 1] if self.segment + 1 < len(self.segments) \
            else self.n_total
        while self._next < self._onsets.size and self._onsets[self._next] < stop:
            k = self._next
            self._next += 1
            onset = int(self._onsets[k])
            if onset >= seg_end:
                self._trial = False  # a trial never spans two segments
            if not self._trial:
                continue
            code = self._code_for(onset, bool(self._target[k]))
            if code is None:
                self.n_unmarked += 1
                continue
            rec = FlashRecord(onset, code, self._is_target(code), self._attended,
                              int(self._index[k]))
            self.flashes.append(rec)
            out.append(rec)
        return out

    def _code_for(self, onset: int, recorded_target: bool) -> int | None:
        targets = set(self.grid.codes_of(self._attended)) if self._attended else set()
        if recorded_target and not targets:
            return None  # no cell attended: nothing may carry a P300
        ok = [int(c) for c in self._codes if c not in self._used
              and (int(c) in targets) == recorded_target
              and onset - self._last[int(c)] >= self._gap]
        if not ok:
            return None
        code = ok[int(self._rng.integers(len(ok)))]
        self._used.add(code)
        self._last[code] = onset
        if len(self._used) == self._codes.size:
            self._used = set()
            self._reps_left -= 1
            if self._reps_left == 0:
                self._trial = False
        return code


def record_calibration(stream: P300StreamSimulator, n_selections: int = 5,
                       n_repetitions: int = 3, pause: float = 1.0, tmin: float = 0.0,
                       tmax: float = 0.6, random_state=None) -> tuple[np.ndarray, np.ndarray]:
    """Run a copy-spelling calibration on ``stream`` and cut its labelled epochs.

    The seed calibrates with 5 sequences of 3 repetitions: ``n_selections`` cells drawn
    uniformly are attended in turn, each for one trial of ``n_repetitions``
    repetitions, with ``pause`` s between trials.

    Returns
    -------
    X : ndarray (n_flashes, n_channels, n_times)
    y : ndarray of int (n_flashes,)
        1 for flashes of the attended cell's row or column.
    """
    check_int(n_selections, "n_selections", 1)
    rng = np.random.default_rng(random_state)
    cells = [lab for row in stream.grid.labels for lab in row]
    chunks, first_flash = [], len(stream.flashes)
    block = max(1, int(round(0.1 * stream.sfreq)))
    start = stream.n_samples
    for _ in range(int(n_selections)):
        stream.attend(cells[int(rng.integers(len(cells)))])
        stream.start_trial(n_repetitions, random_state=rng)
        while stream.trial_active:
            chunks.append(stream.read(block)[0])
        for _ in range(int(np.ceil((pause + tmax) / 0.1))):
            chunks.append(stream.read(block)[0])
    stream.attend(None)
    data = np.concatenate(chunks, axis=1)
    flashes = stream.flashes[first_flash:]
    onsets = np.array([f.sample - start for f in flashes], dtype=np.int64)
    X = epochs_from_events(data, stream.sfreq, onsets, tmin, tmax)
    return X, np.array([f.target for f in flashes], dtype=np.int64)


#: Detector settings the SNR-to-accuracy table was measured with (and that
#: :func:`snr_for_selection_accuracy` therefore assumes): classifier plugin (wrapped in
#: :class:`~bcicore.p300.calibration.CalibratedP300`, so the detector sums calibrated
#: log-likelihood ratios), calibration size (the seed's 5 selections x 3 repetitions),
#: maximum repetitions, dynamic-stopping threshold (``"itr-optimal"``: chosen per user
#: from the calibration data by :func:`~bcicore.p300.stopping.itr_optimal_threshold`),
#: onset-to-onset time of a flash and pause between selections (s).
CALIBRATION_SETTINGS = {"classifier": "xdawn-lda", "n_calibration": 5,
                        "calibration_repetitions": 3, "n_repetitions": 5,
                        "threshold": "itr-optimal", "seconds_per_flash": 0.2, "pause": 1.0}


def train_detector(X, y, grid: CommandGrid, sfreq: float, classifier: str = "xdawn-lda",
                   n_repetitions: int = 5, threshold: float | str | None = "itr-optimal",
                   seconds_per_flash: float = 0.2, pause: float = 1.0, carry: int = 0,
                   **_ignored) -> P300StreamDetector:
    """A :class:`~bcicore.p300.online.P300StreamDetector` trained on labelled epochs.

    The classifier plugin ``classifier`` is wrapped in
    :class:`~bcicore.p300.calibration.CalibratedP300` (likelihoods of out-of-fold
    scores), so the posterior the detector stops on is calibrated. ``threshold``:
    a posterior, None (always ``n_repetitions``), or ``"itr-optimal"`` (the threshold
    with the best simulated Wolpaw ITR on the training data, for flashes
    ``seconds_per_flash`` apart and ``pause`` s between selections). ``carry``: the
    detector's (unconfident decisions whose evidence the next flashes build on).
    """
    clf = CalibratedP300(plugins.create("classifier", classifier, sfreq=sfreq)).fit(X, y)
    stop: float | None
    if threshold == "itr-optimal":
        stop, _ = itr_optimal_threshold(clf, grid, seconds_per_flash, pause,
                                        max_repetitions=n_repetitions)
    elif isinstance(threshold, str):
        raise ValidationError("threshold", "a posterior, None or 'itr-optimal'", threshold)
    else:
        stop = threshold
    return P300StreamDetector(clf, grid, sfreq, n_repetitions=n_repetitions,
                              threshold=stop, carry=carry)


def measure_selection_accuracy(snr: float, n_users: int = 10, n_trials: int = 16,
                               random_state=0, **settings) -> dict:
    """Selection accuracy of the P300 stream detector on :class:`SyntheticP300Stream`.

    For each of ``n_users`` simulated users (own EEG seed): a calibration run
    (:func:`record_calibration`), the classifier fitted on it, then ``n_trials``
    selections of uniformly drawn cells through a
    :class:`~bcicore.p300.online.P300StreamDetector` with dynamic stopping, each trial as
    a grid session runs it (detector reset, flashes until the decision, ``pause`` s);
    the detector is built by :func:`train_detector` with the settings.

    Parameters
    ----------
    snr : float
    n_users, n_trials : int
    random_state : int
    **settings
        Override :data:`CALIBRATION_SETTINGS`.

    Returns
    -------
    dict
        ``accuracy``, ``repetitions_mean``, ``n`` (selections), ``correct``.
    """
    cfg = {**CALIBRATION_SETTINGS, **settings}
    correct, reps = [], []
    seeds = np.random.SeedSequence(random_state).spawn(int(n_users))
    for ss in seeds:
        rng = np.random.default_rng(ss)
        stream = SyntheticP300Stream(snr=snr, random_state=rng)
        X, y = record_calibration(stream, cfg["n_calibration"], cfg["calibration_repetitions"],
                                  pause=cfg["pause"], random_state=rng)
        det = train_detector(X, y, stream.grid, stream.sfreq, **cfg)
        n_codes = len(stream.grid.informative_codes)
        block = int(round(0.1 * stream.sfreq))
        for _ in range(int(n_trials)):
            target = det.classes_[int(rng.integers(len(det.classes_)))]
            stream.attend(target)
            det.reset()
            offset = stream.n_samples
            stream.start_trial(cfg["n_repetitions"], random_state=rng)
            sent: list[int] = []
            decisions: list = []
            while not decisions:
                chunk, events = stream.read(block)
                ev = [StreamEvent(s - offset, c) for s, c in events]
                sent += [e.sample for e in ev]
                decisions = det.update(chunk, ev)
            last = int(round(decisions[0].time * stream.sfreq))
            reps.append(sum(s + det.n_times - 1 <= last for s in sent) / n_codes)
            correct.append(decisions[0].label == target)
            stream.stop_trial()
            for _ in range(int(round(cfg["pause"] / 0.1))):
                stream.read(block)
    return {"snr": float(snr), "accuracy": float(np.mean(correct)),
            "repetitions_mean": float(np.mean(reps)), "n": len(correct),
            "correct": int(np.sum(correct))}


#: Measured selection accuracy of :class:`SyntheticP300Stream` users through the
#: detector with :data:`CALIBRATION_SETTINGS`: ``(snr, accuracy, mean repetitions)``,
#: 20 simulated users x 20 selections per SNR (400 selections; binomial standard error
#: at most 2.5 points), ``measure_selection_accuracy(snr, n_users=20, n_trials=20,
#: random_state=12345)``.
SNR_ACCURACY_TABLE: tuple[tuple[float, float, float], ...] = (
    (0.4, 0.1625, 4.96),
    (0.55, 0.345, 4.85),
    (0.7, 0.545, 4.55),
    (0.8, 0.5975, 4.24),
    (0.9, 0.70, 4.03),
    (1.0, 0.795, 3.60),
    (1.15, 0.8275, 3.15),
    (1.3, 0.895, 2.74),
    (1.6, 0.9375, 2.16),
)


def snr_for_selection_accuracy(accuracy: float) -> float:
    """The per-user SNR whose measured selection accuracy is ``accuracy``.

    Linear interpolation of :data:`SNR_ACCURACY_TABLE` (accuracy increases with SNR);
    valid for the detector settings in :data:`CALIBRATION_SETTINGS`.

    Raises
    ------
    ValidationError
        For an accuracy outside the measured range.
    """
    snr, acc, _ = (np.array(col) for col in zip(*SNR_ACCURACY_TABLE, strict=True))
    if isinstance(accuracy, bool) or not np.isfinite(accuracy) \
            or not acc[0] <= accuracy <= acc[-1]:
        raise ValidationError("accuracy", f"a selection accuracy in the measured range "
                              f"[{acc[0]:g}, {acc[-1]:g}]", accuracy)
    return float(np.interp(accuracy, acc, snr))
