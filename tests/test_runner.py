"""The online runner on in-memory sources: offline equality, gaps, bad channels, markers,
stalls and clean stops (the LSL versions are in tests/test_lsl_*.py)."""

from __future__ import annotations

import _thread
import logging
import signal
import threading
import warnings

import numpy as np
import pytest
from stream_helpers import feed_in_chunks

from bcicore import plugins
from bcicore.errors import StreamTimeoutError, ValidationError
from bcicore.interface.events import EventBus
from bcicore.interface.menu import HierarchicalMenu
from bcicore.p300 import P300Classifier
from bcicore.p300.online import P300StreamDetector
from bcicore.protocols import Decision
from bcicore.simulate.p300 import p300_session
from bcicore.simulate.ssvep import ssvep_session
from bcicore.stream.quality import REASONS, QualityMonitor
from bcicore.stream.runner import OnlineRunner, run
from bcicore.stream.sources import ArraySource

SF = 256.0
FREQS = (13.0, 17.0, 21.0)
# the longest window of ssvep-tdcca's default pool, in samples
WINDOW_N = int(max(plugins.create("detector", "ssvep-tdcca").get_params()["window"]) * SF)


@pytest.fixture(scope="module")
def session():
    return ssvep_session(n_per_class=2, random_state=3)


def tdcca(**kw):
    return plugins.create("detector", "ssvep-tdcca", sfreq=SF, freqs=FREQS, **kw)


def same(live, offline, rtol=0.0):
    """Live decisions are the offline ones: label and time exactly, scores to ``rtol``."""
    assert len(live) == len(offline)
    for a, b in zip(live, offline, strict=True):
        assert a.decision.label == b.label and a.decision.time == b.time
        np.testing.assert_allclose(a.decision.scores, b.scores, rtol=rtol, atol=0)


def test_live_decisions_equal_offline_decisions(session):
    x = session.data[:, : 30 * 256]
    got = []
    stats = run(ArraySource(x, SF, chunk_size=37), tdcca(), got.append)
    same(got, tdcca().update(x))
    assert stats.n_decisions == stats.n_delivered == len(got) > 100
    assert stats.n_gaps == stats.n_resets == stats.n_bad_samples == 0
    lat = stats.latencies
    assert lat.size == len(got) and np.all(np.isfinite(lat)) and np.all(lat >= 0)
    assert all(np.isclose(g.timestamp, g.decision.time) for g in got)  # start_time 0


def test_rate_or_channel_mismatch_raises_at_connect_naming_both(session):
    x = session.data[:, :2560]
    with pytest.raises(ValidationError, match=r"256 Hz.*250 Hz|250 Hz.*256 Hz"):
        OnlineRunner(ArraySource(x, 250.0), tdcca())
    X, y = session.epochs(0, 5)
    fitted = tdcca().fit(X, y)
    with pytest.raises(ValidationError, match="8 channels.*4 channels"):
        OnlineRunner(ArraySource(x[:4], SF), fitted)
    with pytest.raises(ValidationError, match="at least 7 channels"):
        OnlineRunner(ArraySource(x[:4], SF), tdcca(channels=[0, 6]))


def test_a_gap_resets_the_detector_and_no_window_spans_it(session):
    x = session.data[:, : 30 * 256]
    k = 12 * 256 + 5  # inside a chunk
    ts = np.arange(x.shape[1]) / SF
    ts[k:] += 1.0  # one second of samples lost
    got = []
    stats = run(ArraySource(x, SF, chunk_size=32, timestamps=ts), tdcca(), got.append)
    assert stats.n_gaps == 1 and stats.gaps[0].n_missing == 256
    before = [g for g in got if g.segment == 0]
    after = [g for g in got if g.segment == 1]
    same(before, tdcca().update(x[:, :k]))
    same(after, tdcca().update(x[:, k:]))  # as if the stream started after the gap
    for g in after:
        assert g.timestamp - (WINDOW_N - 1) / SF >= ts[k] - 1e-9
    assert after[0].timestamp - ts[k] == pytest.approx((WINDOW_N - 1) / SF)


def test_backward_jump_and_dropped_chunk_are_gaps(session):
    x = session.data[:, : 12 * 256]
    ts = np.arange(x.shape[1]) / SF
    ts[3000:] -= 2.0  # a device that restarted its clock
    ts[1000:] += 32 / SF  # one chunk of 32 samples dropped
    stats = run(ArraySource(x, SF, chunk_size=16, timestamps=ts), tdcca())
    assert stats.n_gaps == 2
    assert sorted(g.n_missing for g in stats.gaps) == [-512, 32]


def test_small_jitter_is_not_a_gap(session):
    x = session.data[:, : 10 * 256]
    rng = np.random.default_rng(0)
    ts = np.arange(x.shape[1]) / SF + rng.uniform(-0.01, 0.01, x.shape[1] // 32).repeat(32)
    stats = run(ArraySource(x, SF, chunk_size=32, timestamps=ts), tdcca())
    assert stats.n_gaps == 0


@pytest.mark.parametrize("chunk_size", [3, 32])
@pytest.mark.parametrize("fault", ["constant", "flat", "saturated", "nan"])
def test_bad_channel_spans_never_give_decisions(session, fault, chunk_size):
    x = session.data[:, : 30 * 256].copy()
    a, b = 10 * 256, 12 * 256
    x[2, a:b] = {"constant": 0.0, "flat": 1e-9 * np.sin(np.arange(b - a)),
                 "saturated": 1e30, "nan": np.nan}[fault]
    got = []
    stats = run(ArraySource(x, SF, chunk_size=chunk_size), tdcca(on_bad="skip"), got.append)
    assert stats.n_bad_spans == 1 and stats.n_bad_samples > 0.9 * (b - a)
    for g in got:  # no decision from a window that holds a bad sample
        start = g.timestamp - (WINDOW_N - 1) / SF
        assert g.timestamp < a / SF or start >= b / SF - 1e-9
    resumed = [g for g in got if g.timestamp >= b / SF]
    assert resumed and resumed[0].timestamp < (b + WINDOW_N + 64) / SF


def test_a_bad_unused_channel_does_not_stop_decisions(session):
    x = session.data[:, : 20 * 256].copy()
    x[7, 2000:3000] = 0.0  # e.g. a trigger or auxiliary input
    det = tdcca(channels=[0, 1, 2, 3])
    stats = run(ArraySource(x, SF, chunk_size=32), det)
    assert stats.n_bad_samples == 0 and stats.n_decisions > 0


def test_quality_monitor_reports_the_reason_per_channel():
    rng = np.random.default_rng(0)
    x = rng.standard_normal((4, 200)) * 1e-5
    x[1, 50:150] = 3.0
    x[3, 100:200] = 1e-9 * rng.standard_normal(100)
    q = QualityMonitor(4, SF, max_amplitude=1.0)
    flags = q.update(x)
    assert flags.reasons == {1: "saturated", 3: "flat"}
    assert flags.bad[50:150].all() and not flags.bad[:50].any()
    q2 = QualityMonitor(4, SF)
    flags2 = QualityMonitor(4, SF).update(x)
    assert flags2.reasons[1] == "constant"
    # the same stuck stretch fed one sample at a time is found as well
    bad = np.concatenate([q2.update(x[:, i:i + 1]).bad for i in range(200)])
    np.testing.assert_array_equal(bad, flags2.bad)
    with pytest.raises(ValidationError, match="picks"):
        QualityMonitor(4, SF, picks=[5])


def _codes_reference(x, q):
    """Plain-numpy reference of the quality kernel on a whole stream at once: the reason
    code of every sample and the mask with each run's first samples (``onset``)."""
    run_n, flat_n = q._run_n, q._flat_n
    lo, hi = q.rails if q.rails is not None else (-np.inf, np.inf)
    finite = np.isfinite(x)
    codes = np.zeros(x.shape, dtype=np.int8)
    onset = np.zeros(x.shape, dtype=bool)
    for c in range(x.shape[0]):
        run = 0
        for j in range(x.shape[1]):
            same = j > 0 and finite[c, j] and finite[c, j - 1] and x[c, j] == x[c, j - 1]
            run = run + 1 if same else int(finite[c, j])
            start = None
            w = x[c, max(0, j - flat_n + 1):j + 1]
            if not finite[c, j]:
                codes[c, j] = 1
            elif abs(x[c, j]) >= q.max_amplitude or x[c, j] <= lo or x[c, j] >= hi:
                codes[c, j] = 2
            elif run >= run_n:
                codes[c, j], start = 3, j - run + 1
            elif w.size == flat_n and np.isfinite(w).all():
                ptp = np.ptp(w)
                d = np.abs(np.diff(w))
                step = d[d > 0].min() if (d > 0).any() else np.inf
                moves = int((d > 0).sum())
                if ptp < q.flat or (q.flat_steps > 0 and ptp <= q.flat_steps * step
                                    and 4 * moves >= flat_n - 1):
                    codes[c, j], start = 4, j - flat_n + 1
                elif (w == w.max()).sum() + (w == w.min()).sum() >= q.clip_fraction * flat_n \
                        and min((w == w.max()).sum(), (w == w.min()).sum()) \
                        >= 0.25 * q.clip_fraction * flat_n:
                    codes[c, j], start = 5, j - flat_n + 1
            onset[c, j] = codes[c, j] > 0
            if start is not None and not (j > 0 and codes[c, j - 1] >= 3):
                onset[c, max(start, 0):j] = True  # a run recognised now: from its start
    return codes, onset


@pytest.mark.parametrize("seed", range(6))
def test_quality_kernel_matches_its_numpy_reference(seed):
    rng = np.random.default_rng(seed)
    x = rng.standard_normal((3, 600)) * 1e-5
    step = 2.2e-8
    for _ in range(6):  # stuck, flat, near-flat, clipped, saturated and non-finite stretches
        c, a = rng.integers(3), rng.integers(0, 560)
        b = a + rng.integers(1, 80)
        fills = [0.0, 2.5, 1e-9 * rng.standard_normal(b - a), np.nan, 5e6, -np.inf,
                 0.1 + step * rng.integers(-1, 2, b - a),
                 0.4 * np.sign(rng.standard_normal(b - a)),
                 np.clip(rng.standard_normal(b - a), -0.3, 0.3)]
        x[c, a:b] = fills[rng.integers(len(fills))]
    q = QualityMonitor(3, SF, max_amplitude=1e6, rails=(-4.0, 4.0))
    codes, onset = _codes_reference(x, q)
    assert {1, 2, 3, 4, 5} & set(np.unique(codes).tolist())  # the stretches were seen
    bounds = np.unique(np.concatenate([[0, 600], rng.integers(0, 600, 40)]))
    bad, got_onset = [], np.zeros(600, dtype=bool)
    for a, b in zip(bounds[:-1], bounds[1:]):
        flags = q.update(x[:, a:b])
        bad.append(flags.bad)
        got_onset[a:b] = flags.onset_bad
        got_onset[max(0, a - flags.back):a] |= flags.back > 0
    np.testing.assert_array_equal(np.concatenate(bad), codes.any(axis=0))
    np.testing.assert_array_equal(got_onset, onset.any(axis=0))
    for k, reason in enumerate(REASONS, start=1):
        assert q.counts[reason] == int((codes == k).any(axis=0).sum())


def test_p300_through_the_runner_equals_offline_and_unknown_codes_are_ignored(caplog):
    train = p300_session(n_characters=4, sfreq=SF, random_state=1)
    test = p300_session(n_characters=3, sfreq=SF, random_state=2)
    X, y = train.epochs()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        clf = P300Classifier(SF).fit(X, y)
    offline = feed_in_chunks(P300StreamDetector(clf, test.grid, SF, n_repetitions=5),
                             test.data, list(zip(test.onsets.tolist(), test.codes.tolist())))
    assert len(offline) == 3
    # the live stream also carries cue markers the speller does not know
    samples = np.concatenate([test.onsets, [100, 900]])
    codes = [*test.codes.tolist(), 99, "trial-start"]
    src = ArraySource(test.data, SF, chunk_size=20)
    det = P300StreamDetector(clf, test.grid, SF, n_repetitions=5)
    got = []
    with caplog.at_level(logging.WARNING):
        stats = run(src, det, got.append, markers=src.marker_source(samples, codes))
    # epochs are scored in batches of different sizes live and offline: BLAS sums in
    # another order, so scores agree to rounding (1e-15) and labels exactly
    same(got, offline, rtol=1e-9)
    assert stats.n_markers == len(codes) and det.n_ignored_events == 2
    assert "not a stimulus code" in caplog.text


class _Flaky:
    """A source that goes silent once and comes back after two reconnect attempts."""

    def __init__(self, x):
        self.inner = ArraySource(x, SF, chunk_size=32)
        self.sfreq, self.ch_names = self.inner.sfreq, self.inner.ch_names
        self.reads = 0
        self.attempts = 0
        self.offset = 0.0

    @property
    def ended(self):
        return self.inner.ended

    def read(self, timeout=None):
        self.reads += 1
        if self.reads == 40:
            raise StreamTimeoutError("stream 'flaky' sent nothing for 2.0 s")
        chunk, ts = self.inner.read(timeout)
        return chunk, ts + self.offset

    def reconnect(self, timeout=0.5):
        self.attempts += 1
        if self.attempts < 3:
            return False
        self.offset = 3.0  # the stream comes back after a pause
        return True

    def close(self):
        self.inner.close()


def test_a_stalled_source_is_reconnected_and_the_pause_is_a_gap(session):
    src = _Flaky(session.data[:, : 20 * 256])
    stats = run(src, tdcca())
    assert stats.n_stalls == 1 and stats.n_reconnects == 1 and src.attempts == 3
    assert stats.n_gaps == 1 and stats.n_decisions > 0
    with pytest.raises(StreamTimeoutError, match="flaky"):
        run(_Flaky(session.data[:, : 20 * 256]), tdcca(), reconnect=False)


def test_stop_from_another_thread_and_ctrl_c_end_the_run_cleanly(session):
    x = session.data[:, : 60 * 256]
    runner = OnlineRunner(ArraySource(x, SF, chunk_size=32, realtime=True), tdcca())
    runner.start()
    threading.Timer(0.3, runner.stop).start()
    stats = runner.join(timeout=10)
    assert not runner._thread.is_alive() and not stats.interrupted
    runner.close()
    # a real KeyboardInterrupt in the main thread, as Ctrl-C raises it (with Python's
    # handler, which a shell's background job does not get: SIGINT is ignored there)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with OnlineRunner(ArraySource(x, SF, chunk_size=32, realtime=True), tdcca()) as r2:
            threading.Timer(0.3, _thread.interrupt_main).start()
            stats = r2.run(duration=20)
    finally:
        signal.signal(signal.SIGINT, previous)
    assert stats.interrupted and stats.wall_time < 20


def test_decisions_reach_a_menu_through_the_event_bus(session):
    x = session.data
    menu = HierarchicalMenu(n_options=3)
    option_of = {f: i for i, f in enumerate(FREQS)}
    received, commands = [], []

    def select(event):
        received.append(event.payload)
        d = event.payload.decision
        if d.confident and d.label is not None and option_of[d.label] < len(menu.options):
            commands.extend(menu.select(option_of[d.label]))

    with EventBus() as bus:
        bus.subscribe("bci.decision", select, policy="sync")
        stats = run(ArraySource(x, SF, chunk_size=32), tdcca(), bus=bus)
        assert not bus.closed  # a bus the caller gave is the caller's
    assert len(received) == stats.n_decisions > 0
    # the payload is a Decision, so any "bci.decision" subscriber (the live page) takes it
    assert all(isinstance(r, Decision) for r in received)
    assert [r.decision.time for r in received] == sorted(r.decision.time for r in received)
    assert any(c.name == "walk" for c in commands)  # Train -> New started a walk
