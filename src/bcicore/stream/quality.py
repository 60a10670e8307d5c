"""Signal quality: the one check every detector applies to its own input, whoever calls it.

A detector fed a dead or clipped channel still returns decisions, and often confident
ones: a constant chunk through a band-pass and a canonical correlation gives correlations
of rounding noise, a +-0.4 V square wave from a saturated amplifier passes any
scale-invariant feature unchanged. :class:`QualityMonitor` follows every monitored
channel across chunks (so what it finds does not depend on how the stream is cut) and
marks the samples at which some channel is

* ``"nonfinite"``: NaN or inf;
* ``"saturated"``: :math:`|x| \\ge` ``max_amplitude`` (the amplifier's input range), or
  at the rails of an integer converter;
* ``"constant"``: the channel repeated one value for ``constant_run`` seconds (at least
  :data:`MIN_CONSTANT_RUN` samples);
* ``"flat"``: over the last ``flat_window`` seconds (:math:`W` samples) its
  peak-to-peak :math:`p = \\max x - \\min x` is below ``flat`` *or* within ``flat_steps``
  ADC steps, :math:`p \\le k\\,q` with :math:`q` the smallest non-zero difference
  between consecutive samples of the window (a shorted input: a DC level plus +-1 step);
  with at least a quarter of the window's steps non-zero (a window mostly made of a
  stuck stretch changes rarely);
* ``"clipped"``: at least ``clip_fraction`` of the window's samples sit exactly on its
  maximum or its minimum, and each of the two holds at least a quarter of that (a
  saturated amplifier between its rails, in any unit: the +-0.4 V square wave).

Every detector (:class:`~bcicore.stream.base.StreamingDetector` and
:class:`~bcicore.p300.online.P300StreamDetector`) keeps one monitor built from its
``quality`` parameter and no decision comes from a window holding a marked sample; the
online runner keeps one with the same settings to withhold marked samples and publish
``"bci.quality"``. A run (constant, flat, clipped) is recognised at its :math:`W`-th (or
``MIN_CONSTANT_RUN``-th) sample; its earlier samples are then marked too
(:attr:`ChannelFlags.onset_bad`, :attr:`ChannelFlags.back`), which a detector can use
only for samples it has not decided from yet.

Defaults, against the real recordings here (ssvep-exo in volts, p300-unicorn and
p300-bci2000 in microvolts; over every 125 ms window of every channel): their
peak-to-peak is at least 5.2 mV / 2.6 uV (``flat`` 1e-7 is 0.1 uV in volts), at least
7.0 ADC steps (``flat_steps`` 3), at most 12.5 % of a window lies on its extremes
(``clip_fraction`` 0.5) and a value repeats for at most 3 samples (``MIN_CONSTANT_RUN``
8). ssvep-exo reaches 0.498 V, so no input range is assumed by default.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import cast

import numpy as np

from .._validation import as_array, check_fraction, check_int, check_nonnegative, check_positive
from ..errors import ValidationError
from ._quality_kernel import flag_samples

__all__ = ["QualityMonitor", "ChannelFlags", "REASONS", "MAX_AMPLITUDE",
           "MIN_CONSTANT_RUN", "QUALITY_PARAMS", "quality_monitor"]

#: Reasons a sample is marked bad, in the order they are checked (code = index + 1).
REASONS = ("nonfinite", "saturated", "constant", "flat", "clipped")
#: Default input range: the largest magnitude a sample may have in any unit EEG is
#: streamed in (1 V in microvolts, 1 MV in volts). Set ``max_amplitude`` to the
#: amplifier's range (e.g. 0.4 for +-400 mV in volts) to flag clipping at it.
MAX_AMPLITUDE = 1e6
#: Fewest repeats of one value that make a channel stuck: real EEG repeats a value for
#: at most 3 samples (ssvep-exo, p300-bci2000; p300-unicorn never repeats one).
MIN_CONSTANT_RUN = 8
#: Keyword parameters of :class:`QualityMonitor` a detector's ``quality`` dict may set.
QUALITY_PARAMS = ("max_amplitude", "flat", "flat_steps", "flat_window", "constant_run",
                  "clip_fraction", "rails")


@dataclass(frozen=True)
class ChannelFlags:
    """What the newest chunk held, per monitored channel.

    Attributes
    ----------
    bad : ndarray of bool, shape (n_samples,)
        Samples at which at least one monitored channel was flagged, from the moment a
        run was recognised (causal: what a detector can know at that sample).
    reasons : dict of int -> str
        Monitored channel index -> the first reason (one of :data:`REASONS`) it was
        flagged for in this chunk; channels not flagged are absent.
    onset_bad : ndarray of bool, shape (n_samples,)
        ``bad`` plus the samples of this chunk that belong to a run recognised later in
        it (a run's first samples, before it could be recognised).
    back : int
        Samples *before* this chunk that belong to a run recognised in it.
    """

    bad: np.ndarray
    reasons: dict[int, str]
    onset_bad: np.ndarray = None  # type: ignore[assignment]  # None: ``bad``
    back: int = 0

    def __post_init__(self) -> None:
        if self.onset_bad is None:
            object.__setattr__(self, "onset_bad", self.bad)
        object.__setattr__(self, "_any", bool(self.onset_bad.any()))

    @property
    def any(self) -> bool:
        """True when some sample of the chunk is bad (with its run's onset)."""
        return self._any  # type: ignore[attr-defined, no-any-return]


class QualityMonitor:
    """Marks samples of a stream at which a monitored channel is dead, stuck or clipped.

    Parameters
    ----------
    n_channels : int
        Channels of the stream.
    sfreq : float
        Sampling rate in Hz.
    picks : sequence of int, optional
        Channels the detector uses (all by default); a bad unused channel (a trigger or
        auxiliary input) does not stop decisions.
    max_amplitude : float
        Input range, in the stream's unit: a sample with :math:`|x| \\ge` this is
        saturated. Set it to the amplifier's range (e.g. 0.4 for +-400 mV in volts);
        the default (:data:`MAX_AMPLITUDE`) only rejects what cannot be EEG in any unit.
    flat : float
        Peak-to-peak, in the stream's unit, below which a channel is flat over
        ``flat_window`` (1e-7: 0.1 uV in volts).
    flat_steps : float
        A channel whose peak-to-peak over ``flat_window`` is at most this many ADC steps
        (the window's smallest non-zero sample-to-sample difference) is flat, whatever
        the unit. 0 disables the rule.
    flat_window : float
        Seconds (at least 2 samples) over which ``flat``, ``flat_steps`` and
        ``clip_fraction`` are measured.
    constant_run : float
        Seconds of one repeated value that make a channel stuck (at least
        :data:`MIN_CONSTANT_RUN` samples).
    clip_fraction : float
        Fraction of the window's samples exactly on its maximum or minimum at or above
        which the channel is clipped (in (0, 1]; 1 keeps only two-valued windows).
    rails : (float, float), optional
        ``(low, high)`` codes of an integer converter: samples at either are saturated.
    """

    def __init__(self, n_channels: int, sfreq: float, picks=None, *,
                 max_amplitude: float = MAX_AMPLITUDE, flat: float = 1e-7,
                 flat_steps: float = 3.0, flat_window: float = 0.125,
                 constant_run: float = 0.03, clip_fraction: float = 0.5,
                 rails: tuple[float, float] | None = None):
        self.n_channels = check_int(n_channels, "n_channels")
        self.sfreq = check_positive(sfreq, "sfreq")
        if picks is None:
            picks = range(self.n_channels)
        try:
            picks = [int(p) for p in picks]
        except (TypeError, ValueError):
            raise ValidationError("picks", "channel indices", picks) from None
        if not picks or any(not 0 <= p < self.n_channels for p in picks):
            raise ValidationError("picks", f"channel indices in [0, {self.n_channels})",
                                  picks)
        self.picks = np.asarray(sorted(set(picks)), dtype=np.int64)
        self._others = np.setdiff1d(np.arange(self.n_channels), self.picks)
        self._clean: ChannelFlags | None = None  # the flags of a clean chunk, reused
        self.others_finite = True
        self.flat = check_positive(flat, "flat")
        self.max_amplitude = check_positive(max_amplitude, "max_amplitude")
        self.flat_steps = check_nonnegative(flat_steps, "flat_steps")
        self.clip_fraction = check_fraction(clip_fraction, "clip_fraction",
                                            "the window's samples")
        self._flat_n = max(2, int(round(check_positive(flat_window, "flat_window")
                                        * self.sfreq)))
        self._hop = max(1, self._flat_n // 4)  # block of the kernel's window bound
        self._run_n = max(MIN_CONSTANT_RUN,
                          int(round(check_positive(constant_run, "constant_run")
                                    * self.sfreq)))
        if rails is not None:
            try:
                low, high = (float(v) for v in rails)
            except (TypeError, ValueError):
                raise ValidationError("rails", "(low, high) numbers", rails) from None
            if not low < high:
                raise ValidationError("rails", "(low, high) with low < high", rails)
            rails = (low, high)
        self.rails = rails
        lo, hi = rails if rails is not None else (-np.inf, np.inf)
        self._fparams = np.array([self.flat, self.flat_steps, self.clip_fraction,
                                  self.max_amplitude, lo, hi])
        self.counts = dict.fromkeys(REASONS, 0)
        self.reset()

    @property
    def lookahead(self) -> int:
        """Samples after a run's first sample by which it is always recognised."""
        return max(self._flat_n, self._run_n) - 1

    def reset(self) -> None:
        """Forget the stream's history (after a gap the old samples do not continue)."""
        n_ch, w = self.picks.size, self._flat_n
        # samples since reset, repeats of a constant channel, window, block
        # (and whether a non-finite chunk is refused, per call)
        self._iparams = np.array([0, self._run_n, self._flat_n, self._hop, 0],
                                 dtype=np.int64)
        # repeat count, newest non-finite sample, previous sample in a recognised run
        self._ints = np.zeros((n_ch, 3), dtype=np.int64)
        self._ints[:, 1] = -1
        self._tail = np.zeros((n_ch, w))  # the last window's samples, oldest first
        self._reserve(0)

    def _reserve(self, n: int) -> None:
        """Scratch and zeroed code buffers for chunks of up to ``n`` samples (grown to
        the largest chunk seen: a steady stream allocates nothing per chunk)."""
        if n <= getattr(self, "_capacity", -1):
            return
        n_ch, w = self.picks.size, self._flat_n
        self._capacity = n = max(n, 64)
        self._codes = np.zeros((n_ch, n), dtype=np.int8)
        self._onset = np.zeros((n_ch, n), dtype=np.bool_)
        self._e = np.empty(w + n)
        self._bs = np.empty((7, (w + n) // self._hop + 2))

    def update(self, chunk, rails: tuple[float, float] | None = None) -> ChannelFlags:
        """Flags for ``chunk`` ``(n_channels, n)``; advances the history by ``n`` samples.

        ``rails`` (e.g. an integer chunk's dtype limits) add to the configured ones.
        Afterwards :attr:`others_finite` tells whether the channels not monitored were
        all finite in this chunk (a caller keeps their NaN out of its filters).
        """
        return cast(ChannelFlags, self._update(chunk, rails, False))

    def update_if_finite(self, chunk,
                         rails: tuple[float, float] | None = None) -> ChannelFlags | None:
        """:meth:`update`, or None without any change when ``chunk`` holds a non-finite
        sample on any channel (for a caller that refuses such chunks: the look is made
        in the compiled pass, cheaper than a separate one)."""
        return self._update(chunk, rails, True)

    def _update(self, chunk, rails: tuple[float, float] | None,
                finite_only: bool) -> ChannelFlags | None:
        """See :meth:`update` and :meth:`update_if_finite`."""
        x = chunk
        if type(x) is not np.ndarray or x.dtype != np.float64:
            x = as_array(chunk, "chunk", np.float64)
        if x.ndim != 2 or x.shape[0] != self.n_channels:
            raise ValidationError("chunk", f"a 2-D array with {self.n_channels} rows",
                                  x.shape)
        n = x.shape[1]
        if n > self._capacity:
            self._reserve(n)
        fparams = self._fparams
        if rails is not None:
            fparams = fparams.copy()
            fparams[4] = max(fparams[4], float(rails[0]))
            fparams[5] = min(fparams[5], float(rails[1]))
        self._iparams[4] = finite_only
        back, flagged, others_finite = flag_samples(
            x, self.picks, self._others, self._tail, self._ints, self._iparams, fparams,
            self._codes, self._onset, self._e, self._bs)
        if back < 0:
            return None
        self.others_finite = others_finite
        if not flagged:  # the common case: one read-only all-good ChannelFlags per size
            clean = self._clean
            if clean is None or clean.bad.size != n:
                empty = np.zeros(n, dtype=bool)
                empty.setflags(write=False)
                clean = self._clean = ChannelFlags(empty, {}, empty, 0)
            return clean
        codes, onset = self._codes[:, :n], self._onset[:, :n]
        reasons: dict[int, str] = {}
        for c in np.flatnonzero(codes.any(axis=1)).tolist():
            reasons[int(self.picks[c])] = REASONS[int(codes[c][codes[c] > 0].min()) - 1]
        for k, reason in enumerate(REASONS, start=1):
            self.counts[reason] += int((codes == k).any(axis=0).sum())
        flags = ChannelFlags(np.asarray(codes.any(axis=0)), reasons,
                             np.asarray(onset.any(axis=0)), int(back))
        codes[:] = 0  # zeroed again for the next chunk
        onset[:] = False
        return flags


def quality_monitor(quality, n_channels: int, sfreq: float, picks=None) -> QualityMonitor:
    """The :class:`QualityMonitor` of a detector's ``quality`` parameter.

    ``quality`` is None (the defaults) or a mapping of :data:`QUALITY_PARAMS` to values,
    e.g. ``{"max_amplitude": 0.4}`` for an amplifier of +-400 mV streaming volts.
    """
    if quality is None:
        quality = {}
    if not isinstance(quality, Mapping):
        raise ValidationError("quality", f"None or a dict of {list(QUALITY_PARAMS)}",
                              quality)
    unknown = sorted(set(map(str, quality)) - set(QUALITY_PARAMS))
    if unknown:
        raise ValidationError("quality", f"keys among {list(QUALITY_PARAMS)}", unknown)
    return QualityMonitor(n_channels, sfreq, picks, **dict(quality))
