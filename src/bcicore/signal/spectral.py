"""Windowed spectral kernels shared by the streaming detectors.

Spectral kernels, each with a plain-numpy reference that the tests hold it to (1e-10):

* :func:`segment_power` — periodogram of one tapered, mean-removed segment at a few DFT
  bins, scaled exactly like one segment of :func:`scipy.signal.welch` (``scaling="density"``).
  A streaming Welch estimate is then a running mean of these, one new segment per hop,
  instead of recomputing every segment of the window at every hop;
  :func:`ring_segment_power` does that hop in one call, reading the ring buffer in place.
* :func:`lagged_moments_reference` — second moments of a time-delay embedded window
  against a set of reference signals, explicitly: the reference that
  :func:`bcicore.signal.moments.lagged_moments_blas` (what the CCA detectors use) is held to.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = [
    "dft_tables",
    "ring_segment_power",
    "segment_power",
    "segment_power_reference",
    "lagged_moments_reference",
]


def dft_tables(n: int, bins: np.ndarray, taper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tapered cosine/sine tables ``(n_bins, n)`` for the DFT at integer ``bins``."""
    k = np.asarray(bins, dtype=np.float64)[:, None]
    phase = 2.0 * np.pi * k * np.arange(n)[None, :] / n
    return np.cos(phase) * taper[None, :], np.sin(phase) * taper[None, :]


@njit(cache=True, fastmath=False)
def _segment_power(segment, cos_t, sin_t, scale, out):
    n_ch, n = segment.shape
    n_bins = cos_t.shape[0]
    for c in range(n_ch):
        mean = 0.0
        for i in range(n):
            mean += segment[c, i]
        mean /= n
        for b in range(n_bins):
            re = 0.0
            im = 0.0
            for i in range(n):
                v = segment[c, i] - mean
                re += v * cos_t[b, i]
                im += v * sin_t[b, i]
            out[c, b] = (re * re + im * im) * scale[b]


@njit(cache=True, fastmath={"reassoc", "contract"})
def ring_segment_power(data, start, n, cos_t, sin_t, tsum, scale, ring, slot, mean_out):
    """One Welch hop on a ring buffer: segment power into ``ring[slot]``, then the mean.

    ``data`` is the ring buffer ``(n_ch, capacity)``; the segment is the ``n`` samples
    from ring position ``start`` (wrapping). ``cos_t``/``sin_t`` are the tapered tables
    ``(n_bins, n)`` and ``tsum`` their row sums ``(2, n_bins)``, so the segment mean is
    removed analytically: ``sum((x - m) c) = sum(x c) - m sum(c)``. ``ring`` is
    ``(n_average, n_ch, n_bins)``; ``mean_out`` receives its mean over segments and
    channels. Reassociation lets LLVM vectorise the dot products (agreement ~1e-15).
    """
    n_ch, cap = data.shape
    n_bins = cos_t.shape[0]
    first = min(n, cap - start)
    rest = n - first
    for c in range(n_ch):
        # slices indexed from 0: an offset index (``row[start + r]``) keeps LLVM from
        # vectorising the dot products (4x slower, measured)
        head = data[c, start : start + first]
        wrap = data[c, :rest]
        total = 0.0
        for r in range(first):
            total += head[r]
        for r in range(rest):
            total += wrap[r]
        mean = total / n
        for b in range(n_bins):
            cb, sb = cos_t[b, :first], sin_t[b, :first]
            re = 0.0
            im = 0.0
            for r in range(first):
                v = head[r]
                re += v * cb[r]
                im += v * sb[r]
            cw, sw = cos_t[b, first:], sin_t[b, first:]
            for r in range(rest):
                v = wrap[r]
                re += v * cw[r]
                im += v * sw[r]
            re -= mean * tsum[0, b]
            im -= mean * tsum[1, b]
            ring[slot, c, b] = (re * re + im * im) * scale[b]
    n_avg = ring.shape[0]
    for b in range(n_bins):
        acc = 0.0
        for m in range(n_avg):
            for c in range(n_ch):
                acc += ring[m, c, b]
        mean_out[b] = acc / (n_avg * n_ch)


@njit(cache=True)
def all_finite(x):
    """True when every element of the 2-D array ``x`` is finite (no temporary array)."""
    for i in range(x.shape[0]):
        for j in range(x.shape[1]):
            if not np.isfinite(x[i, j]):
                return False
    return True


def segment_power(segment, cos_t, sin_t, scale, out=None):
    """Power of ``segment`` ``(n_ch, n)`` at the bins of the tables, scaled by ``scale``.

    The segment's mean is removed per channel first (``detrend="constant"`` in scipy).
    """
    if out is None:
        out = np.empty((segment.shape[0], cos_t.shape[0]))
    _segment_power(segment, cos_t, sin_t, scale, out)
    return out


def segment_power_reference(segment, taper, bins, scale):
    """Plain-numpy reference of :func:`segment_power` through ``numpy.fft.rfft``."""
    detrended = segment - segment.mean(axis=1, keepdims=True)
    spectrum = np.fft.rfft(detrended * taper, axis=1)
    return np.abs(spectrum[:, bins]) ** 2 * scale


def welch_scale(taper: np.ndarray, sfreq: float, bins: np.ndarray, n: int) -> np.ndarray:
    """Per-bin factor that turns ``|DFT|**2`` into scipy's one-sided density PSD."""
    scale = np.full(len(bins), 2.0 / (sfreq * np.sum(taper**2)))
    bins = np.asarray(bins)
    scale[(bins == 0) | ((n % 2 == 0) & (bins == n // 2))] /= 2.0  # DC/Nyquist not doubled
    return scale


def embed_reference(x, lags, n):
    """Plain-numpy time-delay embedding ``(n_ch * n_lags, n)`` of the last ``n`` samples."""
    max_lag = int(np.max(lags))
    rows = [x[c, max_lag - lag : max_lag - lag + n] for c in range(x.shape[0]) for lag in lags]
    return np.asarray(rows)


def lagged_moments_reference(x, lags, refs):
    """Plain-numpy reference of :func:`lagged_moments`."""
    e = embed_reference(x, lags, refs.shape[1])
    return e @ e.T, e @ refs.T, e.sum(axis=1), refs.sum(axis=1)
