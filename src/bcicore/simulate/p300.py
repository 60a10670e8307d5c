"""Synthetic P300 speller sessions (for tests and for examples without the data folder).

Pink background EEG plus, after every flash that contains the attended cell, a P300
modelled as a positive Gaussian bump (peak ``latency`` s, width ``width`` s) with a
centro-parietal spatial pattern, and after every flash a smaller visual N1-like dip.
"""

from __future__ import annotations

import numpy as np

from ..errors import ValidationError
from ..io.datasets import P300Session
from ..p300.speller import CommandGrid, FlashSchedule
from .noise import alpha_rhythm, pink_noise

__all__ = ["p300_epochs", "p300_session"]


def p300_topography(n_channels: int) -> tuple[np.ndarray, np.ndarray]:
    """Gains of the P3 (parietal) and of the exogenous P1/N1 (occipital) per channel.

    Channels are taken as ordered front to back (as Fz C3 Cz C4 Pz PO7 Oz PO8 roughly
    are): the P3 peaks at 60 % of the way back, the visual P1/N1 at the back.
    """
    pos = np.linspace(0.0, 1.0, n_channels) if n_channels > 1 else np.array([0.6])
    p3 = np.exp(-0.5 * ((pos - 0.6) / 0.35) ** 2)
    visual = np.exp(-0.5 * ((pos - 1.0) / 0.35) ** 2)
    return p3, visual


def erp_bump(t: np.ndarray, latency: np.ndarray, width: float) -> np.ndarray:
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
    rng = np.random.default_rng(random_state)
    n = int(n_target) + int(n_nontarget)
    y = rng.permutation(np.r_[np.ones(n_target, int), np.zeros(n_nontarget, int)])
    t = tmin + np.arange(n_times) / sfreq
    p3_gain, visual_gain = p300_topography(n_channels)
    # exogenous components, every flash; amplitudes in units of p300_amplitude
    jitter = 0.01 * rng.standard_normal(n)
    visual = 0.4 * erp_bump(t, 0.10 + jitter, 0.02) - 0.6 * erp_bump(t, 0.17 + jitter, 0.03)
    erp = visual[:, None, :] * visual_gain[None, :, None]
    # endogenous components, targets only
    lat = latency + latency_jitter * rng.standard_normal(n)
    amp = rng.lognormal(0.0, 0.3, n) * y
    n2 = -0.4 * erp_bump(t, lat - 0.08, 0.03)
    p3 = erp_bump(t, lat, 0.07)
    erp = erp + amp[:, None, None] * (p3[:, None, :] * p3_gain[None, :, None]
                                      + n2[:, None, :] * (0.5 + 0.5 * p3_gain)[None, :, None])
    background = np.empty((n, n_channels, n_times))
    for k in range(n):
        b = pink_noise(n_channels, n_times, random_state=rng)
        b = b + 0.5 * alpha_rhythm(n_channels, n_times, sfreq, rng)
        background[k] = b / b.std(axis=1, keepdims=True)
    return noise_std * background + p300_amplitude * erp, y


def p300_session(n_characters: int = 5, grid: CommandGrid | None = None,
                 n_repetitions: int = 5, sfreq: float = 250.0, n_channels: int = 8,
                 amplitude: float = 0.5, latency: float = 0.3, width: float = 0.08,
                 pause: float = 3.0, random_state=None) -> P300Session:
    """Simulate a copy-spelling session on ``grid`` (default: the seed's robot grid).

    Parameters
    ----------
    n_characters : int
        Selections to spell (targets drawn uniformly from the grid).
    n_repetitions : int
        Repetitions of every row and column per selection.
    amplitude : float
        P300 peak in units of the background's standard deviation.
    pause : float
        Seconds between selections (the gap used to group flashes by character).
    """
    if n_characters < 1:
        raise ValidationError("n_characters", "an integer >= 1", n_characters)
    grid = CommandGrid() if grid is None else grid
    rng = np.random.default_rng(random_state)
    onsets_l: list[np.ndarray] = []
    codes: list[np.ndarray] = []
    targets: list[np.ndarray] = []
    groups: list[np.ndarray] = []
    text: list[str] = []
    t = 1.0
    for k in range(n_characters):
        r, c = int(rng.integers(grid.n_rows)), int(rng.integers(grid.n_cols))
        label = grid.label(r, c)
        text.append(label)
        sched = FlashSchedule(grid, n_repetitions, random_state=rng)
        tcodes = set(grid.codes_of(label))
        onsets_l.append(t + sched.onsets)
        codes.append(sched.codes)
        targets.append(np.isin(sched.codes, list(tcodes)))
        groups.append(np.full(len(sched), k))
        t = t + sched.onsets[-1] + pause
    onsets_s = np.concatenate(onsets_l)
    n_samples = int((t + 1.0) * sfreq)
    data = pink_noise(n_channels, n_samples, random_state=rng)
    onsets = np.asarray(np.round(onsets_s * sfreq), dtype=np.int64)
    is_target = np.concatenate(targets)
    tt = np.arange(int(0.8 * sfreq)) / sfreq
    p300 = np.exp(-0.5 * ((tt - latency) / width) ** 2)
    n1 = -np.exp(-0.5 * ((tt - 0.12) / 0.03) ** 2)
    pattern = np.linspace(0.3, 1.0, n_channels)  # stronger towards parietal channels
    for o, tgt in zip(onsets.tolist(), is_target.tolist(), strict=True):
        seg = slice(o, min(o + tt.size, n_samples))
        m = seg.stop - seg.start
        data[:, seg] += 0.3 * amplitude * n1[:m] * pattern[::-1, None]
        if tgt:
            data[:, seg] += amplitude * p300[:m] * pattern[:, None]
    return P300Session(
        data=data, sfreq=float(sfreq), ch_names=[f"EEG{i + 1}" for i in range(n_channels)],
        onsets=onsets, is_target=is_target, groups=np.concatenate(groups),
        codes=np.concatenate(codes), target_text=text, grid=grid, n_rows=grid.n_rows,
        n_cols=grid.n_cols,
    )
