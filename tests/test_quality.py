"""Signal quality as one mechanism: every registered detector fed directly, at any chunk
size, never decides confidently from dead, stuck, clipped or non-finite input; the
runner flags a stream off its declared rate before any decision; NaN and backward time
stamps are gaps; degenerate input gives clear errors, never a raw numpy one.

The counts of the deterministic sweep are written to ``docs/results/quality.json``
(``BCICORE_TEST_RESULTS=docs/results``) and rendered in ``docs/online.md``.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bcicore import plugins
from bcicore.errors import ValidationError
from bcicore.p300.online import DECISIVE, P300StreamDetector
from bcicore.protocols import StreamEvent
from bcicore.simulate.p300 import p300_session
from bcicore.simulate.ssvep import ssvep_eeg, ssvep_session
from bcicore.stream.base import check_chunk
from bcicore.stream.quality import QualityMonitor
from bcicore.stream.runner import OnlineRunner, RateCheck, run
from bcicore.stream.sources import ArraySource

SF = 256.0
FREQS = (13.0, 17.0, 21.0)
STEP = 2.2e-8  # one ADC step of an ADS1299 at gain 24 (4.5 V / 24 / 2**23), in volts
PROPS = settings(max_examples=40, deadline=None, database=None,
                 suppress_health_check=list(HealthCheck))
pytestmark = pytest.mark.filterwarnings("ignore::RuntimeWarning")


def _quiet(fn):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fn()


_EPOCHS = ssvep_session(n_per_class=2, random_state=0).epochs(0, 5)
_P300 = p300_session(n_characters=3, n_repetitions=3, sfreq=SF, random_state=0)
_CLF = _quiet(lambda: plugins.create("classifier", "p300-seed", sfreq=SF, cv=3)
              .fit(*_P300.epochs()))


def _make(name: str):
    """A fitted instance of every registered detector, non-finite samples skipped."""
    if name == "p300-stream":
        return P300StreamDetector(_CLF, _P300.grid, SF, on_bad="skip")
    kw = {"detector_params": {"on_bad": "skip"}} if name == "ssvep-rest" else \
        {"on_bad": "skip", **({"Cs": (1.0,)} if name == "ssvep-cca-lr" else {})}
    det = plugins.create("detector", name, sfreq=SF, freqs=FREQS, **kw)
    return _quiet(lambda: det.fit(*_EPOCHS))


DETECTORS = {name: _make(name) for name in plugins.available("detector")}


def _dead(kind: str, n: int, seed: int = 0) -> np.ndarray:
    """8 channels of ``n`` samples of input no decision may come from."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / SF
    if kind == "zero":  # an unplugged amplifier
        return np.zeros((8, n))
    if kind == "dc":  # a DC level per channel, as a shorted input with offset
        return np.repeat(rng.uniform(-0.2, 0.2, (8, 1)), n, axis=1)
    if kind == "near-flat":  # a DC level plus +-1 ADC step
        return 0.1 + STEP * rng.integers(-1, 2, (8, n))
    if kind == "saturated":  # +-0.4 V: an amplifier at its rails
        return 0.4 * np.sign(rng.standard_normal((8, n)))
    if kind == "saturated-17hz":  # a square wave between the rails at a target frequency
        return np.repeat(0.4 * np.sign(np.sin(2 * np.pi * 17.0 * t))[None], 8, axis=0)
    if kind == "clipped-eeg":  # EEG amplified into the rails
        return np.clip(ssvep_eeg(17.0, n / SF, SF, 8, snr=0.8, random_state=seed) * 1e5,
                       -0.4, 0.4)
    if kind == "stuck":  # every channel holding a value of its own
        return np.repeat(rng.standard_normal((8, 1)) * 1e-5, n, axis=1)
    if kind == "nan":
        return np.full((8, n), np.nan)
    if kind == "inf":
        return np.where(rng.random((8, n)) < 0.5, np.inf, -np.inf)
    raise AssertionError(kind)


KINDS = ("zero", "dc", "near-flat", "saturated", "saturated-17hz", "clipped-eeg", "stuck",
         "nan", "inf")


def _feed(det, x: np.ndarray, chunk: int, events=()) -> list:
    """Decisions of ``det`` fed ``x`` in chunks (markers with the chunk of their sample)."""
    det.reset()
    events = sorted(events)
    out = []
    for i in range(0, x.shape[1], chunk):
        ev = [StreamEvent(s, c) for s, c in events if i <= s < i + chunk]
        out += det.update(x[:, i:i + chunk], ev or None)
    return out


def _flashes(n: int) -> list[tuple[int, int]]:
    """The P300 session's flash schedule, repeated to cover ``n`` samples."""
    period = _P300.data.shape[1]
    pairs = list(zip(_P300.onsets.tolist(), _P300.codes.tolist()))
    return [(o + k * period, c) for k in range(n // period + 1) for o, c in pairs
            if o + k * period < n]


def _input(name: str, kind: str, seconds: float, seed: int = 0):
    n = int(seconds * SF)
    x = _dead(kind, n, seed)
    return x, (_flashes(n) if name == "p300-stream" else ())


def _confident(decisions) -> int:
    return sum(1 for d in decisions if d.confident and d.label is not None)


CHUNKS = (1, 3, 4, 7, 32, 101)


@pytest.mark.parametrize("kind", KINDS)
def test_dead_input_never_gives_a_confident_decision(kind, record_result):
    """Every registered detector, called directly, at chunk sizes 1 to 101."""
    counts = {}
    for name, det in DETECTORS.items():
        seconds = 20.0 if name == "p300-stream" else 6.0
        x, events = _input(name, kind, seconds)
        n_dec = n_conf = 0
        for chunk in CHUNKS:
            out = _feed(det, x, chunk, events)
            n_dec += len(out)
            n_conf += _confident(out)
        counts[name] = {"decisions": n_dec, "confident": n_conf}
    record_result("quality.json", f"dead_{kind}", {"chunks": list(CHUNKS), **counts})
    assert all(c["confident"] == 0 for c in counts.values()), counts
    # the SSVEP detectors still emit (unconfident, label None) decisions at every hop
    assert all(counts[n]["decisions"] > 0 for n in counts if n.startswith("ssvep"))


def test_good_input_still_gives_confident_decisions(record_result):
    """The same sweep on good EEG: the quality check leaves real decisions alone."""
    x = ssvep_eeg(17.0, 8.0, SF, 8, snr=0.8, random_state=5)
    counts = {}
    for name, det in DETECTORS.items():
        if name == "p300-stream":
            out = _feed(det, _P300.data, 32, zip(_P300.onsets.tolist(),
                                                 _P300.codes.tolist()))
        else:
            out = _feed(det, x, 32)
        counts[name] = {"decisions": len(out), "confident": _confident(out)}
    record_result("quality.json", "good_input_chunk32", counts)
    assert all(c["confident"] > 0 for c in counts.values()), counts


@PROPS
@given(name=st.sampled_from(sorted(DETECTORS)), kind=st.sampled_from(KINDS),
       chunk=st.integers(1, 64), seed=st.integers(0, 3))
def test_dead_input_at_any_chunk_size(name, kind, chunk, seed):
    x, events = _input(name, kind, 20.0 if name == "p300-stream" else 6.0, seed)
    assert _confident(_feed(DETECTORS[name], x, chunk, events)) == 0


# windows a decision reads (the longest window plus the largest delay), in samples
_SPAN = {"ssvep-welch": 256 + 7 * 128, "ssvep-tdcca": 768 + 3, "ssvep-cca-lr": 768 + 3,
         "ssvep-rest": 768 + 3}
STRETCH = ("zero", "near-flat", "saturated", "saturated-17hz", "stuck", "nan")


@PROPS
@given(name=st.sampled_from(sorted(_SPAN)), kind=st.sampled_from(STRETCH),
       start=st.integers(1200, 1800), length=st.integers(40, 500), chunk=st.integers(1, 80))
def test_a_dead_stretch_in_good_eeg_is_found_whatever_the_chunks(name, kind, start,
                                                                 length, chunk):
    """No confident decision from a window holding a sample of the stretch, once the
    stretch can be recognised (a run is known at its lookahead-th sample)."""
    x = ssvep_eeg(17.0, 14.0, SF, 8, snr=0.8, random_state=1)
    a, b = start, start + length
    x[3, a:b] = _dead(kind, length)[3]
    lag = QualityMonitor(8, SF).lookahead if kind != "nan" else 0
    out = _feed(DETECTORS[name], x, chunk)
    for d in out:
        i = int(round(d.time * SF))
        if i >= a + lag and i - _SPAN[name] + 1 < b:
            assert not (d.confident and d.label is not None), (i, d)
    assert any(d.confident for d in out if d.time * SF > b + _SPAN[name])


@PROPS
@given(kind=st.sampled_from(["zero", "near-flat", "stuck", "nan"]),
       start=st.integers(300, 3000), length=st.integers(32, 600), chunk=st.integers(1, 40))
def test_p300_never_scores_an_epoch_touching_a_dead_stretch(kind, start, length, chunk):
    """Exactly as if the flashes whose epoch touches a flagged sample had never happened,
    whatever the chunks: an epoch is scored once a run starting in it is recognised.
    (A stretch of at least one window, 32 samples: a shorter flat piece is not dead.)"""
    x = _P300.data * 1e-6
    a, b = start, start + length
    bad = x.copy()
    bad[3, a:b] = _dead(kind, length)[3]
    events = list(zip(_P300.onsets.tolist(), _P300.codes.tolist()))
    det = P300StreamDetector(_CLF, _P300.grid, SF, on_bad="skip")
    n_times = det.n_times
    # what the check flags on the whole stream: the stretch from its first sample, and
    # windows mostly made of it around its ends (a clipped-looking overhang, < 32 samples)
    flagged = QualityMonitor(x.shape[0], SF).update(bad).onset_bad
    assert flagged[a:b].all()
    assert not flagged[:a - 32].any() and not flagged[b + 32:].any()
    clean = [(o, c) for o, c in events if not flagged[o:o + n_times].any()]
    ref = P300StreamDetector(_CLF, _P300.grid, SF, on_bad="skip")
    live = _feed(det, bad, chunk, events)
    expected = _feed(ref, x, chunk, clean)
    assert det.n_bad_epochs == len(events) - len(clean)
    assert [d.label for d in live] == [d.label for d in expected]
    assert [d.time for d in live] == [d.time for d in expected]


def test_a_stuck_channel_cut_into_tiny_chunks_is_found():
    """check_chunk with the detector's monitor follows a run across chunks."""
    x = np.vstack([np.random.default_rng(0).standard_normal(64), np.full(64, 0.25)])
    alone = [check_chunk(x[:, i:i + 4], 2, "raise")[1] for i in range(0, 64, 4)]
    assert all(m is None for m in alone)  # 4 samples judged alone: nothing to see
    q = QualityMonitor(2, SF)
    masks = [check_chunk(x[:, i:i + 4], 2, "raise", q)[1] for i in range(0, 64, 4)]
    flagged = np.concatenate([np.zeros(4, bool) if m is None else m for m in masks])
    assert not flagged[:4].any() and flagged[4:].all()  # known at its 8th repeat


def test_near_flat_is_judged_in_adc_steps_in_any_unit():
    rng = np.random.default_rng(0)
    for unit in (1.0, 1e6):  # volts and microvolts
        x = (0.1 + STEP * rng.integers(-1, 2, (1, 256))) * unit
        assert QualityMonitor(1, SF).update(x).bad[31:].all()
        eeg = ssvep_eeg(13.0, 1.0, SF, 1, random_state=0) * unit
        quantised = np.round(eeg / (STEP * unit)) * STEP * unit  # real EEG in ADC steps
        assert not QualityMonitor(1, SF).update(quantised).any


def test_input_range_is_configurable_and_reaches_the_runner():
    x = np.clip(ssvep_eeg(17.0, 8.0, SF, 8, random_state=2) * 3e4, -0.4, 0.4)
    det = plugins.create("detector", "ssvep-tdcca", sfreq=SF, freqs=FREQS,
                         quality={"max_amplitude": 0.4})
    assert _confident(_feed(det, x, 16)) == 0
    runner = OnlineRunner(ArraySource(x, SF), det)
    assert runner.quality.max_amplitude == 0.4
    runner.close()
    bad = plugins.create("detector", "ssvep-welch", sfreq=SF, freqs=FREQS,
                         quality={"max_amplitud": 0.4})
    with pytest.raises(ValidationError, match="quality"):
        bad.update(x[:, :10])


def test_p300_posterior_that_is_not_decisive_is_never_confident():
    det = P300StreamDetector(_CLF, _P300.grid, SF)  # threshold None
    for code in range(1, _P300.grid.n_codes + 1):
        det.decoder.update(code, 0.0)  # no evidence: the uniform 1/16 posterior
    d = det._decide(0)
    np.testing.assert_allclose(d.scores, 1 / 16)
    assert not d.confident
    low = P300StreamDetector(_CLF, _P300.grid, SF, threshold=0.05)
    for code in range(1, _P300.grid.n_codes + 1):
        low.decoder.update(code, 0.0)
    assert not low._decide(0).confident  # a threshold below 1/16 does not make it so
    assert 0 < DECISIVE < 1


# ---- degenerate input: clear errors, never a raw numpy one --------------------------

@pytest.mark.parametrize("name", ["ssvep-welch", "ssvep-tdcca", "ssvep-cca-lr",
                                  "ssvep-rest"])
@pytest.mark.parametrize("fill", [0.0, 0.2, 32767.0, -32768.0])
def test_dc_flat_or_rail_stuck_short_chunks_give_no_decision(name, fill):
    det = DETECTORS[name]
    x = np.full((8, 6 * 256), fill)
    for chunk in (2, 5):
        out = _feed(det, x, chunk)
        assert out and _confident(out) == 0
    ints = np.full((8, 6 * 256), int(fill), dtype=np.int16)
    assert _confident(_feed(det, ints, 7)) == 0


@pytest.mark.parametrize("name", ["ssvep-welch", "ssvep-tdcca", "ssvep-cca-lr",
                                  "ssvep-rest"])
def test_fit_and_predict_refuse_dead_epochs(name):
    X, y = _EPOCHS
    det = DETECTORS[name]
    nan = X.copy()
    nan[1, 2, 100] = np.nan
    with pytest.raises(ValidationError, match="finite"):
        det.predict(nan)
    flat = np.zeros_like(X[:2])
    assert np.all(det.predict(flat) == 0.0)  # no decision from a dead epoch
    fresh = _make(name)
    for bad in (np.zeros_like(X), np.full_like(X, 0.3), X * 1e35):
        with pytest.raises(ValidationError, match="X|epoch"):
            _quiet(lambda bad=bad: fresh.fit(bad, y))


# ---- the runner: effective rate, NaN and backward time stamps -----------------------

def _runner_events(x, stamps, detector, **kw):
    """Order of events (quality events and decisions) the runner gives."""
    seen: list = []
    stats = run(ArraySource(x, SF, chunk_size=kw.pop("chunk", 32), timestamps=stamps),
                detector, lambda d: seen.append(("decision", d)),
                on_quality=lambda topic, p: seen.append((topic, p)), **kw)
    return stats, seen


@pytest.mark.parametrize("true_rate", [250.0, 128.0, 251.0, 261.2, 512.0])
def test_a_stream_off_its_declared_rate_is_flagged_before_any_decision(true_rate,
                                                                       record_result):
    x = ssvep_eeg(17.0, 12.0, SF, 8, snr=0.8, random_state=0)
    stamps = 1000.0 + np.arange(x.shape[1]) / true_rate
    det = plugins.create("detector", "ssvep-tdcca", sfreq=SF, freqs=FREQS)
    stats, seen = _runner_events(x, stamps, det)
    rates = [p for topic, p in seen if topic == "bci.rate"]
    assert rates and isinstance(rates[0], RateCheck) and not rates[0].ok
    assert abs(rates[0].measured - true_rate) < 1e-6 * true_rate
    assert stats.n_decisions == 0 and stats.n_withheld > 0
    assert seen[0][0] == "bci.rate"
    record_result("quality.json", f"rate_{true_rate:g}_declared_256", {
        "measured": rates[0].measured, "decisions": stats.n_decisions,
        "withheld": stats.n_withheld, "flagged_at": rates[0].time - 1000.0})


@PROPS
@given(off=st.one_of(st.floats(0.02, 0.6), st.floats(-0.6, -0.02)),
       chunk=st.integers(1, 64), jitter=st.floats(0.0, 0.004))
def test_rate_off_by_two_percent_or_more_never_delivers(off, chunk, jitter):
    x = ssvep_eeg(17.0, 6.0, SF, 8, snr=0.8, random_state=0)
    rng = np.random.default_rng(0)
    n = x.shape[1]
    stamps = np.arange(n) / (SF * (1 + off))
    stamps += np.repeat(rng.uniform(-jitter, jitter, n // chunk + 1), chunk)[:n]
    stamps = np.maximum.accumulate(stamps)  # jitter, but the clock never goes back
    det = plugins.create("detector", "ssvep-tdcca", sfreq=SF, freqs=FREQS, window=2.0)
    stats, seen = _runner_events(x, stamps, det, chunk=chunk)
    assert stats.n_decisions == 0
    assert any(t == "bci.rate" and not p.ok for t, p in seen)


@pytest.mark.parametrize("seed", range(6))
def test_jittery_stamps_at_the_declared_rate_are_never_flagged_off(seed):
    # stamps taken per chunk by a thread that runs late by up to 60 ms (a loaded machine,
    # a board stamping what it emits): the rate is right, only its first estimate is noisy
    x = ssvep_eeg(17.0, 12.0, SF, 8, snr=0.8, random_state=0)
    n, chunk = x.shape[1], 8
    lag = np.random.default_rng(seed).uniform(0.0, 0.06, n // chunk + 1)
    stamps = 1000.0 + np.arange(n) / SF + np.repeat(lag, chunk)[:n]
    det = plugins.create("detector", "ssvep-tdcca", sfreq=SF, freqs=FREQS, window=2.0)
    stats, seen = _runner_events(x, stamps, det, chunk=chunk)
    assert stats.n_rate_flags == 0 and stats.n_decisions > 0
    assert [p.ok for t, p in seen if t == "bci.rate"] == [True]


def test_a_rate_within_tolerance_delivers_and_raise_refuses():
    x = ssvep_eeg(17.0, 10.0, SF, 8, snr=0.8, random_state=0)
    det = plugins.create("detector", "ssvep-tdcca", sfreq=SF, freqs=FREQS)
    close = np.arange(x.shape[1]) / (SF * 1.005)
    stats, seen = _runner_events(x, close, det)
    assert stats.n_decisions > 0 and stats.n_rate_flags == 0
    assert [p.ok for t, p in seen if t == "bci.rate"] == [True]
    with pytest.raises(ValidationError, match="Hz measured"):
        run(ArraySource(x, SF, timestamps=np.arange(x.shape[1]) / 250.0), det,
            on_rate="raise")


def test_a_nan_time_stamp_does_not_hide_a_gap():
    x = ssvep_eeg(17.0, 10.0, SF, 8, random_state=0)
    stamps = np.arange(x.shape[1]) / SF
    stamps[1279] = np.nan  # the last stamp of a 32-sample chunk
    stamps[1280:] += 100.0  # then 100 s missing
    det = plugins.create("detector", "ssvep-tdcca", sfreq=SF, freqs=FREQS, window=2.0)
    seen: list = []
    with OnlineRunner(ArraySource(x, SF), det, lambda d: seen.append(("decision", d)),
                      on_quality=lambda topic, p: seen.append((topic, p))) as runner:
        for i in range(0, x.shape[1], 32):  # what a source with a broken clock sends
            runner.process(x[:, i:i + 32], stamps[i:i + 32])
        stats = runner.stats
    gaps = [p for t, p in seen if t == "bci.gap"]
    assert stats.n_gaps == 1 and stats.n_bad_stamps == 1
    assert gaps[0].start == stamps[1278] and gaps[0].end == stamps[1280]
    after = [d for t, d in seen if t == "decision" and d.timestamp > 100.0]
    assert after and min(d.timestamp for d in after) >= stamps[1280] + 2.0 - 1 / SF


def test_a_clock_going_back_is_a_gap_small_jitter_is_not():
    x = ssvep_eeg(17.0, 8.0, SF, 8, random_state=0)
    falling = np.arange(x.shape[1]) / SF
    falling[1000:1100] = falling[999] - np.arange(1, 101) * 1e-3  # slowly backward
    det = plugins.create("detector", "ssvep-tdcca", sfreq=SF, freqs=FREQS)
    stats, _ = _runner_events(x, falling, det, rate_min_span=0.5)
    assert stats.n_gaps >= 1
    back = np.arange(x.shape[1]) / SF
    back[2000:] -= 0.2  # one step back beyond the jitter
    assert _runner_events(x, back, det)[0].n_gaps == 1


@pytest.mark.data
def test_real_recordings_are_never_flagged(ssvep_exo_path, p300_unicorn_path,
                                           p300_bci2000_path, record_result):
    """Every sample of every real recording passes the default check (ssvep-exo in
    volts, p300-unicorn and p300-bci2000 in microvolts)."""
    from bcicore.io.datasets import (
        exo_sessions,
        exo_subjects,
        load_bci2000,
        load_p300_unicorn,
        load_ssvep_exo,
    )

    recordings = []
    for s in exo_subjects():
        for k in exo_sessions(s):  # subject 8 session 1 included
            raw = load_ssvep_exo(s, session=k).raw
            recordings.append((f"ssvep-exo {s}/{k}", raw.get_data(), raw.info["sfreq"]))
    for s in (1, 2, 3):
        p = load_p300_unicorn(s)
        recordings.append((f"p300-unicorn S{s}", p.data, p.sfreq))
    for r in ("eeg3_1", "eeg3_2"):
        p = load_bci2000(r)
        recordings.append((f"p300-bci2000 {r}", p.data, p.sfreq))
    flagged, samples, absmax = {}, 0, {}
    for name, data, sfreq in recordings:
        q = QualityMonitor(data.shape[0], sfreq)
        flags = q.update(data)
        flagged[name] = int(flags.onset_bad.sum())
        samples += data.shape[1]
        absmax[name.split()[0]] = max(absmax.get(name.split()[0], 0.0),
                                      float(np.abs(data).max()))
    record_result("quality.json", "real_recordings", {
        "recordings": len(recordings), "samples": samples,
        "flagged_samples": sum(flagged.values()), "max_abs": absmax})
    assert sum(flagged.values()) == 0, {k: v for k, v in flagged.items() if v}
