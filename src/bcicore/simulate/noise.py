"""Background EEG: 1/f ("pink") noise and a spontaneous alpha rhythm."""

from __future__ import annotations

import numpy as np

from ..errors import ValidationError

__all__ = ["pink_noise", "alpha_rhythm"]


def pink_noise(n_channels: int, n_samples: int, exponent: float = 1.0, random_state=None):
    """Gaussian noise with power spectral density proportional to ``1 / f**exponent``.

    Each channel is scaled to unit standard deviation.
    """
    if n_samples < 2:
        raise ValidationError("n_samples", "an integer >= 2", n_samples)
    rng = np.random.default_rng(random_state)
    white = rng.standard_normal((n_channels, n_samples))
    spectrum = np.fft.rfft(white, axis=1)
    f = np.fft.rfftfreq(n_samples)
    f[0] = f[1]  # no infinite gain at DC
    spectrum *= f ** (-exponent / 2.0)
    noise = np.fft.irfft(spectrum, n=n_samples, axis=1)
    noise -= noise.mean(axis=1, keepdims=True)
    return noise / noise.std(axis=1, keepdims=True)


def alpha_rhythm(n_channels, n_samples, sfreq, rng, peak=10.0, width=1.5):
    noise = rng.standard_normal((n_channels, n_samples))
    spectrum = np.fft.rfft(noise, axis=1)
    f = np.fft.rfftfreq(n_samples, 1.0 / sfreq)
    spectrum *= np.exp(-0.5 * ((f - peak) / width) ** 2)
    alpha = np.fft.irfft(spectrum, n=n_samples, axis=1)
    return alpha / (alpha.std(axis=1, keepdims=True) + 1e-300)

