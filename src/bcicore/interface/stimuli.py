"""SSVEP stimuli as data: frame-by-frame luminance of each option at a refresh rate.

A display loop asks for the luminance of every option at frame ``k`` and draws it; the
library never opens a window. Two ways of making a flicker at frequency ``f`` on a screen
refreshing at ``R`` Hz:

- **frame counting** (square wave) when ``R / f`` is a whole number ``N`` of frames: the
  option is on for the first ``ceil(N/2)`` frames of each ``N``-frame cycle (12, 15 and
  20 Hz on 60 Hz: 5, 4 and 3 frames; the seed's stimuli);
- **sampled sinusoid** otherwise: ``L_k = (1 + sin(2 pi f k / R + phi)) / 2``, which
  puts the fundamental at exactly ``f`` for any ``f < R/2`` (Manyakov et al.,
  "Sampled sinusoidal stimulation profile and multichannel fuzzy logic classification
  for monitor-based phase-coded SSVEP brain-computer interfacing", J. Neural Eng. 2013;
  Chen et al., PNAS 2015).

:func:`check_frequencies` refuses option sets a detector could not tell apart: two
frequencies closer than its resolution (``1 / window`` Hz for an FFT window of
``window`` seconds), or one within that resolution of a harmonic of another (10 and
20 Hz: the 10 Hz response has a strong 20 Hz component).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import ValidationError

__all__ = [
    "METHODS",
    "frames_per_cycle",
    "flicker",
    "frequency_conflicts",
    "check_frequencies",
    "FlickerStimuli",
]

#: Flicker generation methods.
METHODS = ("auto", "square", "sine")

_TOL = 1e-9


def _check_rate(refresh_rate: float) -> float:
    if isinstance(refresh_rate, bool) or not isinstance(refresh_rate, int | float | np.number):
        raise ValidationError("refresh_rate", "a positive refresh rate in Hz", refresh_rate)
    if not math.isfinite(refresh_rate) or refresh_rate <= 0:
        raise ValidationError("refresh_rate", "a positive refresh rate in Hz", refresh_rate)
    return float(refresh_rate)


def _check_freq(freq: float, refresh_rate: float, argument: str = "freq") -> float:
    if isinstance(freq, bool) or not isinstance(freq, int | float | np.number):
        raise ValidationError(argument, "a frequency in Hz", freq)
    if not math.isfinite(freq) or not 0 < freq < refresh_rate / 2:
        raise ValidationError(
            argument, f"a frequency in (0, {refresh_rate / 2:g}) Hz (below half the "
            f"{refresh_rate:g} Hz refresh rate)", freq)
    return float(freq)


def frames_per_cycle(freq: float, refresh_rate: float = 60.0) -> float:
    """Frames per flicker cycle, ``refresh_rate / freq`` (whole for frame counting)."""
    refresh_rate = _check_rate(refresh_rate)
    return refresh_rate / _check_freq(freq, refresh_rate)


def _whole_frames(freq: float, refresh_rate: float) -> int | None:
    n = refresh_rate / freq
    k = round(n)
    return int(k) if k >= 2 and abs(n - k) < _TOL * n else None


def _method(freq: float, refresh_rate: float, method: str) -> str:
    if method not in METHODS:
        raise ValidationError("method", f"one of {METHODS}", method)
    whole = _whole_frames(freq, refresh_rate)
    if method == "square" and whole is None:
        raise ValidationError(
            "method", f"'sine' or 'auto' for {freq:g} Hz: square-wave frame counting needs "
            f"a whole number of frames per cycle, {refresh_rate:g} / {freq:g} = "
            f"{refresh_rate / freq:.4g}", method)
    if method == "auto":
        return "square" if whole is not None else "sine"
    return method


def flicker(freq: float, n_frames: int, refresh_rate: float = 60.0, method: str = "auto",
            phase: float = 0.0, start: int = 0) -> np.ndarray:
    """Luminance of one option for frames ``start`` to ``start + n_frames - 1``, in [0, 1].

    Parameters
    ----------
    freq : float
        Flicker frequency in Hz, below half the refresh rate.
    n_frames : int
        Number of frames.
    refresh_rate : float
        Display refresh rate in Hz.
    method : {"auto", "square", "sine"}
        ``"auto"``: frame counting when ``refresh_rate / freq`` is whole, else a sampled
        sinusoid.
    phase : float
        Phase in radians (sine) or, for the square wave, as a fraction of the cycle
        ``phase / (2 pi)`` rounded to whole frames.
    start : int
        Index of the first frame (frame 0 is the stimulus onset).
    """
    refresh_rate = _check_rate(refresh_rate)
    freq = _check_freq(freq, refresh_rate)
    if isinstance(n_frames, bool) or not isinstance(n_frames, int | np.integer) or n_frames < 0:
        raise ValidationError("n_frames", "a non-negative integer", n_frames)
    if not math.isfinite(phase):
        raise ValidationError("phase", "a finite phase in radians", phase)
    if isinstance(start, bool) or not isinstance(start, int | np.integer) or start < 0:
        raise ValidationError("start", "a non-negative frame index", start)
    k = np.arange(int(start), int(start) + int(n_frames))
    if _method(freq, refresh_rate, method) == "square":
        n = _whole_frames(freq, refresh_rate)
        assert n is not None
        shift = int(round(phase / (2 * np.pi) * n))
        return (((k + shift) % n) < n / 2).astype(np.float64)
    return 0.5 * (1.0 + np.sin(2 * np.pi * freq * k / refresh_rate + phase))


def frequency_conflicts(freqs: Sequence[float], refresh_rate: float = 60.0,
                        resolution: float = 1.0, n_harmonics: int = 2) -> list[str]:
    """Why a detector could confuse these stimulation frequencies (empty list: it cannot).

    Parameters
    ----------
    freqs : sequence of float
        Stimulation frequencies in Hz.
    refresh_rate : float
        Display refresh rate in Hz (every frequency must be below half of it).
    resolution : float
        Frequency resolution of the detector in Hz, ``1 / window`` for an FFT or CCA
        window of ``window`` seconds (1 Hz for the seed's 1 s segments).
    n_harmonics : int
        Harmonics the detector looks at (fundamental = 1). Frequencies ``f_i`` and
        ``f_j`` conflict when ``|a f_i - b f_j| < resolution`` for some distinct
        ``a, b <= n_harmonics``, or when ``|f_i - f_j| < resolution``.
    """
    refresh_rate = _check_rate(refresh_rate)
    if not isinstance(resolution, int | float) or not resolution > 0:
        raise ValidationError("resolution", "a positive frequency resolution in Hz",
                              resolution)
    if isinstance(n_harmonics, bool) or not isinstance(n_harmonics, int) or n_harmonics < 1:
        raise ValidationError("n_harmonics", "an integer >= 1", n_harmonics)
    fs = [_check_freq(f, refresh_rate, "freqs") for f in freqs]
    problems = []
    for i, fi in enumerate(fs):
        for fj in fs[i + 1:]:
            if abs(fi - fj) < resolution:
                problems.append(f"{fi:g} and {fj:g} Hz are closer than the detector's "
                                f"resolution of {resolution:g} Hz")
                continue
            for a in range(1, n_harmonics + 1):
                for b in range(1, n_harmonics + 1):
                    if a != b and abs(a * fi - b * fj) < resolution:
                        problems.append(
                            f"harmonic {a} of {fi:g} Hz ({a * fi:g} Hz) is within "
                            f"{resolution:g} Hz of harmonic {b} of {fj:g} Hz ({b * fj:g} Hz)")
    return problems


def check_frequencies(freqs: Sequence[float], refresh_rate: float = 60.0,
                      resolution: float = 1.0, n_harmonics: int = 2) -> None:
    """Raise :class:`ValidationError` if :func:`frequency_conflicts` finds any."""
    problems = frequency_conflicts(freqs, refresh_rate, resolution, n_harmonics)
    if problems:
        raise ValidationError("freqs", "frequencies a detector can tell apart",
                              "; ".join(problems))


@dataclass(frozen=True)
class FlickerStimuli:
    """The flicker of every menu option, frame by frame.

    Option ``i`` of the menu screen flickers at ``freqs[i]``. Frequencies are checked at
    construction with :func:`check_frequencies`.

    Parameters
    ----------
    freqs : tuple of float
        One frequency per option, in Hz (the seed: 12, 15, 20 Hz).
    refresh_rate : float
        Display refresh rate in Hz.
    method : {"auto", "square", "sine"}
        For every option (see :func:`flicker`).
    phases : tuple of float or None
        Phase of each option in radians (default 0).
    resolution, n_harmonics : float, int
        Passed to :func:`check_frequencies`.

    Examples
    --------
    >>> stim = FlickerStimuli((12.0, 15.0, 20.0), refresh_rate=60.0)
    >>> stim.methods
    ('square', 'square', 'square')
    >>> stim.frame(0), stim.frame(3)
    (array([1., 1., 1.]), array([0., 0., 1.]))
    """

    freqs: tuple[float, ...]
    refresh_rate: float = 60.0
    method: str = "auto"
    phases: tuple[float, ...] | None = None
    resolution: float = 1.0
    n_harmonics: int = 2

    def __post_init__(self):
        freqs = tuple(float(f) for f in np.atleast_1d(np.asarray(self.freqs, dtype=float)))
        if not freqs:
            raise ValidationError("freqs", "at least one frequency", self.freqs)
        object.__setattr__(self, "freqs", freqs)
        check_frequencies(freqs, self.refresh_rate, self.resolution, self.n_harmonics)
        phases = (0.0,) * len(freqs) if self.phases is None else tuple(self.phases)
        if len(phases) != len(freqs):
            raise ValidationError("phases", f"{len(freqs)} phases, one per frequency",
                                  len(phases))
        object.__setattr__(self, "phases", tuple(float(p) for p in phases))
        for f in freqs:
            _method(f, float(self.refresh_rate), self.method)

    @property
    def methods(self) -> tuple[str, ...]:
        """The method actually used for each option ("square" or "sine")."""
        return tuple(_method(f, float(self.refresh_rate), self.method) for f in self.freqs)

    @property
    def n_options(self) -> int:
        return len(self.freqs)

    def frames(self, n_frames: int, start: int = 0) -> np.ndarray:
        """Luminance ``(n_options, n_frames)`` in [0, 1] from frame ``start`` on."""
        assert self.phases is not None
        return np.stack([flicker(f, n_frames, self.refresh_rate, self.method, p, start)
                         for f, p in zip(self.freqs, self.phases, strict=True)])

    def frame(self, k: int) -> np.ndarray:
        """Luminance of every option at frame ``k`` (what a display loop draws)."""
        if isinstance(k, bool) or not isinstance(k, int | np.integer) or k < 0:
            raise ValidationError("k", "a non-negative frame index", k)
        return self.frames(1, start=int(k))[:, 0]

    def n_frames(self, duration: float) -> int:
        """Frames shown in ``duration`` seconds."""
        if not math.isfinite(duration) or duration < 0:
            raise ValidationError("duration", "non-negative seconds", duration)
        return int(round(duration * self.refresh_rate))
