"""Where the SSVEP starts relative to the cue markers: a check of a recording's timing.

A figure "at cue + 2 s" means what it says only if the markers mark the start of the
stimulation. They may not: an LSL marker stream pushed late, a trigger on the wrong
edge, a protocol that lights the stimulus before it sends the cue. Then a detector is
scored on another part of the trial than the table says, and no decoder explains the
result. The check here needs no decoder: the signal-to-noise ratio of the attended
frequency, in sliding windows around every target trial's marker, tells when the
response actually appears.

On ssvep-exo the response rises from about cue + 0.75 s for seven subjects, and from
about a second *before* the cue for subject 08 (whose trials also follow a 9 s period
instead of 6.5 s): its "cue + 2 s" is about 1.75 s further into the response than the
others' (``examples/ssvep_marker_timing.py``, docs/ssvep.md).

The SNR is the narrow-band measure of the seed's detector family (power at the
stimulation frequency over the mean power of the neighbouring bins, Welch/FFT):
Chae, Jeong & Jo, IEEE T-RO 28(5), 2012; for the SSVEP's latency, Regan, *Human Brain
Electrophysiology*, 1989.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .._validation import as_array, check_int, check_number
from ..errors import ValidationError

__all__ = ["ResponseTiming", "ssvep_response_timing"]


@dataclass(frozen=True)
class ResponseTiming:
    """The SSVEP's time course around the cue markers of one recording.

    Attributes
    ----------
    times : ndarray, shape (n_times,)
        Centre of each window relative to the cue (s).
    snr : ndarray, shape (n_times,)
        Median over the target trials of the window's SNR at the attended frequency
        (mean over channels and harmonics; about 1 without a response).
    baseline, plateau : float
        The 10th and 90th percentiles of ``snr`` over ``times``.
    onset : float or None
        Centre of the first window from which ``snr`` stays at or above the midpoint of
        ``baseline`` and ``plateau`` for ``sustain`` seconds: where the response becomes
        visible in a window of ``window`` seconds (None: never, or too little contrast
        for a response).
    window, sustain : float
        The settings the onset was found with (s).
    n_trials : int
        Target trials that entered the median.
    """

    times: np.ndarray
    snr: np.ndarray
    baseline: float
    plateau: float
    onset: float | None
    window: float
    sustain: float
    n_trials: int

    def to_dict(self) -> dict:
        """Plain JSON-able values (lists and floats)."""
        return {"times": self.times.tolist(), "snr": self.snr.tolist(),
                "baseline": self.baseline, "plateau": self.plateau, "onset": self.onset,
                "window": self.window, "sustain": self.sustain, "n_trials": self.n_trials}


def _snr(segments: np.ndarray, sfreq: float, freq: float, n_harmonics: int,
         pad: int) -> np.ndarray:
    """SNR at ``freq`` and its harmonics of Hann-windowed segments ``(n, n_ch, n_t)``:
    power at the nearest bin over the mean power 1-3 Hz away on both sides, averaged over
    channels and harmonics; one value per segment."""
    x = segments - segments.mean(axis=-1, keepdims=True)
    n_t = x.shape[-1]
    power = np.abs(np.fft.rfft(x * np.hanning(n_t), n=pad * n_t, axis=-1)) ** 2
    bins = np.fft.rfftfreq(pad * n_t, 1.0 / sfreq)
    ratios = []
    for h in range(1, n_harmonics + 1):
        f = h * freq
        if f + 3.0 >= sfreq / 2:
            break
        k = int(np.argmin(np.abs(bins - f)))
        distance = np.abs(bins - f)
        near = (distance >= 1.0) & (distance <= 3.0)
        noise = power[..., near].mean(axis=-1)
        ratios.append(power[..., k] / np.maximum(noise, np.finfo(float).tiny))
    return np.mean(ratios, axis=0).mean(axis=-1)


def ssvep_response_timing(data, sfreq: float, onsets, freqs: Sequence[float], *,
                          tmin: float = -3.0, tmax: float = 6.0, window: float = 1.0,
                          step: float = 0.25, sustain: float = 1.0,
                          n_harmonics: int = 2, min_contrast: float = 1.3) -> ResponseTiming:
    """When the SSVEP appears relative to the cue markers of a recording.

    For every target trial (``freqs`` > 0; 0 marks rest and is left out) and every window
    of ``window`` seconds centred at ``tmin, tmin + step, ..., tmax`` relative to its cue,
    the SNR at the trial's frequency (and harmonics, over every channel); the median over
    trials at each time is the course, and its onset the first time it rises to the
    midpoint between its 10th and 90th percentiles and stays there for ``sustain``
    seconds. A course whose 90th percentile is less than ``min_contrast`` times its 10th
    has no onset (None): on white noise the ratio is 1.1-1.2 and the midpoint rule would
    find an onset in it; on the ssvep-exo sessions it is 1.4-3.2.

    Parameters
    ----------
    data : array, shape (n_channels, n_samples)
        The continuous recording (channels over the visual cortex).
    sfreq : float
        Sampling frequency (Hz).
    onsets : array of int, shape (n_trials,)
        Cue markers in samples.
    freqs : sequence of float, shape (n_trials,)
        Each trial's stimulation frequency in Hz, 0 for rest.
    tmin, tmax, window, step, sustain : float
        Centres of the first and last window, window length, step and how long the course
        must stay up (s). A trial whose windows leave the recording is left out.
    n_harmonics : int
        Harmonics in the SNR (those below Nyquist - 3 Hz).
    min_contrast : float
        Smallest ratio of the course's 90th to 10th percentile that counts as a response.

    Returns
    -------
    ResponseTiming
    """
    sfreq = check_number(sfreq, "sfreq", 0.0, low_open=True)
    X = as_array(data, "data", float)
    if X.ndim != 2 or X.shape[0] < 1 or X.shape[1] < 2:
        raise ValidationError("data", "an array (n_channels, n_samples)", X.shape)
    if not np.isfinite(X).all():
        raise ValidationError("data", "finite values", "NaN or infinite samples")
    window = check_number(window, "window", 4.0 / sfreq, 60.0)
    step = check_number(step, "step", 1.0 / sfreq, 60.0)
    tmin = check_number(tmin, "tmin")
    tmax = check_number(tmax, "tmax")
    if tmax < tmin:
        raise ValidationError("tmax", f"a time >= tmin={tmin:g} s", tmax)
    sustain = check_number(sustain, "sustain", 0.0, tmax - tmin)
    n_harmonics = check_int(n_harmonics, "n_harmonics", 1)
    min_contrast = check_number(min_contrast, "min_contrast", 1.0)
    onsets = as_array(onsets, "onsets")
    labels = as_array(freqs, "freqs", float)
    if onsets.ndim != 1 or not np.issubdtype(onsets.dtype, np.integer):
        raise ValidationError("onsets", "a 1-D array of sample indices (integers)",
                              f"{onsets.dtype} of shape {onsets.shape}")
    if labels.shape != onsets.shape:
        raise ValidationError("freqs", f"one frequency per onset ({onsets.size})",
                              labels.shape)
    if not np.isfinite(labels).all() or (labels < 0).any() or (labels >= sfreq / 2).any():
        raise ValidationError("freqs", f"0 (rest) or frequencies in (0, {sfreq / 2:g}) Hz",
                              labels.tolist())
    times = tmin + step * np.arange(int(np.floor((tmax - tmin) / step + 1e-9)) + 1)
    n_win = int(round(window * sfreq))
    starts = np.round((times - window / 2) * sfreq).astype(np.int64)
    targets = np.flatnonzero(labels > 0)
    inside = [i for i in targets
              if onsets[i] + starts[0] >= 0 and onsets[i] + starts[-1] + n_win <= X.shape[1]]
    if not inside:
        raise ValidationError("onsets", f"target trials whose windows from {tmin:g} to "
                              f"{tmax:g} s lie inside the recording ({X.shape[1]} samples)",
                              f"{targets.size} target trials, none inside")
    snr = np.empty((len(inside), times.size))
    for row, i in enumerate(inside):
        segments = np.stack([X[:, onsets[i] + s: onsets[i] + s + n_win] for s in starts])
        snr[row] = _snr(segments, sfreq, float(labels[i]), n_harmonics, pad=4)
    course = np.median(snr, axis=0)
    baseline, plateau = (float(v) for v in np.percentile(course, [10, 90]))
    onset = (_sustained_onset(times, course, (baseline + plateau) / 2, sustain, step)
             if plateau >= min_contrast * baseline else None)
    return ResponseTiming(times, course, baseline, plateau, onset, window, sustain,
                          len(inside))


def _sustained_onset(times, course, level: float, sustain: float, step: float):
    """First time from which ``course`` stays >= ``level`` for ``sustain`` seconds."""
    span = int(round(sustain / step))
    up = course >= level
    for i in range(times.size - span):
        if up[i: i + span + 1].all():
            return float(times[i])
    return None
