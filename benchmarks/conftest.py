"""Benchmark helpers: time our code and its anchor in the same run, compare medians.

The machine is shared and noisy, so only ratios measured in one run are asserted, never
absolute times, and BLAS is pinned to one thread for both sides.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

import pytest
from threadpoolctl import threadpool_limits


@pytest.fixture(autouse=True)
def _one_blas_thread():
    with threadpool_limits(limits=1):
        yield


def median_time(func: Callable[[], object], repeat: int = 15, number: int | None = None):
    """Median seconds per call of ``func`` over ``repeat`` rounds of ``number`` calls."""
    func()  # warm-up (numba compilation, caches)
    if number is None:  # aim at rounds of about 20 ms
        t0 = time.perf_counter()
        func()
        one = max(time.perf_counter() - t0, 1e-7)
        number = max(1, min(10_000, int(0.02 / one)))
    rounds = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            func()
        rounds.append((time.perf_counter() - t0) / number)
    return statistics.median(rounds)


@pytest.fixture
def compare(benchmark):
    """``compare(ours, anchor, min_ratio, label)`` -> ratio anchor/ours (asserted).

    ``ours`` runs under pytest-benchmark (its table shows our timing); the anchor and a
    second measurement of ours are interleaved with :func:`median_time` so the ratio comes
    from one run under the same load.
    """

    def _compare(ours, anchor, min_ratio: float, label: str = "") -> float:
        benchmark(ours)
        t_anchor_1 = median_time(anchor)
        t_ours = median_time(ours)
        t_anchor_2 = median_time(anchor)
        t_anchor = min(t_anchor_1, t_anchor_2)
        ratio = t_anchor / t_ours
        benchmark.extra_info.update(
            {"ours_s": t_ours, "anchor_s": t_anchor, "ratio": ratio, "min_ratio": min_ratio}
        )
        print(f"\n{label}: ours {t_ours * 1e6:.2f} us, anchor {t_anchor * 1e6:.2f} us, "
              f"ratio {ratio:.1f}x (need >= {min_ratio}x)")
        assert ratio >= min_ratio, (
            f"{label}: ours {t_ours:.3g} s vs anchor {t_anchor:.3g} s = {ratio:.2f}x, "
            f"need >= {min_ratio}x"
        )
        return ratio

    return _compare
