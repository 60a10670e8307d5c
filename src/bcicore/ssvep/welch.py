"""The seed's SSVEP detector: averaged Hamming-window FFT power at the target bins."""

from __future__ import annotations

import numpy as np

from .._validation import check_int, check_nonnegative
from ..errors import ValidationError
from ..protocols import Decision
from ..signal.spectral import dft_tables, ring_segment_power, welch_scale
from ..stream.base import StreamingDetector
from .rest import fit_rest

__all__ = ["WelchSSVEP"]


class WelchSSVEP(StreamingDetector):
    """The seed's SSVEP detector: averaged Hamming-window FFT power at the target bins.

    Every ``hop`` seconds the last ``window`` seconds are mean-removed, Hamming-tapered and
    transformed; the power :math:`P_m(f) = |\\mathrm{DFT}(w \\cdot x_m)(f)|^2` of the newest
    segment joins the previous ones and the score of target :math:`f_k` is

    .. math:: s_k = \\frac{1}{M C} \\sum_{m=1}^{M} \\sum_{c=1}^{C} P_{m,c}(f_k),

    the mean over the last ``n_average`` segments and the selected channels. The label is
    :math:`\\arg\\max_k s_k`; when calibrated with rest trials, the user is at rest when
    :math:`\\log \\sum_k s_k` is below the learned threshold. With ``n_average`` segments of
    50 % overlap this equals :func:`scipy.signal.welch` over the last
    ``window + (n_average - 1) * hop`` seconds, updated at the cost of one segment per hop.

    Parameters
    ----------
    sfreq : float
        Sampling frequency in Hz.
    freqs : sequence of float
        Target flicker frequencies in Hz (each rounded to the nearest DFT bin).
    window : float
        Segment length in seconds (1 s in the seed).
    hop : float
        Seconds between segments and decisions (0.5 s in the seed).
    n_average : int
        Segments averaged per decision (8 in the seed, i.e. 4.5 s of signal).
    channels : sequence of int, optional
        Input channels to use (all by default); power is averaged over them.
    bipolar : sequence of (int, int), optional
        Pairs ``(a, b)`` whose difference ``a - b`` forms a channel (the seed's Oz-Cz).
    notch : float, optional
        Line-noise frequency in Hz removed by a causal IIR notch (Q = 30).
    band : (float or None, float or None), optional
        Causal 4th-order Butterworth band-pass before the FFT (None: none, as the seed).
    on_bad : {"raise", "skip"}
        Non-finite samples raise, or are marked bad (windows holding them yield
        ``label=None, confident=False``).
    buffer_length : float, optional
        Ring-buffer length in seconds (default: the window).
    rest_margin : float
        Band around the rest threshold, in pooled standard deviations, with
        ``confident=False``.
    quality : dict, optional
        Signal-quality settings (:data:`~bcicore.stream.quality.QUALITY_PARAMS`, e.g.
        ``{"max_amplitude": 0.4}`` for an amplifier of +-400 mV streaming volts): windows
        holding samples the :class:`~bcicore.stream.quality.QualityMonitor` flags
        (non-finite, saturated, stuck, flat, clipped) yield ``label=None,
        confident=False``.

    References
    ----------
    Chae, Jeong, Jo, "Toward brain-actuated humanoid robots: asynchronous direct control
    using an EEG-based BCI", IEEE Trans. Robotics 28(5), 2012.
    """

    def __init__(self, sfreq=256.0, freqs=(12.0, 15.0, 20.0), window=1.0, hop=0.5,
                 n_average=8, channels=None, bipolar=None, notch=None, band=None,
                 on_bad="raise", buffer_length=None, rest_margin=0.25, quality=None):
        self.sfreq = sfreq
        self.freqs = freqs
        self.window = window
        self.hop = hop
        self.n_average = n_average
        self.channels = channels
        self.bipolar = bipolar
        self.notch = notch
        self.band = band
        self.on_bad = on_bad
        self.buffer_length = buffer_length
        self.rest_margin = rest_margin
        self.quality = quality

    def _check_params(self) -> None:
        super()._check_params()
        check_int(self.n_average, "n_average", 1, 10_000)
        check_nonnegative(self.rest_margin, "rest_margin")
        n = self._window_n
        self._bins = np.rint(self._freqs * n / self._sfreq).astype(np.int64)
        if np.unique(self._bins).size != self._bins.size:
            raise ValidationError("freqs", f"frequencies in distinct {self._sfreq / n:g} Hz bins "
                                  f"of a {self.window} s window", self._freqs.tolist())
        taper = np.hamming(n)
        cos_t, sin_t = dft_tables(n, self._bins, taper)
        self._cos, self._sin = cos_t, sin_t
        self._tsum = np.stack([cos_t.sum(axis=1), sin_t.sum(axis=1)])
        self._scale = welch_scale(taper, self._sfreq, self._bins, n)

    def _item_span(self) -> int:
        return self._window_n

    def _n_items(self) -> int:
        return int(self.n_average)

    def _reset_items(self) -> None:
        # spectra of the last n_average segments, written in place (no allocation per hop)
        self._ring = np.zeros((int(self.n_average), self._n_ch, len(self._bins)))
        self._slot = 0

    def _item(self):
        # one numba call per hop: the newest segment's power into the ring, and the mean of
        # the ring (which is the window's score once n_average segments exist)
        buf = self._buffer
        n = self._window_n  # held: _item runs once _first_item_at() samples are written
        self._mean = np.empty(len(self._bins))
        ring_segment_power(buf.data, buf.newest_start(n), n, self._cos, self._sin,
                           self._tsum, self._scale, self._ring, self._slot, self._mean)
        self._slot = (self._slot + 1) % len(self._ring)
        return self._slot

    def _features(self) -> np.ndarray:
        return self._mean  # (n_freqs,): mean power over the last n_average segments

    def _activation(self, power: np.ndarray) -> float:
        return float(np.log(np.sum(power) + 1e-300))

    def rest_activation(self, scores: np.ndarray) -> float:
        """Rest-model activation from a decision's scores (the target powers)."""
        return self._activation(scores)

    def _decide(self, features, t) -> Decision:
        label: float | None = float(self._freqs[features.argmax()])
        confident = True
        rest = getattr(self, "rest_", None)
        if rest is not None:
            a = self._activation(features)
            confident = bool(rest.confident(a))
            if rest.is_rest(a):
                label = None
        return Decision(label, features, t, confident)

    def _calibrate(self, features, y) -> None:
        activation = [np.array([self._activation(f) for f in fe]) for fe in features]
        self.rest_ = fit_rest(activation, y, self.rest_margin)
        self.classes_ = self._freqs.copy()

