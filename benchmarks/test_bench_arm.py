"""NAO arm: IK solves/s along a gesture against a textbook pinocchio DLS loop, and GMR -> IK.

1. Warm-started IK along a 200-point gesture (the GMR mean of a learned ``*WAVE``).
   Anchor: the textbook damped least-squares loop written straight from the equations with
   numpy and pinocchio (``computeFrameJacobian``, ``log6``, ``Jlog6``, a 5x5
   ``numpy.linalg.solve``, ``np.clip``), fixed damping, the same weights, tolerances,
   joint limits, warm starts and an equivalent stall rule, so both stop at the same
   accuracy. Asserted: both solve every point, the ratio of medians (the ``compare``
   fixture: interleaved rounds, a failing ratio re-measured up to twice) is at least
   ``MIN_IK_RATIO``, and ours reaches >= 10,000 solves/s (re-measured likewise).
2. One gesture end to end: GMR mean and covariance at 50 Hz -> IK (first point cold) ->
   joint trajectory. Reported: time per reproduction and the real-time factor (gesture
   duration / compute time), asserted >= ``MIN_REAL_TIME_FACTOR``.

Noisy shared machine: BLAS is pinned to one thread (``benchmarks/conftest.py``); the two
absolute figures the issue sets (solves/s, real-time factor) are asserted far below what
is measured and re-measured before failing.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")

from bcicore.skills import SkillStore  # noqa: E402
from bcicore_robot.gestures import REST_POSTURE, GestureLibrary  # noqa: E402
from bcicore_robot.plants.arm import ArmModel, build_nao_right_arm  # noqa: E402
from bcicore_robot.plants.ik import DampedLeastSquaresIK  # noqa: E402

N_POINTS = 200
MIN_SOLVES_PER_S = 10_000
MIN_IK_RATIO = 1.3   # measured 1.7-2.1x on the shared 2-core machine (docs/arm.md)
MIN_REAL_TIME_FACTOR = 50.0  # measured 190-500x
ATTEMPTS = 3  # as benchmarks/conftest.py: a failing figure is measured again up to twice


def median_seconds(func: Callable[[], object], repeat: int = 15) -> float:
    """Median CPU seconds of this process per call of ``func`` (one call per round, after
    a warm-up).

    The absolute figures (solves per second, times real time) are claims about the cost
    on one core, so they are measured on the process's CPU clock: on the shared 2-core
    machine another job holding the core for a while made the wall clock read 3,851
    solves/s for a loop that costs the same (ratios against an anchor stay on the wall
    clock, interleaved, in ``compare``)."""
    func()
    times = []
    for _ in range(repeat):
        c0 = time.process_time()
        func()
        times.append(time.process_time() - c0)
    return max(statistics.median(times), 1e-9)


def textbook_dls(arm: ArmModel, targets: list, q0: np.ndarray, weights: np.ndarray,
                 position_tol: float, orientation_tol: float, damping: float = 1e-6,
                 max_iter: int = 100, stall_tol: float = 1e-3) -> np.ndarray:
    """The plain damped least-squares loop (Buss 2004, eq. 11) with warm starts."""
    model, data, frame = arm.model, arm.model.createData(), arm.tool_frame_id
    q = q0.copy()
    out = np.empty((len(targets), arm.nq))
    for k, target in enumerate(targets):
        previous = np.inf
        for _ in range(max_iter):
            pin.forwardKinematics(model, data, q)
            hand = pin.updateFramePlacement(model, data, frame)
            error_placement = target.actInv(hand)
            motion = pin.log6(error_placement)
            err = motion.vector
            if (np.linalg.norm(err[:3]) <= 0.1 * position_tol
                    and np.linalg.norm(err[3:]) <= 0.1 * orientation_tol):
                break
            cost = err @ (weights * err)
            if cost > (1.0 - stall_tol) * previous:
                break
            previous = cost
            J = pin.Jlog6(error_placement) @ pin.computeFrameJacobian(model, data, q, frame)
            JtW = J.T * weights
            dq = -np.linalg.solve(JtW @ J + damping * np.eye(arm.nq), JtW @ err)
            q = np.clip(q + dq, arm.lower, arm.upper)
        out[k] = q
    return out


@pytest.fixture(scope="module")
def wave():
    library = GestureLibrary(SkillStore(":memory:"), random_state=0)
    library.add_generated("*WAVE", n=6, random_state=1)
    library.learn("*WAVE")
    return library


def _errors(arm: ArmModel, Q: np.ndarray, targets: list) -> tuple[float, float]:
    pos = ori = 0.0
    for q, target in zip(Q, targets):
        hand = arm.hand_placement(q)
        pos = max(pos, float(np.linalg.norm(target.translation - hand.translation)))
        ori = max(ori, float(np.linalg.norm(pin.log3(hand.rotation.T @ target.rotation))))
    return pos, ori


def test_ik_warm_start_along_a_gesture_vs_textbook_dls(compare, benchmark, wave):
    arm = build_nao_right_arm()
    ik = DampedLeastSquaresIK(arm, position_tol=1e-3, orientation_tol=0.05, random_state=0)
    mean, _ = wave.model("*WAVE").reproduce(N_POINTS)
    targets = [pin.XYZQUATToSE3(p) for p in mean]
    start = ik.solve(targets[0], q_init=REST_POSTURE).q

    def ours():
        return ik.solve_trajectory(mean, q_init=start, cold_start=False)

    def anchor():
        return textbook_dls(arm, targets, start, ik.weights, ik.position_tol,
                            ik.orientation_tol)

    mine, theirs = ours(), anchor()
    assert mine.success_rate == 1.0 and arm.limit_violation(mine.q) == 0.0
    anchor_pos, anchor_ori = _errors(arm, theirs, targets)
    assert anchor_pos <= ik.position_tol and anchor_ori <= ik.orientation_tol
    ratio = compare(ours, anchor, MIN_IK_RATIO, f"IK warm start, {N_POINTS}-point *WAVE")
    t_anchor = benchmark.extra_info["anchor_s"]
    # the absolute figure of the issue (>= 10,000 solves/s, on one core: CPU time) gets
    # the same two retries
    solves = [N_POINTS / median_seconds(ours)]
    while solves[-1] < MIN_SOLVES_PER_S and len(solves) < ATTEMPTS:
        solves.append(N_POINTS / median_seconds(ours))
    benchmark.extra_info.update({"solves_per_s": max(solves), "solves_attempts": solves,
                                 "anchor_solves_per_s": N_POINTS / t_anchor,
                                 "mean_iterations": float(mine.iterations.mean())})
    print(f"ours {max(solves):,.0f} solves/s ({mine.iterations.mean():.2f} iterations/point), "
          f"textbook {N_POINTS / t_anchor:,.0f} solves/s, ratio {ratio:.2f}x")
    assert max(solves) >= MIN_SOLVES_PER_S


@pytest.mark.parametrize("gesture", ["*WAVE", "*KNOCK"])
def test_gmr_to_ik_one_gesture_end_to_end(benchmark, gesture):
    library = GestureLibrary(SkillStore(":memory:"), random_state=0)
    library.add_generated(gesture, n=6, random_state=1)
    library.learn(gesture)
    model = library.model(gesture)
    duration = library.duration(gesture)
    n = int(round(duration * library.rate)) + 1

    def end_to_end():
        mean, cov = model.reproduce(n)
        return library.ik.solve_trajectory(mean, q_init=REST_POSTURE)

    traj = end_to_end()
    assert traj.success_rate >= 0.99 and library.arm.limit_violation(traj.q) == 0.0
    attempts = []
    while not attempts or (attempts[-1] < MIN_REAL_TIME_FACTOR and len(attempts) < ATTEMPTS):
        attempts.append(duration / median_seconds(end_to_end))
    factor = max(attempts)
    t = duration / factor
    benchmark.pedantic(end_to_end, rounds=10, iterations=1)
    benchmark.extra_info.update({"seconds": t, "gesture_s": duration, "n_points": n,
                                 "real_time_factor": factor, "attempts": attempts})
    print(f"\nGMR -> IK {gesture}: {n} points ({duration:.2f} s of gesture) in "
          f"{t * 1e3:.2f} ms = {factor:.0f}x real time, IK success {traj.success_rate:.3f}")
    assert factor >= MIN_REAL_TIME_FACTOR
