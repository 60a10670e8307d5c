"""Stream-driven closed-loop trials against real time, on one core.

Ours: one Study-I trial whose selections come out of an EEG stream — the user's attention
drives a synthetic SSVEP stream (:class:`bcicore.simulate.attention.SyntheticSSVEPStream`)
through the fitted ``ssvep-cca-lr`` detector and the ``evidence`` selection policy
(:class:`bcicore.stream.selector.StreamSelector`), then the hierarchical menu, the event
bus, the GP skill (hierarchical mode) and the pymunk plant. The figure is the real-time
factor: seconds of EEG streamed (= simulated seconds of the trial) per wall-clock second,
the median over rounds. The issue asks >= 100x on one core (so that the README's Study I
finishes in minutes); the floor below is set from measurement (a failing ratio is measured
again, as the ``compare`` fixture does, so that a load burst does not fail CI).

"On one core" is measured as the process's CPU time (``time.process_time``), not wall
time: on the shared 2-core machine another job can hold the core for seconds at a time
(a suite run at load 4-6 measured 75x on the wall clock for a loop that costs the same),
and the time the scheduler gives to someone else is not a cost of the loop. The wall-clock
factor is reported beside it.
"""

from __future__ import annotations

import math
import statistics
import time

import pytest

from bcicore.interface.selectors import SimulatedSelector
from bcicore.simulate.attention import snr_for_accuracy
from bcicore.simulate.stream_users import (
    STREAM_USERS_CURVE,
    calibrate_synthetic_user,
    synthetic_stream_selector,
)
from bcicore_robot.plants.navigation import Room
from bcicore_robot.session import Session
from bcicore_robot.user import SimulatedUser

#: Measured 2026-12-15 on the shared 2-core machine (BLAS 1 thread, a Study-I run on the
#: other core, or idle after merging main): 277-361x (low-level, 61 s simulated) and
#: 173-360x (hierarchical, 41 s), depending on the load. The floor is the issue's 100x
#: with a margin, 0.7 of the lowest measured factor (a loop half again as costly fails).
REALTIME_FLOOR = 120.0
ROUNDS = 5
ATTEMPTS = 3


@pytest.fixture(scope="module")
def trained():
    """A Study-I session with a skill (three perfect demonstrations) and a calibrated
    synthetic user of the studies' mean accuracy (77.5 %)."""
    snr = float(snr_for_accuracy(0.775, STREAM_USERS_CURVE))
    calibrated = calibrate_synthetic_user(snr, random_state=0)
    sess = Session(Room.study1(), SimulatedSelector(1.0, 3.0, random_state=0), random_state=0)
    task = None
    for _ in range(6):
        sess.run_trial(SimulatedUser("low_level", task=task, selection_time=3.0), "S1",
                       restart_on_discard=True)
        task = sess.menu.tasks[0] if sess.menu.tasks else None
        if task and sess.store.n_demonstrations(task) >= 3:
            break
    assert task is not None
    return sess, task, snr, calibrated


def _realtime_factor(trial) -> tuple[float, float, float, float]:
    """(median simulated s per CPU s, simulated s, median CPU s, median wall-clock factor)
    over ROUNDS rounds."""
    cpus, walls, sims = [], [], []
    for _ in range(ROUNDS):
        t0, c0 = time.perf_counter(), time.process_time()
        sims.append(trial())
        cpus.append(max(time.process_time() - c0, 1e-9))
        walls.append(time.perf_counter() - t0)
    ratios = [s / c for s, c in zip(sims, cpus, strict=True)]
    wall_ratios = [s / w for s, w in zip(sims, walls, strict=True)]
    return (statistics.median(ratios), statistics.median(sims), statistics.median(cpus),
            statistics.median(wall_ratios))


@pytest.mark.parametrize("mode", ["low_level", "hierarchical"])
def test_stream_driven_trial_runs_faster_than_real_time(trained, benchmark, mode):
    sess, task, snr, calibrated = trained

    def trial() -> float:
        # the same user and noise every round: the same trial, so rounds time one thing
        sel = synthetic_stream_selector(snr, calibrated=calibrated, blank="rest",
                                        random_state=7)
        sess.selector = sel
        expected = max(0.25, math.ceil(sel.expected_selection_time / 0.25 - 1e-9) * 0.25)
        t = sess.run_trial(SimulatedUser(mode, task=task, save=False,
                                         selection_time=expected), "S1")
        assert t.selections > 0
        return sel.time  # seconds of EEG streamed = simulated seconds of the trial

    benchmark.pedantic(trial, rounds=1, iterations=1)
    attempts = []
    for _ in range(ATTEMPTS):
        factor, sim, cpu, wall_factor = _realtime_factor(trial)
        attempts.append(factor)
        if factor >= REALTIME_FLOOR:
            break
    benchmark.extra_info.update({"simulated_s": sim, "cpu_s": cpu, "realtime_factor": factor,
                                 "wall_clock_factor": wall_factor, "floor": REALTIME_FLOOR,
                                 "attempts": attempts})
    print(f"\n{mode} stream-driven Study-I trial: {sim:.0f} s simulated in {cpu:.2f} CPU s, "
          f"{factor:.0f}x real time on one core (need >= {REALTIME_FLOOR:.0f}x; attempts "
          f"{', '.join(f'{a:.0f}' for a in attempts)}; wall clock {wall_factor:.0f}x)")
    assert factor >= REALTIME_FLOOR, (mode, attempts)
