"""Synthetic P300 speller sessions (for tests and for examples without the data folder).

Pink background EEG plus, after every flash that contains the attended cell, a P300
modelled as a positive Gaussian bump (peak ``latency`` s, width ``width`` s) with a
centro-parietal spatial pattern, and after every flash a smaller visual N1-like dip.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ValidationError
from ..simulate import pink_noise
from .speller import CommandGrid, FlashSchedule

__all__ = ["SyntheticP300", "p300_session"]


@dataclass
class SyntheticP300:
    """A simulated speller session (same fields as ``datasets.P300Session``)."""

    data: np.ndarray
    sfreq: float
    ch_names: list
    onsets: np.ndarray
    is_target: np.ndarray
    groups: np.ndarray
    codes: np.ndarray
    target_text: list
    grid: CommandGrid

    def epochs(self, tmin: float = 0.0, tmax: float = 0.6, data=None):
        from .epochs import epochs_from_events

        X = epochs_from_events(self.data if data is None else data, self.sfreq, self.onsets,
                               tmin, tmax)
        return X, self.is_target.astype(np.int64)


def p300_session(n_characters: int = 5, grid: CommandGrid | None = None,
                 n_repetitions: int = 5, sfreq: float = 250.0, n_channels: int = 8,
                 amplitude: float = 0.5, latency: float = 0.3, width: float = 0.08,
                 pause: float = 3.0, random_state=None) -> SyntheticP300:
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
    return SyntheticP300(
        data=data, sfreq=float(sfreq), ch_names=[f"EEG{i + 1}" for i in range(n_channels)],
        onsets=onsets, is_target=is_target, groups=np.concatenate(groups),
        codes=np.concatenate(codes), target_text=text, grid=grid,
    )
