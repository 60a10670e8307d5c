"""StreamSelector: attention -> EEG -> real detector -> policy -> Selection."""

from __future__ import annotations

import copy

import numpy as np
import pytest

import bcicore.plugins as plugins
from bcicore.errors import ValidationError
from bcicore.evaluation.selfpaced import nested_calibration
from bcicore.protocols import Selection, Selector
from bcicore.simulate.attention import SplicedEEG, SyntheticSSVEPStream, attention_session
from bcicore.stream.selector import AttentionSource, StreamSelector, check_evidence_counted_once

FREQS = (13.0, 17.0, 21.0)


@pytest.fixture(scope="module")
def calibrated():
    """A synthetic user's detector and evidence policy, calibrated on one session."""
    stream = SyntheticSSVEPStream(FREQS, snr=0.8, random_state=5)
    session = attention_session(stream, n_per_class=4, random_state=6)

    def make():
        return plugins.create("detector", "ssvep-cca-lr", sfreq=256.0, freqs=FREQS,
                              window=2.0, accumulate=False)  # the policy accumulates

    policy = plugins.create("selection", "evidence").fit(
        *zip(*nested_calibration(make, [session], n_folds=2)))
    X, y = session.epochs(0.0, 5.0)
    return make().fit(X, y), policy


def _selector(calibrated, seed=7, **kwargs):
    detector, policy = calibrated
    return StreamSelector(SyntheticSSVEPStream(FREQS, snr=0.8, random_state=seed), detector,
                          policy, FREQS, **kwargs)


def _attempt(sel, attended, n_options=3, dt=0.1, timeout=8.0):
    t = 0.0
    while t < timeout:
        s = sel.step(attended, n_options, dt)
        t += dt
        if s is not None:
            return s, t
    return None, t


def test_it_is_a_selector_and_sources_are_attention_sources(calibrated):
    sel = _selector(calibrated)
    assert isinstance(sel, Selector)
    assert isinstance(sel.source, AttentionSource)


def test_selections_come_out_of_the_signal(calibrated):
    sel = _selector(calibrated)
    rng = np.random.default_rng(0)
    outcomes, latencies = [], []
    for _ in range(36):
        target = int(rng.integers(3))
        sel.reset()
        got, t = _attempt(sel, target)
        outcomes.append(got is not None and got.index == target)
        if got is not None:
            assert isinstance(got, Selection) and got.intended == target
            assert got.decision is not None and got.duration > 0
            latencies.append(t)
        for _ in range(20):  # look away for 2 s: releases the selected class
            sel.step(None, 3, 0.1)
    assert np.mean(outcomes) >= 0.8
    # an SSVEP builds up and the detector needs its window: no selection is instant
    assert np.median(latencies) > 1.0
    assert sel.n_selections >= 29 and sel.n_errors <= sel.n_selections


def test_rest_gives_few_false_selections(calibrated):
    sel = _selector(calibrated, seed=8)
    false = [sel.step(None, 3, 0.25) for _ in range(4 * 120)]  # 2 min of rest
    n_false = sum(s is not None for s in false)
    assert n_false == sel.n_false
    assert n_false <= 8  # a well-calibrated user at SNR 0.8: rare false selections
    assert all(s.intended is None and not s.correct for s in false if s is not None)


def test_step_size_does_not_change_the_stream(calibrated):
    # the EEG is gathered in blocks of the detector's hop: the same attention timeline
    # gives the same selections whatever the session's step
    runs = []
    for dt in (0.05, 0.25, 0.5):
        sel = _selector(calibrated, seed=9)
        times = []
        for phase, attended in enumerate([None, 0, None, 2, 1]):
            for _ in range(int(round(4.0 / dt))):
                s = sel.step(attended, 3, dt)
                if s is not None:
                    times.append((phase, s.index, s.decision.time))
        runs.append(times)
    assert runs[0] == runs[1] == runs[2]
    assert len(runs[0]) >= 2


def test_selections_of_stimuli_off_the_screen_are_dropped(calibrated):
    detector, policy = calibrated
    # a recording whose "13 Hz" trials really hold 21 Hz: attending option 0 on a two-option
    # screen then makes the detector pick 21 Hz, the stimulus that is not shown
    stream = SyntheticSSVEPStream(FREQS, snr=0.8, random_state=11)
    labels = [13.0] * 4 + [17.0, 21.0] + [0.0] * 4
    recorded = [21.0] * 4 + [17.0, 21.0] + [None] * 4
    segs = np.stack([stream.read(hz, 1280) for hz in recorded])
    mislabelled = SplicedEEG(segs, labels, 256.0)
    sel = StreamSelector(mislabelled, detector, policy, FREQS)
    for _ in range(100):
        assert sel.step(0, 2, 0.1) is None
    assert sel.n_offscreen >= 1


def test_reset_voids_pending_evidence(calibrated):
    sel = _selector(calibrated, seed=12)
    for _ in range(40):
        sel.step(1, 3, 0.1)
    sel.reset()
    # straight after a screen change the old option's evidence is gone
    assert sel.step(1, 3, 0.1) is None


def test_bad_input_is_named(calibrated):
    detector, policy = calibrated
    source = SyntheticSSVEPStream(FREQS, snr=0.5, random_state=1)
    with pytest.raises(ValidationError, match="option_freqs.*detector knows"):
        StreamSelector(source, detector, policy, (13.0, 15.0))
    with pytest.raises(ValidationError, match="option_freqs.*source renders"):
        StreamSelector(SyntheticSSVEPStream((13.0, 17.0), snr=0.5), detector, policy, FREQS)
    with pytest.raises(ValidationError, match="source"):
        StreamSelector(SyntheticSSVEPStream(FREQS, sfreq=512.0), detector, policy, FREQS)
    with pytest.raises(ValidationError, match="detector"):
        StreamSelector(source, object(), policy, FREQS)
    unfitted = plugins.create("detector", "ssvep-cca-lr", sfreq=256.0, freqs=FREQS,
                              accumulate=False)
    with pytest.raises(ValidationError, match="fitted detector"):
        StreamSelector(source, unfitted, policy, FREQS)
    # the evidence policy over a detector that accumulates too: evidence counted twice
    accumulating = copy.deepcopy(detector).set_params(accumulate=True)
    with pytest.raises(ValidationError, match="detector.*accumulate=False"):
        StreamSelector(source, accumulating, policy, FREQS)
    other = plugins.create("detector", "ssvep-tdcca", sfreq=256.0, freqs=FREQS)
    with pytest.raises(ValidationError, match="policy"):
        StreamSelector(source, other, policy, FREQS)
    sel = StreamSelector(source, detector, policy, FREQS)
    with pytest.raises(ValidationError, match="attended"):
        sel.step(3, 3, 0.1)
    with pytest.raises(ValidationError, match="attended"):
        sel.step(2, 2, 0.1)
    with pytest.raises(ValidationError, match="n_options"):
        sel.step(0, 4, 0.1)
    with pytest.raises(ValidationError, match="dt"):
        sel.step(0, 3, -1.0)


def test_ready_made_synthetic_user_is_calibrated_then_streams_new_noise():
    from bcicore.simulate.stream_users import (
        calibrate_synthetic_user,
        synthetic_stream_selector,
    )

    calibrated = calibrate_synthetic_user(0.8, n_per_class=4, n_folds=2, random_state=3)
    a = synthetic_stream_selector(0.8, calibrated=calibrated, random_state=4)
    b = synthetic_stream_selector(0.8, calibrated=calibrated, random_state=4)
    c = synthetic_stream_selector(0.8, calibrated=calibrated, random_state=5)
    assert a.detector is not calibrated[0] and a.policy is not calibrated[1]
    xa, xb, xc = (s.source.read(13.0, 256) for s in (a, b, c))
    np.testing.assert_array_equal(xa, xb)  # same seed, same stream
    assert not np.allclose(xa, xc)  # same user, other noise
    got, _ = _attempt(a, 2)
    assert got is not None and got.index == 2


@pytest.mark.parametrize("name", ["ssvep-cca-lr", "ssvep-tdcca", "ssvep-welch"])
def test_the_self_paced_configuration_counts_the_evidence_once(name, calibrated):
    # what the examples and the simulated users build under the evidence policy
    from bcicore.simulate.attention import SELF_PACED_PARAMS, self_paced_params

    params = self_paced_params(name)
    assert params["window"] == 2.0
    assert params == (SELF_PACED_PARAMS if name == "ssvep-cca-lr" else {"window": 2.0})
    detector = plugins.create("detector", name, sfreq=256.0, freqs=FREQS, **params)
    assert not getattr(detector, "accumulates_evidence", False)
    check_evidence_counted_once(detector, calibrated[1])  # does not raise


def test_measure_accuracy_builds_the_self_paced_configuration_of_its_detector():
    # without detector_params, a detector without `accumulate` gets the 2 s window alone
    from bcicore.simulate.attention import measure_accuracy

    acc = measure_accuracy(0.8, n_users=1, detector="ssvep-tdcca", n_per_class=2,
                           random_state=0)
    assert acc.shape == (1,) and 0.0 <= acc[0] <= 1.0
