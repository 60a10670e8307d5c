"""Stream-driven selection speed: EEG synthesis + detector + policy against simulated time.

The closed loop of the hierarchical-BCI studies streams EEG for every second the simulated
user spends, so its selector must run far faster than real time: the Study I/II trial
(selector + menu + plant) must reach 100x real time on one core. The anchor here is the
simulated time itself: ``ratio = simulated seconds / CPU seconds`` (``process_time`` of
this single-threaded process: "on one core", and unaffected by how many other processes
share the machine's cores) of a
:class:`bcicore.stream.selector.StreamSelector` driven by a synthetic user (the
default detector ``ssvep-cca-lr`` with a 2 s window, the ``evidence`` policy), the user
alternating between the options and rest as in a session.
"""

from __future__ import annotations

import statistics
import time

import numpy as np
import pytest

import bcicore.plugins as plugins
from bcicore.evaluation.selfpaced import nested_calibration
from bcicore.simulate.attention import SyntheticSSVEPStream, attention_session
from bcicore.stream.selector import StreamSelector

FREQS = (13.0, 17.0, 21.0)
SIMULATED = 20.0  # seconds of session per round
ATTEMPTS = 3


@pytest.fixture(scope="module")
def selector():
    stream = SyntheticSSVEPStream(FREQS, snr=0.15, random_state=0)
    session = attention_session(stream, n_per_class=4, random_state=1)

    def make():
        return plugins.create("detector", "ssvep-cca-lr", sfreq=256.0, freqs=FREQS,
                              window=2.0, accumulate=False)

    policy = plugins.create("selection", "evidence").fit(
        *zip(*nested_calibration(make, [session], n_folds=2)))
    X, y = session.epochs(0.0, 5.0)
    return StreamSelector(SyntheticSSVEPStream(FREQS, snr=0.15, random_state=2),
                          make().fit(X, y), policy, FREQS)


def _session_like(sel: StreamSelector, dt: float = 0.1):
    # 4 s on an option, 2 s watching the robot, screen changes after selections
    plan = [0, 0, 0, 0, None, None, 2, 2, 2, 2, None, None, 1, 1, 1, 1, None, None, 0, 0]
    steps = int(round(1.0 / dt))
    for attended in plan:
        for _ in range(steps):
            if sel.step(attended, 3, dt) is not None:
                sel.reset()


def test_stream_selector_runs_far_faster_than_real_time(benchmark, selector):
    benchmark.pedantic(_session_like, args=(selector,), rounds=3, iterations=1)
    attempts = []
    for _ in range(ATTEMPTS):  # a load burst from another process must not fail CI
        rounds = []
        for _ in range(5):
            t0 = time.process_time()
            _session_like(selector)
            rounds.append(time.process_time() - t0)
        ratio = SIMULATED / statistics.median(rounds)
        attempts.append(ratio)
        if ratio >= 100.0:
            break
    benchmark.extra_info.update({"simulated_s": SIMULATED, "ratio": ratio,
                                 "attempts": attempts, "min_ratio": 100.0})
    print(f"\nStreamSelector (synthesis + ssvep-cca-lr + evidence): {ratio:.0f}x real time "
          f"(attempts {', '.join(f'{r:.0f}' for r in attempts)}; need >= 100x)")
    assert ratio >= 100.0, attempts


def test_synthesis_alone_is_a_small_part_of_the_cost(benchmark):
    # the EEG source must not be what limits the loop: 1 s of 8-channel EEG in blocks of
    # one hop costs well under the 4 detector decisions it feeds
    stream = SyntheticSSVEPStream(FREQS, snr=0.15, random_state=3)

    def one_second():
        for _ in range(4):
            stream.read(13.0, 64)

    benchmark(one_second)
    rounds = []
    for _ in range(7):
        t0 = time.process_time()
        for _ in range(20):
            one_second()
        rounds.append((time.process_time() - t0) / 20)
    ratio = 1.0 / statistics.median(rounds)
    print(f"\nSyntheticSSVEPStream: {ratio:.0f}x real time")
    assert ratio >= 500.0
    assert np.isfinite(stream.read(None, 64)).all()
