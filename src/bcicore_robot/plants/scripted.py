"""Scripted drives of the navigation plant: a command list without a BCI, and a stopwatch.

Not part of the plant itself: :func:`run_commands` replays a logged or scripted command
sequence (e.g. the denominator of the closed-loop benchmarks), and
:func:`plant_steps_per_second` times the plant alone.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from ._rooms import Room
from .base import check_duration
from .navigation import HomePlant

__all__ = ["run_commands", "plant_steps_per_second"]


def run_commands(plant: HomePlant, commands: Iterable[str | None], period: float = 4.0,
                 until_goal: bool = True) -> np.ndarray:
    """Apply one command every ``period`` s (``None`` = no command), stepping in between.

    A scripted low-level session without a BCI, e.g. to time the plant alone (the
    denominator of the closed-loop benchmark) or to replay a logged command sequence.

    Returns
    -------
    ndarray (n, 4)
        The GPS log.
    """
    period = check_duration(period, "period")  # a PlantError, as the plant's own checks
    for cmd in commands:
        if cmd is not None:
            plant.apply(cmd)
        plant.step(period)
        if until_goal and plant.at_goal:
            break
    return plant.gps_log


def plant_steps_per_second(room: Room | None = None, duration: float = 60.0,
                           repeat: int = 5, seed: int = 0) -> float:
    """Median physics steps per second of the plant alone (a stopwatch, not a test).

    Drives a fresh :class:`HomePlant` for ``duration`` simulated seconds with a seeded
    random command every 4 s (the seed's selection period), ``repeat`` times, and returns
    the median of steps / wall-clock seconds. This is the denominator of a closed-loop
    speed ratio: ``trials_per_second * steps_per_trial / plant_steps_per_second()``.
    """
    import time

    room = Room.study1() if room is None else room
    rng = np.random.default_rng(seed)
    moves: list[str | None] = ["left", "right", None, None]
    script = [moves[int(i)] for i in rng.integers(len(moves), size=int(duration / 4.0))]
    rates = []
    for _ in range(max(1, int(repeat))):
        plant = HomePlant(room, start=next(iter(room.starts)), heading_noise=0.05,
                          random_state=seed)
        t0 = time.perf_counter()
        run_commands(plant, script, period=4.0, until_goal=False)
        rates.append(plant.n_steps / (time.perf_counter() - t0))
    return float(np.median(rates))
