"""The small interfaces that connect detectors, learners, menus and plants.

They are ``typing.Protocol`` classes: anything with the right methods fits, no
inheritance needed. ``Decision`` is the one value that flows out of every detector.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol, Self, runtime_checkable

import numpy as np

__all__ = ["Decision", "StreamDetector", "Regressor", "TrajectoryModel", "Plant"]


@dataclass(frozen=True)
class Decision:
    """One decision of a streaming detector.

    Attributes
    ----------
    label : float or None
        The detected class (for SSVEP the target frequency in Hz, for P300 the selected
        cell); ``None`` when the user is at rest or the window held bad samples.
    scores : ndarray
        One score per candidate class, in the detector's class order (larger = likelier).
    time : float
        Stream time in seconds of the newest sample used; 0 is the first sample after
        ``reset``.
    confident : bool
        True when the detector would act on ``label`` (e.g. a probability threshold).
    """

    label: float | None
    scores: np.ndarray = field(repr=False)
    time: float
    confident: bool


@runtime_checkable
class StreamDetector(Protocol):
    """Turns chunks of continuous EEG into decisions (SSVEP, rest state, P300 online)."""

    sfreq: float

    def update(self, chunk: np.ndarray) -> list[Decision]: ...

    def reset(self) -> None: ...


@runtime_checkable
class Regressor(Protocol):
    """Maps inputs to outputs, e.g. robot position to heading (GP, GRNN)."""

    def fit(self, X: np.ndarray, y: np.ndarray) -> Self: ...

    def predict(self, X: np.ndarray, return_std: bool = False): ...


@runtime_checkable
class TrajectoryModel(Protocol):
    """Learns trajectories from demonstrations and reproduces mean and covariance."""

    def fit(self, demos: Sequence[np.ndarray]) -> Self: ...

    def reproduce(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...


@runtime_checkable
class Plant(Protocol):
    """What a command drives: a simulated or real robot."""

    def apply(self, command: str) -> None: ...

    def step(self, dt: float) -> None: ...
