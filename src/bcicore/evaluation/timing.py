"""Where the SSVEP starts relative to the cue markers: a check of a recording's timing.

A figure "at cue + 2 s" means what it says only if the markers mark the start of the
stimulation. They may not: an LSL marker stream pushed late, a trigger on the wrong
edge, a protocol that lights the stimulus before it sends the cue. Then a detector is
scored on another part of the trial than the table says, and no decoder explains the
result. The check here needs no decoder: the signal-to-noise ratio of the attended
frequency, in sliding windows around every target trial's marker, tells when the
response actually appears.

On ssvep-exo the course reaches its midpoint from 0.75 to 2.75 s after the markers on the
sessions of six subjects (the seventh's course never holds above it for a second), and
about a second *before* them on both sessions of subject 08 (whose trials also follow a
9 s period instead of 6.5 s): relative to its markers its response comes about 2.4 s
earlier than the others' (``examples/ssvep_marker_timing.py``, docs/ssvep.md).

The SNR is the narrow-band measure of the seed's detector family (power at the
stimulation frequency over the mean power of the neighbouring bins, Welch/FFT):
Chae, Jeong & Jo, IEEE T-RO 28(5), 2012; for the SSVEP's latency, Regan, *Human Brain
Electrophysiology*, 1989.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .._validation import MAX_MAGNITUDE, as_array, check_int, check_number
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
        visible in a window of ``window`` seconds. None: the course never holds there,
        there is too little contrast for a response (``contrast``), or it is already up
        at ``tmin`` (``censored``).
    censored : bool
        The course is above the midpoint from the first window on: the response starts
        at or before ``tmin`` (widen the range to time it).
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
    censored: bool
    window: float
    sustain: float
    n_trials: int

    def to_dict(self) -> dict:
        """The record as plain JSON values.

        Returns
        -------
        dict
            Lists and floats (no arrays, no NaN).
        """
        return {"times": self.times.tolist(), "snr": self.snr.tolist(),
                "baseline": self.baseline, "plateau": self.plateau, "onset": self.onset,
                "censored": self.censored, "window": self.window, "sustain": self.sustain,
                "n_trials": self.n_trials}


NOISE_BAND = (1.0, 3.0)  # Hz from the stimulation frequency: the SNR's reference bins


def _snr(segments: np.ndarray, sfreq: float, freq: float, n_harmonics: int,
         pad: int) -> np.ndarray:
    """SNR at ``freq`` and its harmonics of Hann-windowed segments ``(n, n_ch, n_t)``:
    power at the nearest bin over the mean power 1-3 Hz away on both sides, averaged over
    channels and harmonics (those whose reference bins lie below Nyquist); one value per
    segment. The caller checks that the fundamental's do."""
    x = segments - segments.mean(axis=-1, keepdims=True)
    n_t = x.shape[-1]
    power = np.abs(np.fft.rfft(x * np.hanning(n_t), n=pad * n_t, axis=-1)) ** 2
    bins = np.fft.rfftfreq(pad * n_t, 1.0 / sfreq)
    low, high = NOISE_BAND
    ratios = []
    for h in range(1, n_harmonics + 1):
        f = h * freq
        if f + high >= sfreq / 2:
            break
        k = int(np.argmin(np.abs(bins - f)))
        distance = np.abs(bins - f)
        near = (distance >= low) & (distance <= high)
        noise = power[..., near].mean(axis=-1)
        ratios.append(power[..., k] / np.maximum(noise, np.finfo(float).tiny))
    return np.mean(ratios, axis=0).mean(axis=-1)


def _check_onsets(onsets, n_samples: int) -> np.ndarray:
    """Distinct sample indices inside the recording, as int64."""
    raw = as_array(onsets, "onsets")
    if raw.ndim != 1 or raw.size == 0 or raw.dtype.kind not in "iu":
        raise ValidationError("onsets", "a non-empty 1-D array of sample indices (integers)",
                              f"{raw.dtype} of shape {raw.shape}")
    if raw.dtype.kind == "u" and raw.max() >= n_samples:  # before a cast that could wrap
        raise ValidationError("onsets", f"indices in [0, {n_samples})", int(raw.max()))
    onsets = raw.astype(np.int64)
    if onsets.min() < 0 or onsets.max() >= n_samples:
        raise ValidationError("onsets", f"indices in [0, {n_samples})",
                              (int(onsets.min()), int(onsets.max())))
    if np.unique(onsets).size != onsets.size:
        raise ValidationError("onsets", "distinct markers (one per trial)",
                              f"{onsets.size - np.unique(onsets).size} repeated")
    return onsets


def _check_freqs(freqs, n: int, sfreq: float) -> np.ndarray:
    """One frequency per trial: 0 (rest) or one whose SNR reference bins fit in (0, Nyquist)."""
    raw = as_array(freqs, "freqs")
    if raw.dtype.kind not in "iuf":  # bools are no frequencies, strings no numbers
        raise ValidationError("freqs", "numbers in Hz (0 for rest)", str(raw.dtype))
    labels = raw.astype(float)
    if labels.shape != (n,):
        raise ValidationError("freqs", f"one frequency per onset ({n})", labels.shape)
    high = NOISE_BAND[1]
    targets = labels[labels != 0]
    if not np.isfinite(labels).all() or (targets <= high).any() \
            or (targets + high >= sfreq / 2).any():
        raise ValidationError("freqs", f"0 (rest) or frequencies in ({high:g}, "
                              f"{sfreq / 2 - high:g}) Hz (the SNR compares bins {high:g} Hz "
                              "away)", sorted(set(labels.tolist())))
    if targets.size == 0:
        raise ValidationError("freqs", "at least one target trial (a frequency > 0)",
                              "only rest trials")
    return labels


def ssvep_response_timing(data, sfreq: float, onsets, freqs: Sequence[float], *,
                          tmin: float = -3.0, tmax: float = 6.0, window: float = 1.0,
                          step: float = 0.25, sustain: float = 1.0,
                          n_harmonics: int = 2, contrast: float = 1.7) -> ResponseTiming:
    r"""When the SSVEP appears relative to the cue markers of a recording.

    For every target trial (``freqs`` > 0; 0 marks rest and is left out) and every window
    of ``window`` seconds centred at ``tmin, tmin + step, ..., tmax`` relative to its cue,
    the SNR at the trial's frequency (and harmonics, over every channel, each channel
    scaled to unit variance first); the median over trials at each time is the course,
    and its onset the first time it rises to the midpoint between its 10th and 90th
    percentiles and stays there for ``sustain`` seconds (``ceil(sustain / step)`` further
    windows). A response needs contrast: the course's 90th percentile must reach
    :math:`1 + c / \sqrt{n}` times its 10th (``contrast`` :math:`c`, :math:`n` target
    trials), since the median of fewer trials spreads more; otherwise the onset is None.
    On white noise the ratio stays below that bound (0 onsets in 1400 recordings of 3-24
    target trials, tested on fewer); on the ssvep-exo sessions (23-24 target trials,
    bound 1.35) it is 1.42-3.19.

    Parameters
    ----------
    data : array, shape (n_channels, n_samples)
        The continuous recording (channels over the visual cortex).
    sfreq : float
        Sampling frequency (Hz).
    onsets : array of int, shape (n_trials,)
        Cue markers in samples, distinct, inside the recording.
    freqs : sequence of float, shape (n_trials,)
        Each trial's stimulation frequency in Hz, 0 for rest.
    tmin, tmax, window, step, sustain : float
        Centres of the first and last window, window length (at least 1 s: the Hann
        window's main lobe, +-2/window Hz, must stay inside the 1-3 Hz reference bins),
        step and how long the course must stay up (s). A trial whose windows leave the
        recording is left out.
    n_harmonics : int
        Harmonics in the SNR (those whose reference bins lie below Nyquist).
    contrast : float
        :math:`c` of the contrast a response needs (see above).

    Returns
    -------
    ResponseTiming

    Raises
    ------
    ValidationError
        Naming the argument: data that is not a finite 2-D array of numbers, or with a
        flat channel; onsets that are not distinct integer indices inside it; frequencies
        too close to 0 or Nyquist for the reference bins, or no target trial; settings out
        of range (including a range of windows longer than the recording); no target
        trial whose windows lie inside the recording.
    """
    sfreq = check_number(sfreq, "sfreq", 0.0, low_open=True)
    X = as_array(data, "data")
    if X.dtype.kind not in "iuf":
        raise ValidationError("data", "an array of real numbers", str(X.dtype))
    X = X.astype(float)
    if X.ndim != 2 or X.shape[0] < 1 or X.shape[1] < 2:
        raise ValidationError("data", "an array (n_channels, n_samples)", X.shape)
    if not np.isfinite(X).all():
        raise ValidationError("data", "finite values", "NaN or infinite samples")
    if np.abs(X).max() > MAX_MAGNITUDE:
        raise ValidationError("data", f"values of magnitude <= {MAX_MAGNITUDE:g}",
                              float(np.abs(X).max()))
    scale = X.std(axis=1)
    flat = np.flatnonzero(~(scale > 1e-300))
    if flat.size:  # a disconnected electrode: its SNR is 0/0
        raise ValidationError("data", "channels that vary (no flat channel)",
                              f"flat channels {flat.tolist()}")
    X = X / scale[:, None]  # the SNR is scale-free; this keeps the powers in range
    n_samples = X.shape[1]
    window = check_number(window, "window", 1.0, n_samples / sfreq)
    step = check_number(step, "step", 1.0 / sfreq, 60.0)
    tmin = check_number(tmin, "tmin")
    tmax = check_number(tmax, "tmax")
    sustain = check_number(sustain, "sustain", 0.0, 60.0)
    span = int(np.ceil(sustain / step - 1e-9))
    if not tmax >= tmin + (span + 1) * step - 1e-9:
        raise ValidationError("tmax", f"a time at least {(span + 1) * step:g} s after "
                              f"tmin={tmin:g} (the sustain and one step)", tmax)
    if (tmax - tmin + window) * sfreq > n_samples:
        raise ValidationError("tmax", f"a range of windows inside the recording "
                              f"({n_samples / sfreq:g} s)", (tmin, tmax))
    n_harmonics = check_int(n_harmonics, "n_harmonics", 1)
    contrast = check_number(contrast, "contrast", 0.0)
    onsets = _check_onsets(onsets, n_samples)
    labels = _check_freqs(freqs, onsets.size, sfreq)
    times = tmin + step * np.arange(int(np.floor((tmax - tmin) / step + 1e-9)) + 1)
    n_win = int(round(window * sfreq))
    starts = np.round((times - window / 2) * sfreq).astype(np.int64)
    targets = np.flatnonzero(labels > 0)
    inside = [i for i in targets
              if onsets[i] + starts[0] >= 0 and onsets[i] + starts[-1] + n_win <= n_samples]
    if not inside:
        raise ValidationError("onsets", f"target trials whose windows from {tmin:g} to "
                              f"{tmax:g} s lie inside the recording ({n_samples} samples)",
                              f"{targets.size} target trials, none inside")
    snr = np.empty((len(inside), times.size))
    for row, i in enumerate(inside):
        segments = np.stack([X[:, onsets[i] + s: onsets[i] + s + n_win] for s in starts])
        snr[row] = _snr(segments, sfreq, float(labels[i]), n_harmonics, pad=4)
    course = np.median(snr, axis=0)
    baseline, plateau = (float(v) for v in np.percentile(course, [10, 90]))
    onset, censored = None, False
    if plateau > 0 and plateau >= (1.0 + contrast / np.sqrt(len(inside))) * baseline:
        onset = _sustained_onset(times, course, (baseline + plateau) / 2, span)
        censored = bool(onset is not None and onset <= times[0])
        onset = None if censored else onset
    return ResponseTiming(times, course, baseline, plateau, onset, censored, window,
                          sustain, len(inside))


def _sustained_onset(times, course, level: float, span: int):
    """First time from which ``course`` stays >= ``level`` for ``span`` further windows
    (a run that would end past the last window does not count)."""
    up = course >= level
    for i in range(times.size - span):
        if up[i: i + span + 1].all():
            return float(times[i])
    return None
