"""Training-free SSVEP detection by time-delay embedded (filter-bank) CCA."""

from __future__ import annotations

import numbers

import numpy as np

from .._validation import check_nonnegative, check_number, check_numbers
from ..errors import ValidationError
from ..protocols import Decision
from ..signal.filters import bands_to_sos
from ..signal.moments import BlockMoments, canonical_correlations
from ..stream.base import StreamingDetector
from .adapt import ScoreRecentring
from .reduction import StreamSubspace
from .rest import fit_rest

__all__ = ["TDCCASSVEP"]


class TDCCASSVEP(StreamingDetector):
    """Training-free SSVEP detection by time-delay embedded (filter-bank) CCA.

    For each band :math:`b` and window :math:`w` the window's channels and their delayed
    copies :math:`\\tilde X_b = [x_c(t - \\ell)]_{c, \\ell}` are correlated with the
    references :math:`Y_k = [\\sin 2\\pi h f_k t, \\cos 2\\pi h f_k t]_{h=1..H}`; the score of
    target :math:`k` sums the weighted squared largest canonical correlations

    .. math:: s_k = \\sum_w \\sum_b c_b\\, \\rho_{w,b,k}^2, \\qquad
              \\rho_{w,b,k} = \\max_{u, v} \\operatorname{corr}(u^\\top \\tilde X_{w,b},
              v^\\top Y_k), \\qquad c_b = b^{-1.25} + 0.25,

    computed from the window's covariances :math:`C = L L^\\top` as the largest singular
    value of :math:`L_{xx}^{-1} C_{xy} L_{yy}^{-\\top}`. Several windows (``window`` a
    sequence) add their evidence: a shorter one follows a gaze shift sooner, a longer one
    is steadier. With ``adapt`` each score is re-centred on its running mean over the
    stream (:class:`~bcicore.ssvep.adapt.ScoreRecentring`), a causal and unsupervised
    adaptation to the session that removes the background's bias toward low
    frequencies; the label is the argmax of the re-centred scores, which are what
    ``Decision.scores`` holds. The rest threshold (after ``fit`` with rest trials) acts on
    the raw best score :math:`\\max_k s_k`.

    The covariances are kept as running sums of per-hop blocks
    (:class:`~bcicore.signal.moments.BlockMoments`), so a decision costs one block of
    moments plus one Cholesky factorisation per band and window, of size
    ``n_channels * len(lags)``. On a high-density cap either select channels
    (``channels``, e.g. the occipital ones) or let more than ``n_components`` channels be
    reduced to the ``n_components`` directions of most target-frequency power, estimated
    from the stream itself (:class:`~bcicore.ssvep.reduction.StreamSubspace`, training-free
    and causal; re-estimated once per longest window): the cost then grows as
    ``n_channels^2`` for one covariance update per hop instead of ``(4 n_channels)^3``.

    Parameters
    ----------
    sfreq, freqs, channels, bipolar, notch, on_bad, buffer_length, rest_margin, quality
        As in :class:`WelchSSVEP`.
    window : float or sequence of float
        Window length(s) in seconds, each a multiple of ``hop``.
    hop : float
        Seconds between decisions.
    n_harmonics : int
        Harmonics :math:`H` in the references (all must lie below Nyquist).
    lags : sequence of int
        Delays :math:`\\ell` in samples of the embedding (``(0,)`` = plain CCA).
    band : (float, float)
        Causal band-pass applied when ``bands`` is None.
    bands : sequence of (float, float), optional
        Filter bank; each band is a causal 4th-order Butterworth band-pass.
    ridge : float
        Relative ridge added to the covariance diagonals (keeps flat channels finite).
    neighbours : sequence of float
        Extra reference frequencies at :math:`f_k + \\delta` (features of subclasses only).
    adapt : bool
        Re-centre the scores on their running mean over the stream.
    adapt_prior : float
        Seconds of decisions the zero prior of the running mean weighs.
    adapt_memory : float, optional
        Time constant in seconds of forgetting in the running mean (None: none).
    n_components : int, optional
        Reduce more channels than this to as many stream-estimated SSVEP directions
        (None: never reduce).

    References
    ----------
    Lin, Zhang, Wu, Gao, "Frequency recognition based on canonical correlation analysis
    for SSVEP-based BCIs", IEEE TBME 53(12), 2006. Chen, Wang, Gao, Jung, Gao,
    "Filter bank canonical correlation analysis for implementing a high-speed SSVEP-based
    brain-computer interface", J. Neural Eng. 12(4), 2015.
    """

    _multi_window = True

    def __init__(self, sfreq=256.0, freqs=(12.0, 15.0, 20.0), window=(2.5, 3.0), hop=0.25,
                 n_harmonics=2, lags=(0, 1, 2, 3), band=(5.0, 45.0), bands=None,
                 channels=None, bipolar=None, notch=None, on_bad="raise",
                 buffer_length=None, ridge=1e-6, neighbours=(), rest_margin=0.25,
                 adapt=True, adapt_prior=10.0, adapt_memory=None, n_components=16,
                 quality=None):
        self.sfreq = sfreq
        self.freqs = freqs
        self.window = window
        self.hop = hop
        self.n_harmonics = n_harmonics
        self.lags = lags
        self.band = band
        self.bands = bands
        self.channels = channels
        self.bipolar = bipolar
        self.notch = notch
        self.on_bad = on_bad
        self.buffer_length = buffer_length
        self.ridge = ridge
        self.neighbours = neighbours
        self.rest_margin = rest_margin
        self.adapt = adapt
        self.adapt_prior = adapt_prior
        self.adapt_memory = adapt_memory
        self.n_components = n_components
        self.quality = quality

    # ---- parameters -------------------------------------------------------------------
    def _check_params(self) -> None:
        check_numbers(self.lags, "lags", 0, 10_000, integer=True, distinct=True)
        lags = np.asarray(self.lags)
        if lags.ndim != 1 or lags.size < 1 or not np.issubdtype(lags.dtype, np.integer) \
                or lags.min() < 0 or np.unique(lags).size != lags.size:
            raise ValidationError("lags", "distinct non-negative integer delays", self.lags)
        self._lags = lags.astype(np.int64)
        self._max_lag = int(lags.max())
        super()._check_params()
        if any(w % self._hop_n for w in self._windows_n):
            raise ValidationError("window", f"multiples of hop={self.hop} s", self.window)
        if not isinstance(self.n_harmonics, numbers.Integral) or self.n_harmonics < 1:
            raise ValidationError("n_harmonics", "an integer >= 1", self.n_harmonics)
        check_numbers(self.neighbours, "neighbours", min_len=0)
        check_number(self.ridge, "ridge", 0.0)
        check_nonnegative(getattr(self, "rest_margin", 0.0), "rest_margin")
        check_number(self.adapt_prior, "adapt_prior", 0.0)
        check_number(self.adapt_memory, "adapt_memory", 0.0, low_open=True, allow_none=True)
        offsets = np.asarray(self.neighbours, dtype=np.float64).ravel()
        ref_freqs = np.concatenate([self._freqs] + [self._freqs + o for o in offsets])
        if np.any(ref_freqs <= 0) or np.any(offsets == 0):
            raise ValidationError("neighbours", "non-zero offsets in Hz keeping every "
                                  "reference frequency positive", self.neighbours)
        self._ref_freqs = ref_freqs
        top = ref_freqs.max() * self.n_harmonics
        if top >= self._sfreq / 2:
            raise ValidationError("n_harmonics", f"harmonics below Nyquist {self._sfreq / 2} Hz",
                                  f"{self.n_harmonics} (up to {top} Hz)")
        if not isinstance(self.ridge, numbers.Real) or self.ridge < 0:
            raise ValidationError("ridge", "a non-negative number", self.ridge)
        if not isinstance(self.adapt, bool | np.bool_):
            raise ValidationError("adapt", "True or False", self.adapt)
        if self.n_components is not None and (
                not isinstance(self.n_components, numbers.Integral) or self.n_components < 1
                or isinstance(self.n_components, bool)):
            raise ValidationError("n_components", "an integer >= 1 or None", self.n_components)

    def _filter_bank(self):
        if self.bands is None:
            return super()._filter_bank()
        if len(self.bands) < 1:
            raise ValidationError("bands", "at least one (low, high) band", self.bands)
        return bands_to_sos(self.bands, self._sfreq)

    def _band_weights(self) -> np.ndarray:
        b = np.arange(1, self._n_bands + 1, dtype=np.float64)
        return b**-1.25 + 0.25

    def _span_samples(self) -> int:
        # the whole window: a new stream projection rebuilds its blocks from the buffer
        return self._window_n + self._max_lag

    def _first_item_at(self) -> int:
        return self._hop_n  # delays reaching before the first sample see zeros

    def _item_span(self) -> int:
        return self._hop_n + self._max_lag

    def _n_items(self) -> int:
        return self._window_n // self._hop_n

    # ---- items: per-hop block moments -------------------------------------------------
    def _omegas(self) -> np.ndarray:
        """Angular frequency of every (reference frequency, harmonic), in reference order."""
        h = np.arange(1, int(self.n_harmonics) + 1)
        return (2 * np.pi * self._ref_freqs[:, None] * h[None, :]).ravel()

    def _moment_channels(self) -> list[np.ndarray]:
        """Channel groups (rows of the filtered signal) each with its own moments."""
        if self._reduces():
            return [np.arange(int(self.n_components))]
        return [np.arange(self._n_ch)]

    def _reduces(self) -> bool:
        """Whether the channels are reduced to a stream-estimated SSVEP subspace."""
        return self.n_components is not None and self._n_ch > int(self.n_components)

    def _group_lags(self, group: int) -> np.ndarray:
        """Delays of the embedding of a channel group."""
        return self._lags

    def _reset_items(self) -> None:
        windows = [w // self._hop_n for w in self._windows_n]
        self._moments = [BlockMoments(len(rows), self._n_bands, self._group_lags(g),
                                      self._omegas(), self._hop_n, self._sfreq, windows)
                         for g, rows in enumerate(self._moment_channels())]
        self._subspace = (StreamSubspace(self._n_ch, len(self._ref_freqs), windows[-1])
                          if self._reduces() else None)
        self._projection: np.ndarray | None = None
        self._since_projection = 0
        self._recentring = (ScoreRecentring(len(self._freqs), self.adapt_prior / self.hop,
                                            None if self.adapt_memory is None
                                            else self.adapt_memory / self.hop)
                            if self.adapt else None)

    def _block(self, end: int) -> np.ndarray:
        """The block ending at sample ``end`` plus ``max(lags)`` earlier samples,
        ``(n_bands, n_channels, hop + max_lag)``; delays before the first sample see zeros."""
        need = self._hop_n + self._max_lag
        have = min(need, end)
        x = self._buffer.latest(have, end)
        if have < need:
            x = np.concatenate([np.zeros((x.shape[0], need - have)), x], axis=1)
        return x.reshape(self._n_bands, self._n_ch, need)

    def _item(self):
        x = self._block(self._n_seen)
        t0 = (self._n_seen - self._hop_n) / self._sfreq
        if self._subspace is not None:
            self._reduced_item(x, t0)
            return None
        for rows, moments in zip(self._moment_channels(), self._moments):
            moments.push(x[:, rows], t0)
        return None

    def _reduced_item(self, x: np.ndarray, t0: float) -> None:
        moments, subspace = self._moments[0], self._subspace
        assert subspace is not None
        subspace.update(x[0, :, self._max_lag:], moments.refs(t0))
        self._since_projection += 1
        if self._projection is not None and self._since_projection < moments.n_blocks:
            moments.push(np.einsum("ck,bcn->bkn", self._projection, x), t0)
        elif subspace.ready:
            # a new projection: the window's blocks are recomputed under it from the buffer
            self._projection = subspace.projection(int(self.n_components))
            self._since_projection = 0
            moments.reset()
            for back in range(moments.n_blocks - 1, -1, -1):
                end = self._n_seen - back * self._hop_n
                block = self._block(end) if end > 0 else np.zeros_like(x)
                moments.push(np.einsum("ck,bcn->bkn", self._projection, block),
                             (end - self._hop_n) / self._sfreq)

    # ---- features and decisions -------------------------------------------------------
    def _covariances(self, group: int = 0):
        """Covariances of every window of a channel group, stacked on a leading axis:
        ``cxx (n_windows, n_bands, d, d)``, ``cxy (n_windows, n_bands, d, n_ref)``,
        ``cyy (n_windows, n_ref, n_ref)``."""
        moments = self._moments[group]
        n = np.asarray(self._windows_n, dtype=np.float64)
        sxx, sxy, sx, sy, syy = (np.stack(parts) for parts in zip(
            *(moments.sums(i) for i in range(len(n)))))
        mx, my = sx / n[:, None, None], sy / n[:, None]
        cxx = sxx / n[:, None, None, None] - mx[..., :, None] * mx[..., None, :]
        cxy = sxy / n[:, None, None, None] - mx[..., :, None] * my[:, None, None, :]
        cyy = syy / n[:, None, None] - my[:, :, None] * my[:, None, :]
        return cxx, cxy, cyy

    def _correlations(self, group: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """Canonical correlations ``(n_windows, n_bands, n_ref_freqs)`` and log-variances
        ``(n_windows, n_bands)`` of a channel group."""
        cxx, cxy, cyy = self._covariances(group)
        return canonical_correlations(cxx, cxy, cyy[:, None], len(self._ref_freqs),
                                      self.ridge)

    def _features(self) -> np.ndarray:
        rho, logvar = self._correlations()
        return np.concatenate([rho.ravel(), logvar.ravel()])

    def _raw_scores(self, features: np.ndarray) -> np.ndarray:
        n_w, n_b, n_f = len(self._windows_n), self._n_bands, len(self._ref_freqs)
        rho = features[: n_w * n_b * n_f].reshape(n_w, n_b, n_f)[..., : len(self._freqs)]
        return np.einsum("b,wbk->k", self._band_weights(), rho**2)

    def rest_activation(self, scores: np.ndarray) -> float:
        """Rest-model activation from a decision's raw scores: the best target score."""
        return float(np.max(scores))

    def _decide(self, features, t) -> Decision:
        raw = self._raw_scores(features)
        scores = raw if self._recentring is None else self._recentring.update(raw)
        label: float | None = float(self._freqs[int(np.argmax(scores))])
        confident = True
        rest = getattr(self, "rest_", None)
        if rest is not None:
            a = float(raw.max())
            confident = bool(rest.confident(a))
            if rest.is_rest(a):
                label = None
        return Decision(label, scores, t, confident)

    def _calibrate(self, features, y) -> None:
        activation = [np.array([self._raw_scores(f).max() for f in fe]) for fe in features]
        self.rest_ = fit_rest(activation, y, self.rest_margin)
        self.classes_ = self._freqs.copy()
