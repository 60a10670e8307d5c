"""Synthetic SSVEP EEG, for tests and for examples without recordings.

The SSVEP generator follows the usual description of occipital EEG during flicker
stimulation: a 1/f ("pink") background, a spontaneous alpha rhythm that is strongest at
rest, and a steady-state response at the flicker frequency and its harmonics with a
channel-specific gain and phase (Herrmann, Exp. Brain Res. 2001; Regan 1989).
"""

from collections.abc import Sequence

import numpy as np

from ..errors import ValidationError
from ..io.datasets import SSVEPSession
from .noise import alpha_rhythm, pink_noise

__all__ = ["ssvep_eeg", "ssvep_session"]


def ssvep_eeg(
    freq: float | None,
    duration: float,
    sfreq: float = 256.0,
    n_channels: int = 8,
    snr: float = 0.3,
    harmonics: Sequence[float] = (1.0, 0.5),
    alpha: float = 0.5,
    noise_std: float = 10e-6,
    random_state=None,
) -> np.ndarray:
    """Synthetic occipital EEG of one trial, ``(n_channels, n_samples)`` in volts.

    Parameters
    ----------
    freq : float or None
        Flicker frequency in Hz; None = rest (no SSVEP, alpha doubled).
    duration : float
        Length in seconds.
    sfreq : float
        Sampling frequency in Hz.
    n_channels : int
        Number of channels; the response gain falls off from channel 0 (think Oz).
    snr : float
        RMS of the SSVEP response over RMS of the background (1/f + alpha) on the
        channel with the largest gain.
    harmonics : sequence of float
        Relative amplitude of the response at ``k * freq`` for k = 1, 2, ...
    alpha : float
        RMS of the 10 Hz alpha rhythm relative to the 1/f background.
    noise_std : float
        Standard deviation of the 1/f background in volts.
    random_state : int, Generator or None
        Seed of the phases, gains and noise.
    """
    if not np.isfinite(sfreq) or sfreq <= 0:
        raise ValidationError("sfreq", "a positive finite frequency in Hz", sfreq)
    n_samples = int(round(duration * sfreq))
    if n_samples < 2:
        raise ValidationError("duration", f"at least 2 samples at {sfreq} Hz", duration)
    if freq is not None and not 0 < freq * 1 < sfreq / 2:
        raise ValidationError("freq", f"None or in (0, {sfreq / 2}) Hz", freq)
    if snr < 0:
        raise ValidationError("snr", "a non-negative ratio", snr)
    rng = np.random.default_rng(random_state)
    background = pink_noise(n_channels, n_samples, random_state=rng)
    alpha_gain = alpha * (2.0 if freq is None else 1.0)
    background = background + alpha_gain * alpha_rhythm(n_channels, n_samples, sfreq, rng)
    background /= background.std(axis=1, keepdims=True)
    eeg = background
    if freq is not None:
        t = np.arange(n_samples) / sfreq
        gains = np.exp(-0.25 * np.arange(n_channels))[:, None]
        response = np.zeros((n_channels, n_samples))
        for k, amplitude in enumerate(harmonics, start=1):
            if k * freq >= sfreq / 2:
                break
            phase = rng.uniform(0, 2 * np.pi) + 0.3 * rng.standard_normal((n_channels, 1))
            response += amplitude * np.sin(2 * np.pi * k * freq * t + phase)
        response *= snr / response[:1].std()
        eeg = eeg + gains * response
    return noise_std * eeg


def ssvep_session(
    freqs: Sequence[float] = (13.0, 17.0, 21.0),
    n_per_class: int = 8,
    rest: bool = True,
    trial_duration: float = 5.0,
    pause: float = 1.5,
    sfreq: float = 256.0,
    n_channels: int = 8,
    snr: float = 0.3,
    session: int = 1,
    random_state=None,
):
    """A synthetic recording laid out like an ssvep-exo session.

    Trials of ``trial_duration`` seconds (each target frequency and, if ``rest``, rest)
    separated by rest pauses, in a random order. Returns a
    :class:`bcicore.io.datasets.SSVEPSession` whose ``raw`` is an ``mne.io.RawArray``.
    """
    import mne

    rng = np.random.default_rng(random_state)
    labels = [float(f) for f in freqs] * n_per_class + ([0.0] * n_per_class if rest else [])
    labels = list(rng.permutation(labels))
    pieces, onsets, position = [], [], 0
    lead = ssvep_eeg(None, pause, sfreq, n_channels, random_state=rng)
    pieces.append(lead)
    position += lead.shape[1]
    for label in labels:
        onsets.append(position)
        trial = ssvep_eeg(label or None, trial_duration, sfreq, n_channels, snr,
                          random_state=rng)
        gap = ssvep_eeg(None, pause, sfreq, n_channels, random_state=rng)
        pieces += [trial, gap]
        position += trial.shape[1] + gap.shape[1]
    data = np.concatenate(pieces, axis=1)
    info = mne.create_info([f"EEG{i:02d}" for i in range(n_channels)], sfreq, "eeg")
    raw = mne.io.RawArray(data, info, verbose="error")
    return SSVEPSession(0, session, raw, np.asarray(onsets, dtype=np.int64), np.array(labels))

