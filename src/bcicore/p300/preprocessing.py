"""The seed's P300 preprocessing as scikit-learn transformers on 3-D epochs.

Steps (seed 001, "Pipeline"): subtract each channel's mean within every epoch, edit out
artifact trials/channels (> 3 SD above the median), whiten the channels spatially, then
band-pass 0.5-12 Hz by weighting the Fourier spectrum and transforming back. A causal
Butterworth filter for continuous data (what an online system can run) is here too.
"""

from __future__ import annotations

import numpy as np
from scipy import signal as sps
from sklearn.base import BaseEstimator, TransformerMixin

from .._validation import (
    check_channels,
    check_epochs,
    check_fitted,
    check_int,
    is_real,
    n_features_in,
)
from ..errors import ValidationError

__all__ = [
    "ChannelMeanRemoval",
    "ArtifactEditor",
    "SpatialWhitening",
    "FourierBandpass",
    "Vectorizer",
    "RobustClip",
    "WindowMeans",
    "fourier_weights",
    "median_rows",
    "fourier_bandpass_reference",
    "causal_bandpass",
]


class EpochTransformer(TransformerMixin, BaseEstimator):
    """Common fit bookkeeping: shapes seen at fit, checks at transform."""

    def _fit_shapes(self, X_raw, X):
        self.n_features_in_ = n_features_in(X_raw)
        self.n_channels_, self.n_times_ = int(X.shape[1]), int(X.shape[2])

    def _check_transform(self, X_raw, attr="n_channels_"):
        check_fitted(self, attr)
        X = check_epochs(X_raw)
        check_channels(self, X, X_raw)
        return X

    def apply_checked(self, X):  # pragma: no cover - every transformer defines it
        """``transform`` on epochs already checked (float64, 3-D, fitted shape)."""
        raise NotImplementedError

    def _fit(self, X, y):  # pragma: no cover - every transformer defines it
        """What ``fit`` learns, from epochs already checked (``_fit_shapes`` done)."""
        raise NotImplementedError

    def _fit_checked(self, X_raw, y, check=check_epochs):
        """``fit``: check the input, record its shape, learn; returns self."""
        X = check(X_raw)
        self._fit_shapes(X_raw, X)
        return self._fit(X, y)

    def fit_apply(self, X, y=None):
        """``fit(X, y)`` then ``apply_checked(X)`` on epochs already checked (by the pipeline
        they come from), so the training data are not scanned again."""
        self._fit_shapes(X, X)
        return self._fit(X, y).apply_checked(X)

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.input_tags.three_d_array = True
        return tags


class _StatelessEpochTransformer(EpochTransformer):
    """A transformer that learns nothing: ``fit`` only records the input shape."""

    def fit(self, X, y=None):
        """Record the epoch shape; returns self."""
        return self._fit_checked(X, y)

    def _fit(self, X, y):
        return self


class ChannelMeanRemoval(_StatelessEpochTransformer):
    """Subtract each channel's mean over the epoch: :math:`x_c(t) - \\bar x_c`.

    Stateless; ``fit`` only records the input shape.
    """

    def transform(self, X):
        """Epochs with zero mean per channel, shape unchanged (2-D input gives 3-D)."""
        return self.apply_checked(self._check_transform(X))

    def apply_checked(self, X):
        return X - X.mean(axis=2, keepdims=True)


def _limit(a: np.ndarray, n_sd: float, scale: str) -> float:
    """``median + n_sd * SD``; SD the sample SD (``"sd"``) or 1.4826 MAD (``"mad"``).

    The sample SD includes the outliers it should find: among 8 channels one bad channel
    lies at most 3.02 SD above the median, so the seed's 3-SD rule almost never rejects
    a channel; the MAD estimate does, at the price of rejecting more trials.
    """
    med = float(np.median(a))
    sd = float(a.std())
    if scale == "mad":
        mad = 1.4826 * float(np.median(np.abs(a - med)))
        sd = mad if mad > 0 else sd
    return med + n_sd * sd


class ArtifactEditor(EpochTransformer):
    """Find artifact trials and channels at fit: values > ``n_sd`` SD over the median.

    For every channel, its typical amplitude
    :math:`a_c = \\mathrm{median}_n \\max_t |x_{n,c}(t)|` over the training epochs;
    channel ``c`` is rejected when
    :math:`a_c > \\mathrm{median}(a) + n_{sd}\\,\\mathrm{SD}(a)` (SD: the sample SD, as
    the seed, or :math:`1.4826\\,\\mathrm{MAD}(a)` with ``scale="mad"``). Then, on the kept
    channels, each trial's amplitude :math:`b_n = \\max_{c,t}|x_{n,c}(t)|` is compared with
    :math:`\\mathrm{median}(b) + n_{sd}\\,\\mathrm{SD}(b)`.

    ``transform`` drops the rejected channels (the same ones at predict time). Trials
    cannot be dropped inside a scikit-learn ``Pipeline`` (``y`` would no longer line up),
    so the trial decision is exposed as ``trial_mask_``: :class:`P300Classifier` fits
    its later steps on the kept trials only.

    Parameters
    ----------
    n_sd : float
        Threshold in standard deviations above the median (seed: 3).
    min_channels : int
        Never keep fewer channels than this (the least artifactual ones are kept).
    scale : {"sd", "mad"}
        How the SD is estimated (see :func:`_limit`).

    Attributes
    ----------
    channel_mask_ : ndarray of bool, shape (n_channels,)
    trial_mask_ : ndarray of bool, shape (n_epochs_fit,)
    n_rejected_channels_, n_rejected_trials_ : int
    """

    def __init__(self, n_sd: float = 3.0, min_channels: int = 1, scale: str = "sd"):
        self.n_sd = n_sd
        self.min_channels = min_channels
        self.scale = scale

    def fit(self, X, y=None):
        """Decide which channels and trials are artifacts; returns self."""
        return self._fit_checked(X, y)

    def _fit(self, Xc, y):
        if not (is_real(self.n_sd) and float(self.n_sd) > 0):
            raise ValidationError("n_sd", "a positive number of standard deviations", self.n_sd)
        if self.scale not in ("sd", "mad"):
            raise ValidationError("scale", "'sd' or 'mad'", self.scale)
        # a channel's typical (median over trials) peak: a few blinks do not condemn it
        amp_ch = np.median(np.abs(Xc).max(axis=2), axis=0)
        keep_ch = amp_ch <= _limit(amp_ch, self.n_sd, self.scale)
        n_min = int(min(max(1, self.min_channels), Xc.shape[1]))
        if keep_ch.sum() < n_min:
            keep_ch = np.zeros_like(keep_ch)
            keep_ch[np.argsort(amp_ch, kind="stable")[:n_min]] = True
        amp_tr = np.abs(Xc[:, keep_ch]).max(axis=(1, 2))
        keep_tr = amp_tr <= _limit(amp_tr, self.n_sd, self.scale)
        self.channel_mask_ = keep_ch
        self.trial_mask_ = keep_tr
        self.n_rejected_channels_ = int((~keep_ch).sum())
        self.n_rejected_trials_ = int((~keep_tr).sum())
        return self

    def transform(self, X):
        """Epochs restricted to the channels kept at fit."""
        return self.apply_checked(self._check_transform(X, "channel_mask_"))

    def apply_checked(self, X):
        return X[:, self.channel_mask_]


class SpatialWhitening(EpochTransformer):
    """Spatial whitening :math:`\\tilde x(t) = W x(t)`, :math:`W = \\bar C^{-1/2}`.

    :math:`\\bar C = \\frac{1}{N T}\\sum_n X_n X_n^\\top` is the average channel
    covariance of the training epochs; the symmetric (ZCA) inverse square root keeps each
    output channel tied to its input channel. ``reg`` adds ``reg * trace(C)/n_channels``
    to the diagonal so rank-deficient data (e.g. average reference) stays invertible.

    Attributes
    ----------
    filters_ : ndarray, shape (n_channels, n_channels)
        :math:`W`.
    """

    def __init__(self, reg: float = 1e-6):
        self.reg = reg

    def fit(self, X, y=None):
        """Estimate :math:`W` from the training epochs; returns self."""
        return self._fit_checked(X, y)

    def _fit(self, Xc, y):
        if not (is_real(self.reg) and float(self.reg) >= 0):
            raise ValidationError("reg", "a non-negative number", self.reg)
        C = np.einsum("nct,ndt->cd", Xc, Xc) / (Xc.shape[0] * Xc.shape[2])
        scale = np.trace(C) / C.shape[0]
        C = C + (self.reg * scale + (1e-300 if scale == 0 else 0.0)) * np.eye(C.shape[0])
        evals, evecs = np.linalg.eigh(C)
        evals = np.maximum(evals, evals.max() * 1e-12 if evals.max() > 0 else 1.0)
        self.filters_ = (evecs / np.sqrt(evals)) @ evecs.T
        return self

    def transform(self, X):
        """Whitened epochs, same shape."""
        return self.apply_checked(self._check_transform(X, "filters_"))

    def apply_checked(self, X):
        return self.filters_ @ X  # W x(t) for every epoch (batched BLAS, not einsum)


def fourier_weights(n_fft: int, sfreq: float, l_freq: float, h_freq: float,
                    weight: str = "hard", transition: float = 1.0) -> np.ndarray:
    """Spectral weights :math:`H(f_k)` on the ``rfft`` grid :math:`f_k = k\\,f_s/n_{fft}`.

    ``"hard"``: :math:`H = 1` for :math:`l \\le f \\le h`, else 0. ``"smooth"``: raised
    cosine edges of width ``transition`` Hz centred on ``l_freq`` and ``h_freq``
    (:math:`H = \\tfrac12(1 - \\cos(\\pi u))` with :math:`u` the position in the edge),
    which shortens the ringing of the hard weights in time.
    """
    f = np.fft.rfftfreq(n_fft, 1.0 / sfreq)
    if weight == "hard":
        return ((f >= l_freq) & (f <= h_freq)).astype(np.float64)
    if weight == "smooth":
        half = transition / 2.0

        def ramp(u):
            return 0.5 * (1.0 - np.cos(np.pi * np.clip(u, 0.0, 1.0)))

        lo = ramp((f - (l_freq - half)) / transition) if l_freq > 0 else np.ones_like(f)
        hi = ramp(((h_freq + half) - f) / transition)
        return lo * hi
    raise ValidationError("weight", "'hard' or 'smooth'", weight)


def fourier_bandpass_reference(X, sfreq, l_freq, h_freq, weight="hard", transition=1.0,
                               n_fft=None, decim=1):
    """Plain FFT band-pass (the definition :class:`FourierBandpass` must reproduce).

    :math:`y = \\mathcal F^{-1}[H \\cdot \\mathcal F[x]]` over ``n_fft`` points (zero
    padded), then the first ``n_times`` samples, keeping every ``decim``-th. Decimation is
    done in the spectrum (inverse transform over ``n_fft/decim`` points), which is exact
    for the band-limited output.
    """
    X = np.asarray(X, dtype=np.float64)
    n_times = X.shape[-1]
    n_fft = n_fft or n_times
    spec = np.fft.rfft(X, n_fft, axis=-1) * fourier_weights(n_fft, sfreq, l_freq, h_freq,
                                                            weight, transition)
    m = n_fft // decim
    spec = spec[..., : m // 2 + 1]
    if m % 2 == 0:  # the new Nyquist bin holds only the real part of a real signal
        spec[..., -1] = spec[..., -1].real
    y = np.fft.irfft(spec, m, axis=-1) / decim
    return y[..., : -(-n_times // decim)]


class FourierBandpass(EpochTransformer):
    """Band-pass each epoch by weighting its Fourier spectrum and inverting it.

    :math:`y_c = \\mathcal F^{-1}[H(f)\\,\\mathcal F[x_c]](t)` (seed 001, "band-pass
    filtered 0.5-12 Hz"), with :math:`H` from :func:`fourier_weights`. The whole chain
    (zero padding to ``n_fft``, weighting, inverse FFT, cropping, decimation) is linear,
    so ``fit`` precomputes it once as a real matrix :math:`K` (``n_times x n_out``) and
    ``transform`` is one matrix product per epoch (BLAS beats an FFT per epoch at these
    lengths; a numba kernel would not pay here). :func:`fourier_bandpass_reference` is
    the FFT definition it matches to 1e-10.

    Parameters
    ----------
    l_freq, h_freq : float
        Pass band edges in Hz; ``0 <= l_freq < h_freq < sfreq / (2 decim)``.
    sfreq : float
        Sampling rate of the epochs in Hz.
    weight : {"hard", "smooth"}
        Rectangular or raised-cosine spectral weights.
    transition : float
        Width in Hz of the smooth edges.
    pad : float
        Zero padding as a fraction of the epoch length (``n_fft = (1 + pad) n_times``,
        rounded up to a multiple of ``decim``); padding keeps the end of the epoch from
        wrapping round onto its start.
    decim : int
        Keep every ``decim``-th sample of the band-limited output.
    """

    def __init__(self, l_freq: float = 0.5, h_freq: float = 12.0, sfreq: float = 250.0,
                 weight: str = "hard", transition: float = 1.0, pad: float = 1.0,
                 decim: int = 1):
        self.l_freq = l_freq
        self.h_freq = h_freq
        self.sfreq = sfreq
        self.weight = weight
        self.transition = transition
        self.pad = pad
        self.decim = decim

    def _validate(self):
        sfreq = self.sfreq
        if not (is_real(sfreq) and sfreq > 0):
            raise ValidationError("sfreq", "a positive sampling rate in Hz", sfreq)
        check_int(self.decim, "decim")
        nyq = sfreq / 2.0
        if not (is_real(self.h_freq) and self.h_freq < nyq):
            raise ValidationError("h_freq", f"below the Nyquist frequency {nyq} Hz "
                                  f"(sfreq={sfreq})", self.h_freq)
        if self.h_freq >= nyq / self.decim:
            raise ValidationError("h_freq", f"below the decimated Nyquist {nyq / self.decim} "
                                  f"Hz (decim={self.decim})", self.h_freq)
        if not (is_real(self.l_freq) and 0 <= self.l_freq < self.h_freq):
            raise ValidationError("l_freq", f"in [0, h_freq={self.h_freq})", self.l_freq)
        if self.weight not in ("hard", "smooth"):
            raise ValidationError("weight", "'hard' or 'smooth'", self.weight)
        if not (is_real(self.pad) and self.pad >= 0):
            raise ValidationError("pad", "a non-negative fraction", self.pad)

    def n_fft_for(self, n_times: int) -> int:
        decim = int(self.decim)
        n = int(np.ceil(n_times * (1.0 + float(self.pad))))
        return int(-(-n // decim) * decim)

    def fit(self, X, y=None):
        """Precompute the filter matrix for this epoch length; returns self."""
        return self._fit_checked(X, y)

    def _fit(self, Xc, y):
        self._validate()
        n = Xc.shape[2]
        self.n_fft_ = self.n_fft_for(n)
        eye = np.eye(n)
        self.kernel_ = np.ascontiguousarray(fourier_bandpass_reference(
            eye, self.sfreq, self.l_freq, self.h_freq, self.weight, self.transition,
            self.n_fft_, int(self.decim)))
        self.sfreq_out_ = float(self.sfreq) / int(self.decim)
        return self

    def transform(self, X):
        """Band-passed (and decimated) epochs ``(n_epochs, n_channels, n_out)``."""
        return self.apply_checked(self._check_transform(X, "kernel_"))

    def apply_checked(self, X):
        return X @ self.kernel_


class Vectorizer(_StatelessEpochTransformer):
    """Flatten epochs to feature vectors ``(n_epochs, n_channels * n_times)``."""

    def transform(self, X):
        """Row-major flattened epochs (channel after channel)."""
        return self.apply_checked(self._check_transform(X))

    def apply_checked(self, X):
        return X.reshape(X.shape[0], -1)


def median_rows(a: np.ndarray) -> np.ndarray:
    """Median of every row of the 2-D float array ``a``, reordering ``a`` in place.

    Equal to ``np.median(a, axis=1)``, at about half the cost: one selection of the
    upper middle element per row (``ndarray.partition`` with a single ``kth``), the
    lower middle one of an even row being the largest value left of it.
    """
    n = a.shape[1]
    k = n // 2
    a.partition(k, axis=1)
    upper = a[:, k]
    if n % 2:
        return upper.copy()
    return (a[:, :k].max(axis=1) + upper) / 2.0


class RobustClip(EpochTransformer):
    """Clip every channel at ``k`` robust standard deviations around its median.

    At fit, per channel :math:`c`: :math:`m_c = \\mathrm{median}_{n,t}\\, x_{n,c}(t)` and
    :math:`\\sigma_c = 1.4826\\, \\mathrm{median}_{n,t} |x_{n,c}(t) - m_c|` (the MAD
    estimate of the SD, blind to the artifacts it is meant to tame); ``transform`` returns
    :math:`\\min(\\max(x_c, m_c - k\\sigma_c), m_c + k\\sigma_c)` (winsorising; Huber,
    "Robust statistics", 1981). Placed after :class:`SpatialWhitening` it works on
    decorrelated channels of unit variance, where one level fits every channel. Unlike
    trial rejection it keeps every epoch, so it runs the same way at fit and online.

    Parameters
    ----------
    k : float
        Clipping level in robust SDs (> 0).

    Attributes
    ----------
    center_, scale_ : ndarray, shape (n_channels,)
        :math:`m_c` and :math:`\\sigma_c` (input units).
    """

    def __init__(self, k: float = 2.0):
        self.k = k

    def fit(self, X, y=None):
        """Robust centre and scale of every channel; returns self."""
        return self._fit_checked(X, y)

    def _fit(self, Xc, y):
        if not (is_real(self.k) and float(self.k) > 0):
            raise ValidationError("k", "a positive number of robust SDs", self.k)
        # ``flat`` is a copy of our own: the medians may reorder it in place (a median
        # needs only the values), which saves two copies of the training data
        flat = np.moveaxis(Xc, 1, 0).reshape(Xc.shape[1], -1)
        if np.shares_memory(flat, Xc):  # one epoch or one channel: reshape gave a view
            flat = flat.copy()
        self.center_ = median_rows(flat)
        dev = np.abs(np.subtract(flat, self.center_[:, None], out=flat), out=flat)
        mad = 1.4826 * median_rows(dev)
        # a flat channel (MAD 0) keeps its values: nothing to clip
        self.scale_ = np.where(mad > 0, mad, np.inf)
        return self

    def transform(self, X):
        """Clipped epochs, same shape."""
        return self.apply_checked(self._check_transform(X, "scale_"))

    def apply_checked(self, X):
        half = float(self.k) * self.scale_[:, None]
        return np.clip(X, self.center_[:, None] - half, self.center_[:, None] + half)


class WindowMeans(EpochTransformer):
    """Mean amplitude in consecutive windows of ``width`` seconds (Blankertz et al. 2011).

    Output sample :math:`j` of channel :math:`c` is
    :math:`\\frac1w \\sum_{t = jw}^{(j+1)w - 1} x_c(t)`, :math:`w = \\mathrm{round}(
    \\text{width}\\cdot f_s)` samples; samples after the last complete window are left
    out. The usual spatio-temporal P300 feature ("Single-trial analysis and
    classification of ERP components -- a tutorial", NeuroImage 56, 2011): averaging
    within windows removes noise faster than it removes the slow ERP.

    Parameters
    ----------
    width : float
        Window length in seconds.
    sfreq : float
        Sampling rate of the epochs in Hz.
    """

    def __init__(self, width: float = 0.048, sfreq: float = 250.0):
        self.width = width
        self.sfreq = sfreq

    def _window(self, n_times: int) -> int:
        if not (is_real(self.sfreq) and self.sfreq > 0):
            raise ValidationError("sfreq", "a positive sampling rate in Hz", self.sfreq)
        if not (is_real(self.width) and self.width > 0):
            raise ValidationError("width", "a positive duration in seconds", self.width)
        w = max(1, int(round(float(self.width) * float(self.sfreq))))
        if w > n_times:
            raise ValidationError("width", f"at most the epoch length {n_times / self.sfreq:g}"
                                  f" s ({n_times} samples)", self.width)
        return w

    def fit(self, X, y=None):
        """Check the window against the epoch length; returns self."""
        return self._fit_checked(X, y)

    def _fit(self, Xc, y):
        self.window_ = self._window(Xc.shape[2])
        return self

    def transform(self, X):
        """Window means ``(n_epochs, n_channels, n_times // w)``."""
        return self.apply_checked(self._check_transform(X, "window_"))

    def apply_checked(self, X):
        n_win = X.shape[2] // self.window_
        cut = X[:, :, : n_win * self.window_]
        return cut.reshape(X.shape[0], X.shape[1], n_win, self.window_).mean(axis=3)


def causal_bandpass(data, sfreq: float, l_freq: float = 0.5, h_freq: float = 12.0,
                    order: int = 4) -> np.ndarray:
    """Forward-only Butterworth band-pass of continuous data, as an online system runs it.

    ``scipy.signal.butter(order, [l_freq, h_freq], "bandpass", output="sos")`` applied
    with ``sosfilt`` along the last axis (no look-ahead, unlike ``sosfiltfilt``).
    """
    arr = np.asarray(data, dtype=np.float64)
    if not (is_real(sfreq) and sfreq > 0):
        raise ValidationError("sfreq", "a positive sampling rate in Hz", sfreq)
    if not h_freq < sfreq / 2:
        raise ValidationError("h_freq", f"below the Nyquist frequency {sfreq / 2} Hz", h_freq)
    if not 0 < l_freq < h_freq:
        raise ValidationError("l_freq", f"in (0, h_freq={h_freq})", l_freq)
    if not np.isfinite(arr).all():
        raise ValidationError("data", "finite values (no NaN or inf)", "NaN/inf")
    sos = sps.butter(order, [l_freq, h_freq], "bandpass", fs=sfreq, output="sos")
    return sps.sosfilt(sos, arr, axis=-1)
