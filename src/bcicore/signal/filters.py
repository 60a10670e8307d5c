"""Causal filters with state carried across chunks (numba) and Butterworth band design."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.signal
from numba import njit

from ..errors import ValidationError

__all__ = ["sosfilt_stateful", "project_channels", "bandpass_sos", "bands_to_sos"]


@njit(cache=True)
def sosfilt_stateful(sos, x, zi):
    """Causal second-order-section filter of ``x (n_ch, n)``, state ``zi`` updated in place.

    Direct form II transposed, section by section, exactly as
    :func:`scipy.signal.sosfilt` with ``axis=1`` and ``zi`` of shape
    ``(n_sections, n_ch, 2)``, without its per-call Python overhead (it runs every hop).
    """
    n_sec = sos.shape[0]
    n_ch, n = x.shape
    y = np.empty((n_ch, n))
    for c in range(n_ch):
        for t in range(n):
            v = x[c, t]
            for s in range(n_sec):
                b0, b1, b2 = sos[s, 0], sos[s, 1], sos[s, 2]
                a1, a2 = sos[s, 4], sos[s, 5]
                out = b0 * v + zi[s, c, 0]
                zi[s, c, 0] = b1 * v - a1 * out + zi[s, c, 1]
                zi[s, c, 1] = b2 * v - a2 * out
                v = out
            y[c, t] = v
    return y



@njit(cache=True)
def project_channels(W, x):
    """``W @ x`` for ``W (k, n_ch)`` and ``x (n_ch, n)``, each sample summed over the
    channels in one fixed order.

    A streaming detector projects every chunk, and a BLAS product rounds a sample
    differently depending on where it falls in the chunk (its kernels treat the columns
    in blocks, the last ones apart): the same stream cut into other chunks gave scores
    differing by 2e-9 (relative). Here every output sample is
    ``((W[r, 0] x[0]) + W[r, 1] x[1]) + ...``, whatever the chunk, so a live run and
    the same samples decoded offline in one call agree exactly.
    """
    k, n_ch = W.shape
    n = x.shape[1]
    y = np.zeros((k, n))
    for r in range(k):
        for c in range(n_ch):
            w = W[r, c]
            for t in range(n):  # vectorised over samples; each sample's order is fixed
                y[r, t] += w * x[c, t]
    return y


def bandpass_sos(lo: float | None, hi: float | None, sfreq: float, order: int = 4) -> np.ndarray:
    nyq = sfreq / 2
    if lo is not None and not 0 < lo < nyq:
        raise ValidationError("band", f"low edge in (0, {nyq}) Hz", lo)
    if hi is not None and not 0 < hi < nyq:
        raise ValidationError("band", f"high edge in (0, Nyquist={nyq}) Hz", hi)
    if lo is not None and hi is not None:
        if lo >= hi:
            raise ValidationError("band", "low edge below high edge", (lo, hi))
        return scipy.signal.butter(order, [lo, hi], "bandpass", fs=sfreq, output="sos")
    if lo is not None:
        return scipy.signal.butter(order, lo, "highpass", fs=sfreq, output="sos")
    if hi is not None:
        return scipy.signal.butter(order, hi, "lowpass", fs=sfreq, output="sos")
    raise ValidationError("band", "(low, high) with at least one edge", (lo, hi))


def bands_to_sos(bands: Sequence[tuple[float | None, float | None]], sfreq: float):
    """Butterworth sections for each ``(low, high)`` band (None = open edge)."""
    return [bandpass_sos(lo, hi, sfreq) for lo, hi in bands]
