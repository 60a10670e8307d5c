"""Streaming SSVEP detectors: the seed's Welch/FFT method and two stronger ones.

All three share :class:`bcicore.streaming.StreamingDetector`: causal, stateful filtering,
decisions every ``hop`` seconds from the last ``window`` of signal, ``label=None`` at rest
(once a rest model was calibrated) or when the window holds bad samples.

* :class:`WelchSSVEP` (plugin ``"ssvep-welch"``) — the seed system (Chae et al.): FFT of
  1 s Hamming-windowed segments every 0.5 s, squared magnitude, mean of the last 8
  spectra, argmax over the target bins; rest when the target power is below a threshold.
* :class:`TDCCASSVEP` (``"ssvep-tdcca"``) — training-free canonical correlation analysis
  (Lin et al., IEEE TBME 2006) between a time-delay embedding of the channels and
  sine/cosine references, optionally over a filter bank (Chen et al., J. Neural Eng.
  2015). The delays let the canonical filter be spatio-temporal instead of only spatial.
* :class:`CalibratedCCASSVEP` (``"ssvep-cca-lr"``) — the filter-bank correlations and
  band log-variances as features of a multinomial logistic regression trained on the
  user's calibration epochs, rest included as a class of its own.
"""

from __future__ import annotations

import numbers

import numpy as np
from sklearn.linear_model import LogisticRegression
from sklearn.model_selection import GroupKFold
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler

from . import plugins
from .errors import ValidationError
from .protocols import Decision
from .rest import RestThreshold
from .spectral import _lagged_moments, _ring_segment_power, dft_tables, welch_scale
from .streaming import StreamingDetector, bands_to_sos

__all__ = ["WelchSSVEP", "TDCCASSVEP", "CalibratedCCASSVEP"]


def _fit_rest(activation: list[np.ndarray], y: np.ndarray, margin: float):
    """A RestThreshold from per-epoch activations, or None without rest trials."""
    is_rest = y == 0.0
    if not is_rest.any():
        return None
    if is_rest.all():
        raise ValidationError("y", "target trials besides rest (0.0)", "only rest")
    values = np.concatenate(activation)
    labels = np.concatenate([np.full(len(a), r) for a, r in zip(activation, is_rest)])
    return RestThreshold(margin=margin).fit(values, labels)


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

    References
    ----------
    Chae, Jeong, Jo, "Toward brain-actuated humanoid robots: asynchronous direct control
    using an EEG-based BCI", IEEE Trans. Robotics 28(5), 2012.
    """

    def __init__(self, sfreq=256.0, freqs=(12.0, 15.0, 20.0), window=1.0, hop=0.5,
                 n_average=8, channels=None, bipolar=None, notch=None, band=None,
                 on_bad="raise", buffer_length=None, rest_margin=0.25):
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

    def _check_params(self) -> None:
        super()._check_params()
        if not isinstance(self.n_average, numbers.Integral) or self.n_average < 1:
            raise ValidationError("n_average", "an integer >= 1", self.n_average)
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
        start, _ = buf._span(self._window_n, None)
        self._mean = np.empty(len(self._bins))
        _ring_segment_power(buf.data, start, self._window_n, self._cos, self._sin,
                            self._tsum, self._scale, self._ring, self._slot, self._mean)
        self._slot = (self._slot + 1) % len(self._ring)
        return self._slot

    def _features(self) -> np.ndarray:
        return self._mean  # (n_freqs,): mean power over the last n_average segments

    def _activation(self, power: np.ndarray) -> float:
        return float(np.log(np.sum(power) + 1e-300))

    def _activation_of(self, scores: np.ndarray) -> float:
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
        self.rest_ = _fit_rest(activation, y, self.rest_margin)
        self.classes_ = self._freqs.copy()


class TDCCASSVEP(StreamingDetector):
    """Training-free SSVEP detection by time-delay embedded (filter-bank) CCA.

    For each band :math:`b` the window's channels and their delayed copies
    :math:`\\tilde X_b = [x_c(t - \\ell)]_{c, \\ell}` are correlated with the references
    :math:`Y_k = [\\sin 2\\pi h f_k t, \\cos 2\\pi h f_k t]_{h=1..H}`; the score of target
    :math:`k` is the weighted sum of squared largest canonical correlations

    .. math:: s_k = \\sum_b w_b\\, \\rho_{b,k}^2, \\qquad
              \\rho_{b,k} = \\max_{u, v} \\operatorname{corr}(u^\\top \\tilde X_b, v^\\top Y_k),
              \\qquad w_b = b^{-1.25} + 0.25,

    computed from the window's covariances :math:`C = L L^\\top` as the largest singular
    value of :math:`L_{xx}^{-1} C_{xy} L_{yy}^{-\\top}`. The covariances are kept as sums of
    per-hop blocks (references in stream time, which CCA's invariance to phase permits),
    so a decision costs one block of new moments plus small matrix algebra.

    Parameters
    ----------
    sfreq, freqs, channels, bipolar, notch, on_bad, buffer_length, rest_margin
        As in :class:`WelchSSVEP`.
    window : float
        Window length in seconds; a multiple of ``hop``.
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

    References
    ----------
    Lin, Zhang, Wu, Gao, "Frequency recognition based on canonical correlation analysis
    for SSVEP-based BCIs", IEEE TBME 53(12), 2006. Chen, Wang, Gao, Jung, Gao,
    "Filter bank canonical correlation analysis for implementing a high-speed SSVEP-based
    brain-computer interface", J. Neural Eng. 12(4), 2015.
    """

    def __init__(self, sfreq=256.0, freqs=(12.0, 15.0, 20.0), window=4.0, hop=0.25,
                 n_harmonics=2, lags=(0, 1, 2, 3), band=(5.0, 45.0), bands=None,
                 channels=None, bipolar=None, notch=None, on_bad="raise",
                 buffer_length=None, ridge=1e-6, neighbours=(), rest_margin=0.25):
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

    # ---- parameters -------------------------------------------------------------------
    def _check_params(self) -> None:
        lags = np.asarray(self.lags)
        if lags.ndim != 1 or lags.size < 1 or not np.issubdtype(lags.dtype, np.integer) \
                or lags.min() < 0 or np.unique(lags).size != lags.size:
            raise ValidationError("lags", "distinct non-negative integer delays", self.lags)
        self._lags = lags.astype(np.int64)
        self._max_lag = int(lags.max())
        super()._check_params()
        if self._window_n % self._hop_n:
            raise ValidationError("window", f"a multiple of hop={self.hop} s", self.window)
        if not isinstance(self.n_harmonics, numbers.Integral) or self.n_harmonics < 1:
            raise ValidationError("n_harmonics", "an integer >= 1", self.n_harmonics)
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
        return self._hop_n + self._max_lag

    def _first_item_at(self) -> int:
        return self._hop_n  # delays reaching before the first sample see zeros

    def _item_span(self) -> int:
        return self._hop_n + self._max_lag

    def _n_items(self) -> int:
        return self._window_n // self._hop_n

    # ---- items: per-hop block moments -------------------------------------------------
    def _reset_items(self) -> None:
        n_items, n_bands = self._n_items(), self._n_bands
        d = self._n_ch * len(self._lags)
        h = np.arange(1, int(self.n_harmonics) + 1)
        # angular frequency of every (target, harmonic) pair, in reference-row order
        self._omega = (2 * np.pi * self._ref_freqs[:, None] * h[None, :]).ravel()
        n_ref = 2 * self._omega.size
        # block-local sin/cos over one hop; the block at stream time t0 is a rotation of it
        tau = np.arange(self._hop_n) / self._sfreq
        self._base_sin = np.sin(self._omega[:, None] * tau[None, :])
        self._base_cos = np.cos(self._omega[:, None] * tau[None, :])
        # per-block moment sums of the last n_items blocks, written in place
        self._ring = [np.zeros((n_items, n_bands, d, d)), np.zeros((n_items, n_bands, d, n_ref)),
                      np.zeros((n_items, n_bands, d)), np.zeros((n_items, n_ref)),
                      np.zeros((n_items, n_ref, n_ref))]
        self._slot = 0

    def _block_refs(self) -> np.ndarray:
        """References ``(n_ref, hop)`` of the newest block, in stream time.

        Rows alternate ``sin, cos`` per (target, harmonic); using stream time rather than
        window time keeps a block's moments valid for every window that holds it.
        """
        t0 = (self._n_seen - self._hop_n) / self._sfreq
        s0, c0 = np.sin(self._omega * t0)[:, None], np.cos(self._omega * t0)[:, None]
        refs = np.empty((2 * self._omega.size, self._hop_n))
        refs[0::2] = self._base_sin * c0 + self._base_cos * s0  # sin(w (t0 + tau))
        refs[1::2] = self._base_cos * c0 - self._base_sin * s0  # cos(w (t0 + tau))
        return refs

    def _item(self):
        need = self._hop_n + self._max_lag
        have = min(need, self._buffer.n_written)
        x = self._buffer.latest(have)
        if have < need:  # delays reaching before the first sample see zeros
            x = np.concatenate([np.zeros((x.shape[0], need - have)), x], axis=1)
        refs = self._block_refs()
        slot, (sxx, sxy, sx, sy, syy) = self._slot, self._ring
        for b in range(self._n_bands):
            xb = np.ascontiguousarray(x[b * self._n_ch : (b + 1) * self._n_ch])
            _lagged_moments(xb, self._lags, refs, sxx[slot, b], sxy[slot, b], sx[slot, b],
                            sy[slot])
        syy[slot] = refs @ refs.T
        self._slot = (slot + 1) % self._n_items()
        return slot

    def _on_item(self) -> None:
        # Window sums are re-added from the blocks they hold (never updated by add and
        # subtract), so no rounding error builds up over a long session.
        self._sum = [m.sum(axis=0) for m in self._ring]

    # ---- features and decisions -------------------------------------------------------
    def _correlations(self) -> tuple[np.ndarray, np.ndarray]:
        """Canonical correlations ``(n_bands, n_ref_freqs)`` and band log-variances."""
        sxx, sxy, sx, sy, syy = self._sum
        n = float(self._window_n)
        n_f, h2 = len(self._ref_freqs), 2 * int(self.n_harmonics)
        mx, my = sx / n, sy / n
        cxx = sxx / n - mx[:, :, None] * mx[:, None, :]
        cxy = sxy / n - mx[:, :, None] * my[None, None, :]
        d = cxx.shape[1]
        scale = np.trace(cxx, axis1=1, axis2=2) / d
        logvar = np.log(scale + 1e-300)
        cxx = cxx + (self.ridge * scale + 1e-300)[:, None, None] * np.eye(d)
        a = np.linalg.solve(np.linalg.cholesky(cxx), cxy)  # L_xx^-1 C_xy, every band
        a = a.reshape(self._n_bands, d, n_f, h2).transpose(0, 2, 1, 3)
        m = np.einsum("bkdi,bkdj->bkij", a, a)  # C_yx C_xx^-1 C_xy per band and target
        cyy = syy / n - my[:, None] * my[None, :]
        blocks = np.stack([cyy[k * h2 : (k + 1) * h2, k * h2 : (k + 1) * h2]
                           for k in range(n_f)])
        inv_ly = np.linalg.inv(np.linalg.cholesky(blocks))  # (n_f, h2, h2)
        g = inv_ly[None] @ m @ np.swapaxes(inv_ly, 1, 2)[None]
        rho2 = np.linalg.eigvalsh(g)[..., -1]
        return np.sqrt(np.clip(rho2, 0.0, 1.0)), logvar

    def _features(self) -> np.ndarray:
        rho, logvar = self._correlations()
        return np.concatenate([rho.ravel(), logvar])

    def _scores(self, features: np.ndarray) -> np.ndarray:
        rho = features[: self._n_bands * len(self._ref_freqs)].reshape(self._n_bands, -1)
        return self._band_weights() @ rho[:, : len(self._freqs)] ** 2

    def _activation_of(self, scores: np.ndarray) -> float:
        """Rest-model activation from a decision's scores: the best target score."""
        return float(np.max(scores))

    def _decide(self, features, t) -> Decision:
        scores = self._scores(features)
        label: float | None = float(self._freqs[int(np.argmax(scores))])
        confident = True
        rest = getattr(self, "rest_", None)
        if rest is not None:
            a = float(scores.max())
            confident = bool(rest.confident(a))
            if rest.is_rest(a):
                label = None
        return Decision(label, scores, t, confident)

    def _calibrate(self, features, y) -> None:
        activation = [np.array([self._scores(f).max() for f in fe]) for fe in features]
        self.rest_ = _fit_rest(activation, y, self.rest_margin)
        self.classes_ = self._freqs.copy()


class CalibratedCCASSVEP(TDCCASSVEP):
    """Filter-bank TD-CCA features + multinomial logistic regression, rest as a class.

    Features of a window: the canonical correlations :math:`\\rho_{b,k}` of every band and
    target, and each band's log mean variance relative to the first band's (the alpha band's
    relative power is the classic marker of rest). They are standardised and fed to an L2
    multinomial logistic regression whose inverse regularisation :math:`C` is chosen by
    cross-validation grouped by trial
    (windows of one trial never on both sides). Classes: 0.0 (rest) and the targets.

    Parameters
    ----------
    sfreq, freqs, window, hop, n_harmonics, lags, bands, channels, bipolar, notch, on_bad,
    buffer_length, ridge
        As in :class:`TDCCASSVEP`; ``bands`` defaults to ``((5, 45), (6, 50), (14, 50),
        (22, 50), (8, 12))``.
    Cs : sequence of float
        Candidate inverse regularisation strengths.
    min_proba : float
        A decision is ``confident`` when its class posterior reaches this.
    """

    requires_fit = True
    # A broad band, three FBCCA-style sub-bands (fundamentals, then harmonics only) and the
    # alpha band, whose power relative to the broad band marks rest (Berger effect).
    _default_bands = ((5.0, 45.0), (6.0, 50.0), (14.0, 50.0), (22.0, 50.0), (8.0, 12.0))

    def __init__(self, sfreq=256.0, freqs=(12.0, 15.0, 20.0), window=4.0, hop=0.25,
                 n_harmonics=2, lags=(0, 1, 2, 3), bands=None, channels=None, bipolar=None,
                 notch=None, on_bad="raise", buffer_length=None, ridge=1e-6,
                 neighbours=(), Cs=(0.01, 0.1, 1.0, 10.0), min_proba=0.6):
        self.sfreq = sfreq
        self.freqs = freqs
        self.window = window
        self.hop = hop
        self.n_harmonics = n_harmonics
        self.lags = lags
        self.bands = bands
        self.channels = channels
        self.bipolar = bipolar
        self.notch = notch
        self.on_bad = on_bad
        self.buffer_length = buffer_length
        self.ridge = ridge
        self.neighbours = neighbours
        self.Cs = Cs
        self.min_proba = min_proba

    def _filter_bank(self):
        bands = self._default_bands if self.bands is None else self.bands
        if len(bands) < 1:
            raise ValidationError("bands", "at least one (low, high) band", bands)
        self._bands_used = tuple(bands)
        return bands_to_sos(bands, self._sfreq)

    def _n_scores(self) -> int:
        return len(self._freqs) + 1

    def _features(self) -> np.ndarray:
        # Power enters only relative to the first band: scale-invariant, so a change of
        # electrode impedance or amplifier gain between sessions does not shift it.
        rho, logvar = self._correlations()
        return np.concatenate([rho.ravel(), logvar[1:] - logvar[0]])

    def _calibrate(self, features, y) -> None:
        if not (0 < self.min_proba <= 1):
            raise ValidationError("min_proba", "a probability in (0, 1]", self.min_proba)
        Xf = np.concatenate(features)
        yf = np.concatenate([np.full(len(f), label) for f, label in zip(features, y)])
        groups = np.concatenate([np.full(len(f), i) for i, f in enumerate(features)])
        self.C_ = self._choose_C(Xf, yf, groups)
        self.model_ = make_pipeline(StandardScaler(),
                                    LogisticRegression(C=self.C_, max_iter=5000))
        self.model_.fit(Xf, yf)
        self.classes_ = self.model_.classes_.astype(np.float64)

    def _choose_C(self, X, y, groups) -> float:
        n_groups = np.unique(groups).size
        n_splits = min(5, n_groups)
        classes, counts = np.unique(y, return_counts=True)
        if n_splits < 2 or len(self.Cs) == 1:
            return float(self.Cs[0])
        cv = GroupKFold(n_splits=n_splits)
        best, best_score = float(self.Cs[0]), -np.inf
        for C in self.Cs:
            scores = []
            for train, test in cv.split(X, y, groups):
                if np.unique(y[train]).size < classes.size:
                    continue
                model = make_pipeline(StandardScaler(), LogisticRegression(C=C, max_iter=5000))
                scores.append(model.fit(X[train], y[train]).score(X[test], y[test]))
            score = np.mean(scores) if scores else -np.inf
            if score > best_score + 1e-12:
                best, best_score = float(C), score
        return best

    def _decide(self, features, t) -> Decision:
        proba = self.model_.predict_proba(features[None, :])[0]
        i = int(np.argmax(proba))
        label = None if self.classes_[i] == 0.0 else float(self.classes_[i])
        return Decision(label, proba, t, bool(proba[i] >= self.min_proba))


plugins.register("detector", "ssvep-welch", WelchSSVEP)
plugins.register("detector", "ssvep-tdcca", TDCCASSVEP)
plugins.register("detector", "ssvep-cca-lr", CalibratedCCASSVEP)
