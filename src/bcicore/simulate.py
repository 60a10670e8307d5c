"""Synthetic EEG and simulated users, for tests and for examples without recordings.

The SSVEP generator follows the usual description of occipital EEG during flicker
stimulation: a 1/f ("pink") background, a spontaneous alpha rhythm that is strongest at
rest, and a steady-state response at the flicker frequency and its harmonics with a
channel-specific gain and phase (Herrmann, Exp. Brain Res. 2001; Regan 1989).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .errors import ValidationError
from .protocols import Decision

__all__ = [
    "pink_noise",
    "ssvep_eeg",
    "ssvep_session",
    "p300_epochs",
    "Selection",
    "SimulatedSelector",
    "ReplaySelector",
]


def _rng(random_state) -> np.random.Generator:
    return np.random.default_rng(random_state)


def pink_noise(n_channels: int, n_samples: int, exponent: float = 1.0, random_state=None):
    """Gaussian noise with power spectral density proportional to ``1 / f**exponent``.

    Each channel is scaled to unit standard deviation.
    """
    if n_samples < 2:
        raise ValidationError("n_samples", "an integer >= 2", n_samples)
    rng = _rng(random_state)
    white = rng.standard_normal((n_channels, n_samples))
    spectrum = np.fft.rfft(white, axis=1)
    f = np.fft.rfftfreq(n_samples)
    f[0] = f[1]  # no infinite gain at DC
    spectrum *= f ** (-exponent / 2.0)
    noise = np.fft.irfft(spectrum, n=n_samples, axis=1)
    noise -= noise.mean(axis=1, keepdims=True)
    return noise / noise.std(axis=1, keepdims=True)


def _alpha(n_channels, n_samples, sfreq, rng, peak=10.0, width=1.5):
    noise = rng.standard_normal((n_channels, n_samples))
    spectrum = np.fft.rfft(noise, axis=1)
    f = np.fft.rfftfreq(n_samples, 1.0 / sfreq)
    spectrum *= np.exp(-0.5 * ((f - peak) / width) ** 2)
    alpha = np.fft.irfft(spectrum, n=n_samples, axis=1)
    return alpha / (alpha.std(axis=1, keepdims=True) + 1e-300)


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
    rng = _rng(random_state)
    background = pink_noise(n_channels, n_samples, random_state=rng)
    alpha_gain = alpha * (2.0 if freq is None else 1.0)
    background = background + alpha_gain * _alpha(n_channels, n_samples, sfreq, rng)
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
    :class:`bcicore.datasets.SSVEPSession` whose ``raw`` is an ``mne.io.RawArray``.
    """
    import mne

    from .datasets import SSVEPSession

    rng = _rng(random_state)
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


# ---------------------------------------------------------------------------------------
# P300 epochs


def _p300_topography(n_channels: int) -> tuple[np.ndarray, np.ndarray]:
    """Gains of the P3 (parietal) and of the exogenous P1/N1 (occipital) per channel.

    Channels are taken as ordered front to back (as Fz C3 Cz C4 Pz PO7 Oz PO8 roughly
    are): the P3 peaks at 60 % of the way back, the visual P1/N1 at the back.
    """
    pos = np.linspace(0.0, 1.0, n_channels) if n_channels > 1 else np.array([0.6])
    p3 = np.exp(-0.5 * ((pos - 0.6) / 0.35) ** 2)
    visual = np.exp(-0.5 * ((pos - 1.0) / 0.35) ** 2)
    return p3, visual


def _bump(t: np.ndarray, latency: np.ndarray, width: float) -> np.ndarray:
    return np.exp(-0.5 * ((t[None, :] - latency[:, None]) / width) ** 2)


def p300_epochs(
    n_target: int = 30,
    n_nontarget: int = 150,
    n_channels: int = 8,
    sfreq: float = 256.0,
    tmin: float = 0.0,
    tmax: float = 0.6,
    p300_amplitude: float = 5e-6,
    latency: float = 0.32,
    latency_jitter: float = 0.03,
    noise_std: float = 10e-6,
    random_state=None,
) -> tuple[np.ndarray, np.ndarray]:
    """Synthetic flash-locked epochs with a realistic ERP, ``X (n, n_channels, n_times)``.

    Every flash evokes the exogenous visual P1 (about 100 ms, positive) and N1 (about
    170 ms, negative), strongest at the back; flashes of the attended item add the N2
    (about 250 ms, negative, central) and the P3 (P300b: broad, positive, peaking at
    ``latency`` over parietal sites) with trial-to-trial latency jitter and amplitude
    variability (Polich, Clin. Neurophysiol. 2007; Luck, *An Introduction to the
    Event-Related Potential Technique*, 2014). The background is 1/f noise plus alpha.

    Parameters
    ----------
    n_target, n_nontarget : int
        Number of target and non-target epochs (returned shuffled).
    n_channels : int
        Channels ordered front to back.
    sfreq : float
        Sampling frequency in Hz.
    tmin, tmax : float
        Epoch window in seconds relative to the flash, ``[tmin, tmax)``.
    p300_amplitude : float
        Mean P3 peak in volts on the channel with the largest gain (about 5 uV).
    latency, latency_jitter : float
        Mean P3 peak latency and its trial-to-trial standard deviation in seconds.
    noise_std : float
        Standard deviation of the background in volts.
    random_state : int, Generator or None

    Returns
    -------
    X : ndarray, shape (n_target + n_nontarget, n_channels, n_times)
        Volts.
    y : ndarray of int, shape (n_target + n_nontarget,)
        1 for target flashes, 0 otherwise.
    """
    for name, value in (("n_target", n_target), ("n_nontarget", n_nontarget)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
            raise ValidationError(name, "a non-negative integer", value)
    if n_target + n_nontarget == 0:
        raise ValidationError("n_target", "n_target + n_nontarget >= 1", n_target)
    if not np.isfinite(sfreq) or sfreq <= 0:
        raise ValidationError("sfreq", "a positive finite frequency in Hz", sfreq)
    if n_channels < 1:
        raise ValidationError("n_channels", "an integer >= 1", n_channels)
    n_times = int(round((tmax - tmin) * sfreq))
    if n_times < 2:
        raise ValidationError("tmax", f"at least 2 samples after tmin={tmin}", tmax)
    rng = _rng(random_state)
    n = int(n_target) + int(n_nontarget)
    y = rng.permutation(np.r_[np.ones(n_target, int), np.zeros(n_nontarget, int)])
    t = tmin + np.arange(n_times) / sfreq
    p3_gain, visual_gain = _p300_topography(n_channels)
    # exogenous components, every flash; amplitudes in units of p300_amplitude
    jitter = 0.01 * rng.standard_normal(n)
    visual = 0.4 * _bump(t, 0.10 + jitter, 0.02) - 0.6 * _bump(t, 0.17 + jitter, 0.03)
    erp = visual[:, None, :] * visual_gain[None, :, None]
    # endogenous components, targets only
    lat = latency + latency_jitter * rng.standard_normal(n)
    amp = rng.lognormal(0.0, 0.3, n) * y
    n2 = -0.4 * _bump(t, lat - 0.08, 0.03)
    p3 = _bump(t, lat, 0.07)
    erp = erp + amp[:, None, None] * (p3[:, None, :] * p3_gain[None, :, None]
                                      + n2[:, None, :] * (0.5 + 0.5 * p3_gain)[None, :, None])
    background = np.empty((n, n_channels, n_times))
    for k in range(n):
        b = pink_noise(n_channels, n_times, random_state=rng)
        b = b + 0.5 * _alpha(n_channels, n_times, sfreq, rng)
        background[k] = b / b.std(axis=1, keepdims=True)
    return noise_std * background + p300_amplitude * erp, y


# ---------------------------------------------------------------------------------------
# Simulated users


@dataclass(frozen=True)
class Selection:
    """What a simulated user's selection produced.

    Attributes
    ----------
    index : int or None
        The option the BCI selected (what the menu receives), None when the detector
        gave no usable decision (rest, or no decision before the trial ended).
    intended : int
        The option the user attended.
    duration : float
        Seconds the selection took.
    decision : Decision or None
        The detector decision behind ``index`` (ReplaySelector only).
    """

    index: int | None
    intended: int
    duration: float
    decision: Decision | None = None

    @property
    def correct(self) -> bool:
        return self.index == self.intended


def _check_index(value, name: str, n: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or not 0 <= value < n:
        raise ValidationError(name, f"an option index in 0..{n - 1}", value)
    return int(value)


class SimulatedSelector:
    """A user of an imperfect BCI: right with probability ``accuracy``.

    Parameters
    ----------
    accuracy : float
        Probability that the intended option is selected; otherwise one of the other
        options, uniformly (the usual symmetric-channel model behind Wolpaw's ITR).
    selection_time : float
        Seconds every selection takes (the seed: 4 s of FFT averaging).
    random_state : int, Generator or None

    Attributes
    ----------
    elapsed : float
        Total seconds spent selecting.
    n_selections, n_errors : int
    """

    def __init__(self, accuracy: float = 0.9, selection_time: float = 4.0, random_state=None):
        if not isinstance(accuracy, int | float) or not 0.0 <= accuracy <= 1.0:
            raise ValidationError("accuracy", "a probability in [0, 1]", accuracy)
        if not isinstance(selection_time, int | float) or not (
            np.isfinite(selection_time) and selection_time >= 0
        ):
            raise ValidationError("selection_time", "non-negative seconds", selection_time)
        self.accuracy = float(accuracy)
        self.selection_time = float(selection_time)
        self.random_state = random_state
        self._rng = _rng(random_state)
        self.elapsed = 0.0
        self.n_selections = 0
        self.n_errors = 0

    def select(self, intended: int, n_options: int) -> Selection:
        """Select among ``n_options`` while attending option ``intended``."""
        if isinstance(n_options, bool) or not isinstance(n_options, int | np.integer) or (
            n_options < 1
        ):
            raise ValidationError("n_options", "an integer >= 1", n_options)
        intended = _check_index(intended, "intended", int(n_options))
        index = intended
        if n_options > 1 and self._rng.random() >= self.accuracy:
            wrong = int(self._rng.integers(0, n_options - 1))
            index = wrong + (wrong >= intended)  # uniformly one of the others
        self.elapsed += self.selection_time
        self.n_selections += 1
        self.n_errors += index != intended
        return Selection(index, intended, self.selection_time)


class ReplaySelector:
    """A user whose every selection is a real EEG trial of the attended class.

    Each :meth:`select` draws a recorded trial whose label is the attended option's
    frequency, streams it chunk by chunk through a fitted streaming detector and hands the
    detector's decision to the caller (the menu); :meth:`watch` streams rest trials, as
    while the user watches the robot. Trials of a class are drawn without replacement
    and reshuffled when exhausted.

    Parameters
    ----------
    detector : StreamDetector
        Fitted detector (``update(chunk) -> list[Decision]``, ``reset()``, ``sfreq``);
        decision labels are frequencies in Hz, None for rest.
    X : ndarray, shape (n_trials, n_channels, n_times)
        Recorded trials (e.g. ``SSVEPSession.epochs``), volts.
    labels : ndarray, shape (n_trials,)
        Frequency of each trial in Hz; ``rest_label`` (default 0.0) or NaN marks rest.
    option_freqs : sequence of float
        Frequency of menu option ``i`` (the stimulus that option flickers at).
    chunk : int
        Samples per ``update`` call (32 = 125 ms at 256 Hz, like an amplifier block).
    decision : {"last", "first"}
        ``"last"``: the last decision when the trial ends. ``"first"``: the first
        confident decision with a label (the trial stops there); None if none comes.
    reset_each_trial : bool
        Reset the detector before each selection (the menu appearing is a new start).
    rest_label : float
        Label value of rest trials.
    random_state : int, Generator or None
    """

    def __init__(self, detector, X, labels, option_freqs, chunk: int = 32,
                 decision: str = "last", reset_each_trial: bool = True, rest_label: float = 0.0,
                 random_state=None):
        if not (callable(getattr(detector, "update", None))
                and callable(getattr(detector, "reset", None))):
            raise ValidationError("detector", "a StreamDetector with update() and reset()",
                                  type(detector).__name__)
        X = np.asarray(X, dtype=np.float64)
        if X.ndim != 3 or X.shape[0] == 0 or X.shape[2] < 1:
            raise ValidationError("X", "trials of shape (n_trials, n_channels, n_times)",
                                  X.shape)
        if not np.isfinite(X).all():
            raise ValidationError("X", "finite values (no NaN or inf)",
                                  f"{int((~np.isfinite(X)).sum())} non-finite samples")
        labels = np.asarray(labels, dtype=np.float64)
        if labels.shape != (X.shape[0],):
            raise ValidationError("labels", f"shape ({X.shape[0]},) like X", labels.shape)
        if decision not in ("last", "first"):
            raise ValidationError("decision", "'last' or 'first'", decision)
        if isinstance(chunk, bool) or not isinstance(chunk, int | np.integer) or chunk < 1:
            raise ValidationError("chunk", "a positive number of samples", chunk)
        freqs = np.asarray(option_freqs, dtype=np.float64)
        if freqs.ndim != 1 or freqs.size == 0 or not np.isfinite(freqs).all():
            raise ValidationError("option_freqs", "a non-empty sequence of frequencies",
                                  option_freqs)
        rest = np.isnan(labels) | (labels == rest_label)
        missing = [float(f) for f in freqs if not np.any(~rest & np.isclose(labels, f))]
        if missing:
            raise ValidationError("option_freqs", f"frequencies with trials among "
                                  f"{sorted(set(labels[~rest].tolist()))}", missing)
        self.detector = detector
        self.X = X
        self.labels = labels
        self.option_freqs = freqs
        self.chunk = int(chunk)
        self.decision = decision
        self.reset_each_trial = reset_each_trial
        self.rest_label = rest_label
        self.sfreq = float(detector.sfreq)
        self._rng = _rng(random_state)
        self._pools: dict[float | None, list[int]] = {}
        self._members = {float(f): np.flatnonzero(~rest & np.isclose(labels, f))
                         for f in freqs}
        self._members_rest = np.flatnonzero(rest)
        self.elapsed = 0.0
        self.n_selections = 0
        self.n_errors = 0

    @classmethod
    def from_session(cls, detector, sessions, option_freqs, tmin: float = 0.0,
                     tmax: float = 5.0, **kwargs) -> ReplaySelector:
        """Build from one or more :class:`bcicore.datasets.SSVEPSession` recordings."""
        if not isinstance(sessions, list | tuple):
            sessions = [sessions]
        parts = [s.epochs(tmin, tmax) for s in sessions]
        X = np.concatenate([p[0] for p in parts])
        y = np.concatenate([p[1] for p in parts])
        return cls(detector, X, y, option_freqs, **kwargs)

    def _draw(self, key: float | None) -> int:
        pool = self._pools.get(key)
        if not pool:
            members = self._members_rest if key is None else self._members[key]
            pool = list(self._rng.permutation(members))
            self._pools[key] = pool
        return int(pool.pop())

    def _stream(self, trial: np.ndarray, stop_on_confident: bool):
        """Feed ``trial`` in chunks; returns (decisions, samples streamed)."""
        out: list[Decision] = []
        n = trial.shape[1]
        for start in range(0, n, self.chunk):
            stop = min(start + self.chunk, n)
            new = self.detector.update(trial[:, start:stop])
            out += new
            if stop_on_confident and any(d.confident and d.label is not None for d in new):
                return out, stop
        return out, n

    def _index_of(self, d: Decision | None) -> int | None:
        if d is None or d.label is None:
            return None
        hits = np.flatnonzero(np.isclose(self.option_freqs, float(d.label), atol=1e-3))
        return int(hits[0]) if hits.size else None

    def select(self, intended: int, n_options: int | None = None) -> Selection:
        """Attend option ``intended`` for one recorded trial; returns the BCI's choice."""
        n = len(self.option_freqs)
        if n_options is not None:
            if isinstance(n_options, bool) or not isinstance(n_options, int | np.integer) or (
                not 1 <= n_options <= n
            ):
                raise ValidationError("n_options", f"an integer in 1..{n} (options with a "
                                      f"stimulus frequency)", n_options)
            n = int(n_options)
        intended = _check_index(intended, "intended", n)
        trial = self.X[self._draw(float(self.option_freqs[intended]))]
        if self.reset_each_trial:
            self.detector.reset()
        first = self.decision == "first"
        decisions, n_samples = self._stream(trial, stop_on_confident=first)
        if first:
            chosen = next((d for d in decisions if d.confident and d.label is not None), None)
        else:
            chosen = decisions[-1] if decisions else None
        index = self._index_of(chosen)
        if index is not None and index >= n:  # a stimulus not on this screen
            index = None
        duration = n_samples / self.sfreq
        self.elapsed += duration
        self.n_selections += 1
        self.n_errors += index != intended
        return Selection(index, intended, duration, chosen)

    def watch(self, duration: float) -> list[Decision]:
        """Stream ``duration`` seconds of rest trials; returns every decision made."""
        if not np.isfinite(duration) or duration < 0:
            raise ValidationError("duration", "non-negative seconds", duration)
        if self._members_rest.size == 0:
            raise ValidationError("labels", f"rest trials (label {self.rest_label} or NaN) "
                                  "to stream while watching", "none")
        need = int(round(duration * self.sfreq))
        out: list[Decision] = []
        while need > 0:
            trial = self.X[self._draw(None)][:, :need]
            decisions, n_samples = self._stream(trial, stop_on_confident=False)
            out += decisions
            need -= n_samples
        self.elapsed += duration
        return out
