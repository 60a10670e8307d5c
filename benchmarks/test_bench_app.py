"""The live page in headless Chromium: frame timing over 10 s, decision -> page latency.

Not a speed ratio against an anchor (nothing else draws these stimuli): the figures are
the browser's own frame intervals, relative to the refresh period it runs at, and the
delay from :meth:`AppServer.on_decision` (called on another thread, as an online runner
does) to the page's first frame that shows the change, over many injections. The issue's
bound is asserted on that p99: below 50 ms on loopback. A failing p99 is measured again up
to twice (a load burst from another process on the shared machine must not fail CI).
Dropped and doubled frames are counted and reported (headless Chromium renders on a
timer, not a display's vsync, so a busy machine can miss one); the frame log must equal
the stimuli sequence frame for frame whatever happens.
"""

from __future__ import annotations

import pytest

pytest.importorskip("aiohttp", reason="the page server needs the app extra (aiohttp)")

from bcicore.app.browser import Browser, find_chromium  # noqa: E402
from bcicore.app.measure import (  # noqa: E402
    measure_latency,
    measure_marker_clock,
    measure_ssvep,
)

pytestmark = pytest.mark.skipif(find_chromium() is None,
                                reason="needs Chromium: apt-get install -y chromium")

LATENCY_BOUND_MS = 50.0
#: The markers' stated clock error (half the best recent round trip): its median over 48
#: flashes and its 90th percentile, in ms. Loopback round trips are about 1 ms; a busy
#: machine delays some (a 12 ms best round trip was seen once at load 5).
CLOCK_ERROR_P50_MS, CLOCK_ERROR_P90_MS = 2.0, 5.0
#: Measurements of a failing p99 (as benchmarks/conftest.py ATTEMPTS).
ATTEMPTS = 3


@pytest.fixture(scope="module")
def browser():
    with Browser() as b:
        yield b


def test_frame_interval_jitter_over_a_10_s_run(benchmark, browser):
    result = benchmark.pedantic(measure_ssvep, args=(browser,), kwargs={"duration": 10.0},
                                rounds=1, iterations=1)
    period = 1000.0 / result["refresh_rate_hz"]
    benchmark.extra_info.update(result)
    benchmark.extra_info["jitter_p99_over_period"] = result["jitter_ms_p99"] / period
    print(f"\n{result['frames']} frames in 10 s at {result['refresh_rate_hz']:g} Hz "
          f"(measured {result['refresh_measured_hz']:.3f}): interval p50 "
          f"{result['interval_ms_p50']:.3f} ms, p99 {result['interval_ms_p99']:.3f} ms, "
          f"jitter p50 {result['jitter_ms_p50']:.3f} ms, p99 {result['jitter_ms_p99']:.3f} ms; "
          f"dropped {result['dropped']}, doubled {result['doubled']}")
    assert result["mismatched_luminance"] == 0 and result["mismatched_levels"] == 0
    assert result["contiguous"]
    # every frame is accounted for: drawn, or counted as dropped
    assert result["frames"] + result["dropped"] >= 0.9 * 10.0 * result["refresh_rate_hz"]


def test_decision_to_page_update_p99_below_50_ms(benchmark, browser):
    attempts = []
    for _ in range(ATTEMPTS):
        result = measure_latency(browser, n_decisions=300, period=0.03)
        attempts.append(result["painted_ms_p99"])
        if result["painted_ms_p99"] < LATENCY_BOUND_MS:
            break
    benchmark.pedantic(lambda: None, rounds=1, iterations=1)
    benchmark.extra_info.update({**result, "attempts_painted_ms_p99": attempts,
                                 "p99_over_bound": result["painted_ms_p99"] / LATENCY_BOUND_MS})
    print(f"\n{result['updates']} of {result['decisions']} decisions: DOM update p50 "
          f"{result['applied_ms_p50']:.2f} ms, p99 {result['applied_ms_p99']:.2f} ms; "
          f"painted p50 {result['painted_ms_p50']:.2f} ms, p99 "
          f"{result['painted_ms_p99']:.2f} ms (attempts {attempts})")
    assert result["updates"] == result["decisions"]
    assert result["painted_ms_p99"] < LATENCY_BOUND_MS, attempts


def test_marker_clock_error_over_48_flashes(benchmark, browser):
    """The claim the browser test leaves here: each flash marker is within a few ms of
    its frame's time on the LSL clock (the browser test checks that the stated errors are
    honest bounds; this one how small they are, as statistics over 48 flashes)."""
    attempts = []
    for _ in range(ATTEMPTS):
        result = measure_marker_clock(browser, n_flashes=48)
        attempts.append((result.get("clock_error_ms_p50"), result.get("clock_error_ms_p90")))
        if result["flashes"] == 48 and result["clock_error_ms_p50"] < CLOCK_ERROR_P50_MS \
                and result["clock_error_ms_p90"] < CLOCK_ERROR_P90_MS:
            break
    benchmark.pedantic(lambda: None, rounds=1, iterations=1)
    benchmark.extra_info.update({**result, "attempts_p50_p90_ms": attempts})
    print(f"\n{result['flashes']} flashes: stated clock error p50 "
          f"{result.get('clock_error_ms_p50')} ms, p90 {result.get('clock_error_ms_p90')} ms, "
          f"max {result.get('clock_error_ms_max')} ms (attempts {attempts})")
    assert result["flashes"] == 48
    assert result["clock_error_ms_p50"] < CLOCK_ERROR_P50_MS, attempts
    assert result["clock_error_ms_p90"] < CLOCK_ERROR_P90_MS, attempts
