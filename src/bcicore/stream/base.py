"""The streaming front-end every windowed detector shares.

A detector sees continuous EEG in chunks of any length. This module turns those chunks
into *hops*: the signal is re-referenced (channel selection / bipolar derivation), filtered
causally with filter state carried across chunks (notch, band-pass, an optional filter
bank), written into a ring buffer, and every ``hop`` samples the detector computes one
*item* from the buffer (a segment spectrum, a block of second moments). A decision is made
from the last ``n_items`` items, so it uses only samples up to the newest one.

Calibration runs the very same path: :meth:`StreamingDetector.fit` streams each training
epoch through a fresh front-end (after a mirrored warm-up that only settles the filters)
and keeps the features of every complete window inside the epoch. Train and test
features therefore come out of the same code, causal filters included.
"""

from __future__ import annotations

import copy
import numbers
from typing import NoReturn

import numpy as np
import scipy.signal
from sklearn.base import BaseEstimator

from .._validation import (
    as_array,
    as_list,
    check_band,
    check_labelled_epochs,
    check_number,
    check_numbers,
    check_option,
    check_positive,
)
from ..errors import NotFittedError, ValidationError
from ..protocols import Decision
from ..signal.buffer import RingBuffer
from ..signal.filters import bandpass_sos, project_channels, sosfilt_stateful
from .quality import (
    MAX_AMPLITUDE,
    MIN_CONSTANT_RUN,
    REASONS,
    ChannelFlags,
    QualityMonitor,
    quality_monitor,
)

__all__ = ["StreamingDetector", "check_chunk", "validate_chunk", "MAX_AMPLITUDE",
           "MIN_CONSTANT_RUN"]

_ON_BAD = ("raise", "skip")
#: Longest window or hop in seconds a detector accepts (one hour: buffers stay small).
MAX_SECONDS = 3600.0


def validate_chunk(chunk, n_channels: int | None, on_bad: str,
                   check_finite: bool = True) -> tuple[np.ndarray, tuple[float, float] | None]:
    """One chunk as float64 ``(n_channels, n_samples)`` and its dtype's rails (or None).

    Raises :class:`~bcicore.errors.ValidationError` for a wrong shape or dtype, and for
    non-finite samples with ``on_bad="raise"`` (``"skip"`` leaves them to the quality
    check, which marks them bad). ``check_finite=False`` leaves that look to a caller
    whose :class:`~bcicore.stream.quality.QualityMonitor` makes it (``finite_only``;
    then :func:`refuse_nonfinite`).
    """
    if not isinstance(chunk, np.ndarray):
        chunk = as_array(chunk, "chunk")
    if chunk.ndim != 2:
        raise ValidationError("chunk", "a 2-D array (n_channels, n_samples)", chunk.shape)
    kind = chunk.dtype.kind
    if kind not in "fiu":
        raise ValidationError("chunk", "a real numeric dtype (float or int)", str(chunk.dtype))
    if n_channels is not None and chunk.shape[0] != n_channels:
        raise ValidationError("chunk", f"{n_channels} channels (rows)", chunk.shape[0])
    if chunk.shape[1] < 1:
        raise ValidationError("chunk", "at least 1 sample (column)", chunk.shape)
    if chunk.shape[0] < 1:
        raise ValidationError("chunk", "at least 1 channel (row)", chunk.shape)
    rails = None
    if kind != "f":  # at the converter's rail: saturated
        info = np.iinfo(chunk.dtype)
        rails = (float(info.min), float(info.max))
    x = chunk if chunk.dtype == np.float64 else chunk.astype(np.float64)
    # a finite sum means every sample is finite (NaN and inf propagate); only a sum that
    # overflows needs the sample-by-sample look
    if check_finite and on_bad == "raise" and not np.isfinite(x.sum()) \
            and not np.isfinite(x).all():
        refuse_nonfinite(x)
    return x, rails


def refuse_nonfinite(x: np.ndarray) -> NoReturn:
    """Raise the :class:`~bcicore.errors.ValidationError` of a chunk holding a
    non-finite sample (``on_bad="raise"``), naming the first one."""
    where = np.argwhere(~np.isfinite(x))[0]
    raise ValidationError(
        "chunk", "finite samples (pass on_bad='skip' to mark them bad instead)",
        f"{x[tuple(where)]} at channel {where[0]}, sample {where[1]}",
    )


def _apply_flags(x: np.ndarray, flags: ChannelFlags,
                 finite: bool | None = None) -> tuple[np.ndarray, np.ndarray | None]:
    """``x`` with its bad samples (and every non-finite one) zeroed, and the bad mask.

    ``finite``: whether the channels the monitor does not watch were all finite (its
    ``others_finite``); None to look.
    """
    if not flags.any:
        if finite if finite is not None else np.isfinite(x).all():
            return x, None
        return np.where(np.isfinite(x), x, 0.0), None  # NaN of an unmonitored channel
    bad = flags.onset_bad
    # keep NaN and absurd values out of the filter state
    return np.where(np.isfinite(x) & ~bad[None, :], x, 0.0), bad


def check_chunk(chunk, n_channels: int | None, on_bad: str,
                monitor: QualityMonitor | None = None) -> tuple[np.ndarray, np.ndarray | None]:
    """Validate one chunk; returns it as float64 and a bad-sample mask (or None).

    Non-finite samples raise (``on_bad="raise"``) or are marked bad (``"skip"``). The
    samples ``monitor`` (a :class:`~bcicore.stream.quality.QualityMonitor`, which keeps
    the stream's history across chunks) flags are marked bad too, with the earlier
    samples of a run recognised inside this chunk; without one, a fresh default monitor
    at 256 Hz judges the chunk alone. Bad samples are replaced by 0 in the returned
    chunk, so they never enter a filter's state.
    """
    x, rails = validate_chunk(chunk, n_channels, on_bad)
    if monitor is None:
        monitor = QualityMonitor(x.shape[0], 256.0)
    return _apply_flags(x, monitor.update(x, rails))


class StreamingDetector(BaseEstimator):
    """Base class: causal front-end, hop scheduling, bad samples, fit by streaming.

    Subclasses set the parameters in their own ``__init__`` (scikit-learn style) and
    implement :meth:`_item`, :meth:`_features`, :meth:`_decide` and :meth:`_calibrate`.
    Common parameters: ``sfreq``, ``freqs``, ``window``, ``hop``, ``channels``,
    ``bipolar``, ``notch``, ``band``, ``on_bad``, ``buffer_length``, ``quality``.

    Signal quality: every input sample goes through the detector's own
    :class:`~bcicore.stream.quality.QualityMonitor` (built from ``quality``, None or a
    dict of its parameters, on the channels the detector reads), whoever calls
    :meth:`update`; a window holding a flagged sample gives ``label=None,
    confident=False``. :meth:`fit` refuses epochs holding one and :meth:`predict`
    gives such an epoch 0.0 (no decision).
    """

    #: True when :meth:`update` needs :meth:`fit` first.
    requires_fit = False
    #: True when ``window`` may be a sequence of lengths combined by the detector.
    _multi_window = False
    _warmup = 1.0  # seconds of mirrored signal that settle the filters in fit

    # ---- parameters -------------------------------------------------------------------
    def _check_params(self) -> None:
        sfreq = check_number(self.sfreq, "sfreq", 0.0, 1e6, low_open=True)
        freqs = np.asarray(check_numbers(self.freqs, "freqs", 0.0, low_open=True,
                                         min_len=2), dtype=np.float64)  # validation
        if freqs.ndim != 1 or freqs.size < 2:
            raise ValidationError("freqs", "at least two target frequencies in Hz", self.freqs)
        if not np.all(np.isfinite(freqs)) or np.any(freqs <= 0) or np.any(freqs >= sfreq / 2):
            raise ValidationError("freqs", f"frequencies in (0, Nyquist={sfreq / 2}) Hz",
                                  freqs.tolist())
        if np.unique(freqs).size != freqs.size:
            raise ValidationError("freqs", "distinct frequencies", freqs.tolist())
        windows = self._check_windows()
        hop = check_number(self.hop, "hop", 0.0, MAX_SECONDS, low_open=True)
        if max(windows) > MAX_SECONDS:  # validation: a window must fit in memory
            raise ValidationError("window", f"lengths of at most {MAX_SECONDS:g} s", self.window)
        check_option(self.on_bad, "on_bad", _ON_BAD)
        if self.channels is not None:  # validation: indices, checked against n_in at setup
            check_numbers(self.channels, "channels", 0, integer=True)
        if self.bipolar is not None:
            for pair in as_list(self.bipolar, "bipolar", "a sequence of (a, b) index pairs"):
                check_numbers(pair, "bipolar", 0, integer=True, min_len=2)
                if len(pair) != 2:
                    raise ValidationError("bipolar", "(a, b) index pairs", self.bipolar)
        if getattr(self, "band", None) is not None:
            check_band(self.band, "band", sfreq)
        if getattr(self, "bands", None) is not None:
            for band in as_list(self.bands, "bands", "a sequence of (low, high) bands"):
                check_band(band, "bands", sfreq)
        check_number(self.notch, "notch", 0.0, sfreq / 2, low_open=True, high_open=True,
                     allow_none=True)
        self._hop_n = int(round(hop * sfreq))
        self._windows_n = [int(round(w * sfreq)) for w in windows]
        self._window_n = max(self._windows_n)
        if self._hop_n < 1:
            raise ValidationError("hop", f"at least one sample at {sfreq} Hz", hop)
        needed = max(self._window_n, self._span_samples())
        if self.buffer_length is not None:
            cap = int(round(check_positive(self.buffer_length, "buffer_length") * sfreq))
            if cap < needed:
                raise ValidationError(
                    "window", f"a window that fits the buffer ({self.buffer_length} s = "
                    f"{cap} samples)", f"{needed} samples ({needed / sfreq} s)")
        self._capacity = needed
        self._freqs = freqs
        self._sfreq = sfreq

    def _check_windows(self) -> list[float]:
        """``window`` as a sorted list of distinct lengths in seconds (one unless the
        detector combines several windows, ``_multi_window``)."""
        raw = self.window
        if isinstance(raw, numbers.Real) and not isinstance(raw, bool):
            return [check_positive(raw, "window")]
        if not self._multi_window:
            raise ValidationError("window", "one length in seconds", raw)
        try:
            values = [float(w) for w in raw]
        except (TypeError, ValueError):
            raise ValidationError("window", "a length in seconds or a sequence of them",
                                  raw) from None
        if not values:
            raise ValidationError("window", "at least one length in seconds", raw)
        for w in values:
            check_positive(w, "window")
        if len(set(values)) != len(values):
            raise ValidationError("window", "distinct lengths", raw)
        return sorted(values)

    def _span_samples(self) -> int:
        """Samples the buffer must hold to compute one item."""
        return self._window_n

    def _first_item_at(self) -> int:
        """Samples needed since reset before the first item can be computed."""
        return self._span_samples()

    # ---- spatial and temporal front-end ----------------------------------------------
    def _spatial_matrix(self, n_in: int) -> np.ndarray | None:
        """Matrix turning input channels into the detector's channels (None = identity)."""
        rows = []
        if self.bipolar is not None:
            for pair in self.bipolar:
                a, b = pair
                for idx in (a, b):
                    if not isinstance(idx, numbers.Integral) or not 0 <= int(idx) < n_in:
                        raise ValidationError("bipolar", f"channel indices in [0, {n_in})", pair)
                row = np.zeros(n_in)
                row[a], row[b] = 1.0, -1.0
                rows.append(row)
        if self.channels is not None:
            for idx in self.channels:
                if not isinstance(idx, numbers.Integral) or not 0 <= int(idx) < n_in:
                    raise ValidationError("channels", f"indices in [0, {n_in})", self.channels)
                row = np.zeros(n_in)
                row[idx] = 1.0
                rows.append(row)
        return np.asarray(rows) if rows else None

    def _filter_bank(self) -> list[np.ndarray]:
        """Second-order sections of each parallel band (after the shared notch)."""
        if self.band is None:
            return []
        lo, hi = self.band
        return [bandpass_sos(lo, hi, self._sfreq)]

    def _setup(self, n_in: int) -> None:
        self._check_params()
        self.n_channels_in_ = int(n_in)
        spatial = self._spatial_matrix(n_in)
        self._spatial = None if spatial is None else np.ascontiguousarray(spatial, np.float64)
        n_ch = n_in if self._spatial is None else self._spatial.shape[0]
        self._n_ch = n_ch
        self._notch_sos = None
        if self.notch is not None:
            f0 = check_positive(self.notch, "notch")
            if f0 >= self._sfreq / 2:
                raise ValidationError("notch", f"below Nyquist {self._sfreq / 2} Hz", f0)
            b, a = scipy.signal.iirnotch(f0, 30.0, fs=self._sfreq)
            self._notch_sos = scipy.signal.tf2sos(b, a)
        self._bank = self._filter_bank()
        self._n_bands = max(1, len(self._bank))
        self._no_filter = self._spatial is None and self._notch_sos is None and not self._bank
        self._monitor = self._new_monitor()
        # per-hop constants, looked up once instead of through method calls every hop
        self._first_at = self._first_item_at()
        self._item_n = self._item_span()
        self._n_items_n = self._n_items()
        self._reset_state()

    def _monitored(self) -> list[int] | None:
        """Input channels the detector reads (None: all), as the quality check watches."""
        used: set[int] = set()
        for idx in self.channels or ():
            used.add(int(idx))
        for pair in self.bipolar or ():
            used.update(int(i) for i in pair)
        return sorted(used) if used else None

    def _new_monitor(self) -> QualityMonitor:
        """A fresh quality monitor on the input channels (settings: ``quality``)."""
        return quality_monitor(getattr(self, "quality", None), self.n_channels_in_,
                               self._sfreq, self._monitored())

    def _reset_state(self) -> None:
        n_ch = self._n_ch
        self._monitor.reset()
        self._notch_zi = (None if self._notch_sos is None
                          else np.zeros((self._notch_sos.shape[0], n_ch, 2)))
        self._bank_zi = [np.zeros((sos.shape[0], n_ch, 2)) for sos in self._bank]
        self._buffer = RingBuffer(self._n_bands * n_ch, self._capacity)
        self._n_seen = 0
        self._items: list = []
        self._items_bad: list[bool] = []
        self._reset_items()

    def _reset_items(self) -> None:
        """Hook for subclasses that keep per-item state (e.g. running sums)."""

    def _filter(self, x: np.ndarray) -> np.ndarray:
        """The front-end on one piece (``_stream`` skips the call when ``_no_filter``)."""
        if self._spatial is not None:
            x = project_channels(self._spatial, np.ascontiguousarray(x, np.float64))
        x = np.ascontiguousarray(x, dtype=np.float64)
        if self._notch_sos is not None:
            x = sosfilt_stateful(self._notch_sos, x, self._notch_zi)
        if not self._bank:
            return x
        out = np.empty((self._n_bands * x.shape[0], x.shape[1]))
        for i, sos in enumerate(self._bank):
            out[i * x.shape[0] : (i + 1) * x.shape[0]] = sosfilt_stateful(sos, x,
                                                                          self._bank_zi[i])
        return out

    # ---- streaming --------------------------------------------------------------------
    def reset(self) -> None:
        """Forget the stream (filter state, buffer, items); keep what ``fit`` learned."""
        if hasattr(self, "_buffer"):
            self._reset_state()

    def _ensure_setup(self, n_in: int) -> None:
        if not hasattr(self, "_buffer"):
            self._setup(n_in)

    @property
    def classes_(self) -> np.ndarray:
        """Labels a decision can carry besides None: the target frequencies in Hz.

        Training-free detectors have them before ``fit`` (the parameter ``freqs``);
        calibrated detectors set them in ``fit`` (rest, 0.0, may be one of them).
        """
        if "_classes" in vars(self):
            return self._classes
        if self.requires_fit:
            raise AttributeError(f"{type(self).__name__} has no classes_ before fit")
        return np.atleast_1d(np.asarray(self.freqs, dtype=np.float64)).copy()

    @classes_.setter
    def classes_(self, value) -> None:
        self._classes = np.asarray(value)

    def _fitted(self) -> bool:
        return "_classes" in vars(self)

    def update(self, chunk, events=None) -> list[Decision]:
        """Feed a chunk ``(n_channels, n_samples)``; returns the decisions it completes.

        ``events`` (stream markers, e.g. cues) are accepted for the common streaming
        signature and not used: SSVEP detection needs no markers.
        """
        if self.requires_fit and not self._fitted():
            raise NotFittedError(f"{type(self).__name__}: call fit(X, y) before update")
        expected = getattr(self, "n_channels_in_", None)
        ready = hasattr(self, "_buffer")  # set up: the monitor refuses non-finite input
        x, rails = validate_chunk(chunk, expected, self.on_bad, check_finite=not ready)
        if not ready:
            self._setup(x.shape[0])
        monitor = self._monitor
        if self.on_bad == "raise":
            flags = monitor.update_if_finite(x, rails)
            if flags is None:
                refuse_nonfinite(x)
        else:
            flags = monitor.update(x, rails)
        x, bad = _apply_flags(x, flags, monitor.others_finite)
        return self._decisions(x, bad)

    def _decisions(self, chunk: np.ndarray, bad: np.ndarray | None) -> list[Decision]:
        """The decisions of every hop in ``chunk`` (a validated, float64 chunk)."""
        out: list[Decision] = []
        for features, t, window_bad in self._stream(chunk, bad):
            out.append(self._bad_decision(t) if window_bad else self._decide(features, t))
        return out

    def _stream(self, chunk: np.ndarray, bad: np.ndarray | None) -> list:
        """``(features, time, bad)`` of every hop in ``chunk`` that completes a window."""
        out = []
        pos, n = 0, chunk.shape[1]
        hop, buffer = self._hop_n, self._buffer
        first_at, item_span, n_items = self._first_at, self._item_n, self._n_items_n
        items, items_bad = self._items, self._items_bad
        no_filter = self._no_filter
        while pos < n:
            take = min(n - pos, hop - self._n_seen % hop)
            piece = chunk[:, pos : pos + take] if take < n else chunk
            buffer.write(piece if no_filter else self._filter(piece),
                         None if bad is None else bad[pos : pos + take])
            self._n_seen += take
            pos += take
            if self._n_seen % hop or self._n_seen < first_at:
                continue
            try:
                items.append(self._item())
                items_bad.append(buffer.newest_bad(min(item_span, buffer.n_written)))
            except np.linalg.LinAlgError:  # a degenerate (e.g. flat) block: no item
                items.append(None)
                items_bad.append(True)
            if len(items) > n_items:
                del items[0], items_bad[0]
            if len(items) == n_items:
                t = (self._n_seen - 1) / self._sfreq
                window_bad = True in items_bad
                features = None
                if not window_bad:
                    try:
                        features = self._features()
                    except np.linalg.LinAlgError:  # degenerate moments: no decision
                        window_bad = True
                out.append((features, t, window_bad))
        return out

    def _bad_decision(self, t: float) -> Decision:
        return Decision(None, np.full(self._n_scores(), np.nan), t, False)

    # ---- calibration ------------------------------------------------------------------
    def _epoch_features(self, X: np.ndarray) -> list[np.ndarray]:
        """Features of every complete window inside each epoch, streamed causally."""
        per_epoch = []
        for epoch in X:
            self._reset_state()
            stream, bad = self._with_warmup(epoch)
            feats = [f for f, _, b in self._stream(stream, bad) if not b]
            if not feats:  # an epoch just long enough for one window: the one predict uses
                self._reset_state()
                stream, bad = self._epoch_stream(epoch)
                feats = [f for f, _, b in self._stream(stream, bad) if not b]
            if not feats:
                raise ValidationError(
                    "X", f"epochs of at least {self._min_epoch_samples()} samples "
                    f"({self._min_epoch_samples() / self._sfreq:g} s) for one window",
                    X.shape[2])
            per_epoch.append(np.asarray(feats))
        self._reset_state()
        return per_epoch

    def _with_warmup(self, epoch: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``epoch`` after its first ``_warmup`` seconds mirrored, and the mask marking
        that warm-up bad (it only settles the filters, no window may use it)."""
        warm = int(round(self._warmup * self._sfreq))
        lead = epoch[:, : min(warm, epoch.shape[1])][:, ::-1]
        stream = np.concatenate([lead, epoch], axis=1)
        bad = np.zeros(stream.shape[1], dtype=bool)
        bad[: lead.shape[1]] = True
        return self._flag_quality(stream, bad)

    def _flag_quality(self, stream: np.ndarray,
                      bad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``stream`` with the samples the quality check flags zeroed and marked bad in
        ``bad`` (as they are when streamed live)."""
        flags = self._new_monitor().update(stream)
        if flags.any:
            bad |= flags.onset_bad
            stream = np.where(flags.onset_bad[None, :], 0.0, stream)
        return np.ascontiguousarray(stream, dtype=np.float64), bad

    def _check_epochs_quality(self, X: np.ndarray) -> None:
        """Refuse calibration epochs holding samples the quality check flags."""
        for i, epoch in enumerate(X):
            monitor = self._new_monitor()
            flags = monitor.update(epoch)
            if flags.any:
                c, reason = next(iter(flags.reasons.items())) if flags.reasons else (
                    int(monitor.picks[0]), REASONS[0])
                first = int(np.flatnonzero(flags.onset_bad)[0])
                raise ValidationError(
                    "X", "EEG epochs (no non-finite, saturated, stuck, flat or clipped "
                    "samples; see bcicore.stream.quality)",
                    f"epoch {i}: {reason} on channel {c} from sample {first}")

    def _epoch_stream(self, epoch: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One offline epoch as a stream: a mirrored warm-up, then the epoch, laid out so
        that the epoch's last sample completes a hop.

        The last decision of the stream is then made on the epoch's last window, whatever
        the epoch's length (a 2 s epoch of 513 samples is decided on its last 512, not on
        a hop grid that ends before it). The warm-up only settles the filters and is
        marked bad, except the few samples a window's delayed copies read before its first
        sample (``max(lags)`` for the CCA detectors): an epoch needs only the window's own
        samples, :meth:`_min_epoch_samples`.
        """
        n, hop = epoch.shape[1], self._hop_n
        lead = min(int(round(self._warmup * self._sfreq)), n)
        lead -= (lead + n) % hop  # the epoch's end on a hop boundary
        if lead < 0:  # an epoch shorter than a hop: no window fits in any case
            lead = 0
        stream = np.concatenate([epoch[:, :lead][:, ::-1], epoch], axis=1)
        bad = np.zeros(stream.shape[1], dtype=bool)
        bad[: max(0, lead - (self._span_samples() - self._window_n))] = True
        return self._flag_quality(stream, bad)

    def _min_epoch_samples(self) -> int:
        """Samples an epoch needs for one window (delays may reach into the warm-up)."""
        return (self._hop_n * (self._n_items() - 1) + self._item_span()
                - (self._span_samples() - self._window_n))

    def fit(self, X, y):
        """Calibrate on epochs ``X (n_trials, n_channels, n_times)`` from cue onset.

        ``y`` is the target frequency of each trial in Hz, 0.0 for rest.
        """
        X, y = check_labelled_epochs(X, y)
        if hasattr(self, "n_channels_in_") and X.shape[1] != self.n_channels_in_:
            del self._buffer  # a new fit may change the channel count
        self._setup(X.shape[1])
        unknown = sorted(set(y.tolist()) - set(self._freqs.tolist()) - {0.0})
        if unknown:
            raise ValidationError("y", f"0.0 (rest) or one of {self._freqs.tolist()}", unknown)
        self._check_epochs_quality(X)
        feats = self._epoch_features(X)
        self._calibrate(feats, y)
        return self

    def _last_decisions(self, X) -> list[Decision]:
        """The decision on each epoch of ``X``: the one made on its last window."""
        X = as_array(X, "X", np.float64)
        if X.ndim != 3:
            raise ValidationError("X", "a 3-D array (n_trials, n_channels, n_times)", X.shape)
        if not np.isfinite(X).all():
            raise ValidationError("X", "finite samples", "NaN or inf")
        if self.requires_fit and not self._fitted():
            raise NotFittedError(f"{type(self).__name__}: call fit(X, y) before predict")
        expected = getattr(self, "n_channels_in_", None)
        if expected is not None and X.shape[1] != expected:
            raise ValidationError("X", f"{expected} channels (axis 1), as fitted", X.shape[1])
        # Offline scoring runs on a copy, so the live stream state (filters, buffer) of
        # this detector is left exactly as it was. Each epoch is streamed on its own, after
        # a mirrored warm-up that only settles the filters, and scored by its last decision,
        # which ends on the epoch's last sample (_epoch_stream).
        offline = copy.deepcopy(self)
        offline._ensure_setup(X.shape[1])
        out = []
        for epoch in X:
            stream, bad = offline._epoch_stream(epoch)
            offline._reset_state()
            decisions = offline._decisions(stream, bad)
            if bad[stream.shape[1] - X.shape[2]:].any():
                # an epoch the quality check flags: no decision (rest, no scores)
                t = decisions[-1].time if decisions else 0.0
                out.append(offline._bad_decision(t))
                continue
            if not decisions or np.isnan(decisions[-1].scores).all():
                raise ValidationError(
                    "X", f"epochs of at least {offline._min_epoch_samples()} samples "
                    f"({offline._min_epoch_samples() / offline._sfreq:g} s) for one window",
                    X.shape[2])
            out.append(decisions[-1])
        return out

    def predict(self, X) -> np.ndarray:
        """Offline use: the label of the last window of each epoch (0.0 = rest/none).

        The last window ends on the epoch's last sample, so an epoch as long as the
        window (plus nothing for delays or hop alignment) is decided on as given.
        """
        labels = [d.label for d in self._last_decisions(X)]
        return np.asarray([0.0 if label is None else label for label in labels])

    def decision_function(self, X) -> np.ndarray:
        """Offline use: the scores ``(n_epochs, n_scores)`` of each epoch's last window.

        ``Decision.scores`` of that window: one per target frequency (per class of
        ``classes_``, rest first, for the calibrated detector).
        """
        return np.stack([d.scores for d in self._last_decisions(X)])

    def score(self, X, y) -> float:
        """Accuracy of :meth:`predict` (rest counted as 0.0)."""
        return float(np.mean(self.predict(X) == np.asarray(y, dtype=np.float64)))

    # ---- subclass hooks ---------------------------------------------------------------
    def _item_span(self) -> int:
        """Samples one item reads from the buffer (for bad-sample bookkeeping)."""
        return self._hop_n

    def _n_items(self) -> int:
        raise NotImplementedError

    def _item(self):
        raise NotImplementedError

    def _features(self) -> np.ndarray:
        raise NotImplementedError

    def _decide(self, features: np.ndarray, t: float) -> Decision:
        raise NotImplementedError

    def _calibrate(self, features: list[np.ndarray], y: np.ndarray) -> None:
        raise NotImplementedError

    def _n_scores(self) -> int:
        return len(self._freqs)

