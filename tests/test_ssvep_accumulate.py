"""Evidence accumulated since the onset of the current attention (CUSUM reset), and the
fast onset run that decides until the accumulated run has lasted the hand-over time."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import bcicore.plugins as plugins
from bcicore.errors import ValidationError
from bcicore.persistence import load_decoder, save_decoder
from bcicore.simulate import ssvep_eeg, ssvep_session
from bcicore.ssvep.accumulate import HandoverAccumulator, OnsetAccumulator

FREQS = (13.0, 17.0, 21.0)
SF = 256.0


def _reference(lp: np.ndarray, threshold: float, rest=None, rest_factor=1.0):
    """Plain re-statement: CUSUM with start indices; the run's log posteriors summed by
    slicing; a change from a target to ``rest`` needs ``rest_factor * threshold``. Returns
    the mean log posterior of the run, its onset and its class at every hop."""
    n, k = lp.shape
    c = int(np.argmax(lp[0]))
    g, start, onset = np.zeros(k), np.zeros(k, dtype=int), 0
    means, onsets, classes = np.empty((n, k)), np.empty(n, dtype=int), np.empty(n, dtype=int)
    for i in range(n):
        g = g + lp[i] - lp[i, c]
        zero = g <= 0
        zero[c] = True
        g[zero], start[zero] = 0.0, i + 1
        needs = np.full(k, threshold)
        if rest is not None and c != rest:
            needs[rest] = threshold * rest_factor
        best = int(np.argmax(g - needs))
        if g[best] > needs[best]:
            c, onset = best, int(start[best])
            g[:], start[:] = 0.0, i + 1
        means[i] = lp[onset : i + 1].sum(axis=0) / (i + 1 - onset)
        onsets[i] = onset
        classes[i] = c
    return means, onsets, classes


def _log_posteriors(n: int, k: int, seed: int) -> np.ndarray:
    z = np.random.default_rng(seed).normal(0.0, 2.0, (n, k))
    return z - np.log(np.exp(z).sum(axis=1, keepdims=True))


@settings(max_examples=80, deadline=None)
@given(n=st.integers(1, 120), k=st.integers(2, 5), seed=st.integers(0, 10_000),
       threshold=st.sampled_from([0.1, 0.5, 1.0, 3.0, 10.0]),
       rest=st.sampled_from([None, 0, 1]), rest_factor=st.sampled_from([0.5, 1.0, 2.0, 4.0]))
def test_accumulator_matches_the_plain_reference(n, k, seed, threshold, rest, rest_factor):
    lp = _log_posteriors(n, k, seed)
    acc = OnsetAccumulator(k, threshold, rest, rest_factor)
    means, onsets, _ = _reference(lp, threshold, rest, rest_factor)
    for i in range(n):
        np.testing.assert_allclose(acc.update(lp[i]), means[i], rtol=0, atol=1e-10)
        assert acc.n_hops == i + 1 - onsets[i]


def test_a_change_restarts_the_run_at_the_first_hop_of_the_new_evidence():
    # 20 hops favouring class 0, then class 2 by 0.4 nats per hop: CUSUM fires on the
    # 3rd hop of class 2 (1.2 > 1.0) and the run holds exactly those 3 hops
    a = np.log(np.array([0.5, 0.25, 0.25]))
    b = np.log(np.array([0.25, 0.25, 0.25 * np.exp(0.4)]))
    b -= np.log(np.exp(b).sum())
    acc = OnsetAccumulator(3, threshold=1.0)
    for _ in range(20):
        mean = acc.update(a)
    assert acc.current == 0 and acc.n_hops == 20
    np.testing.assert_allclose(mean, a)
    labels = [int(np.argmax(acc.update(b))) for _ in range(3)]
    assert labels[:2] == [0, 0] and labels[2] == 2  # the accumulated 0 holds, then resets
    assert acc.current == 2 and acc.n_hops == 3
    acc.reset()
    assert acc.current is None and acc.n_hops == 0


def test_a_higher_threshold_switches_later_and_a_hesitant_hop_does_not_switch():
    a = np.log(np.array([0.6, 0.2, 0.2]))
    b = np.log(np.array([0.2, 0.6, 0.2]))
    hesitant = np.log(np.array([0.3, 0.5, 0.2]))  # one hop for class 1 (0.51 nats)

    def switch_hop(threshold):
        acc = OnsetAccumulator(3, threshold)
        for _ in range(10):
            acc.update(a)
        acc.update(hesitant)
        assert acc.current == 0  # one hesitant hop does not end the run
        return next(i for i in range(50) if np.argmax(acc.update(b)) == 1)

    assert switch_hop(0.75) < switch_hop(3.0) < switch_hop(8.0)


def test_a_change_to_rest_needs_rest_factor_times_the_evidence():
    # a run on target 1, then 0.45 nats per hop for rest (0) or for target 2
    run = np.log(np.array([0.25, 0.5, 0.25]))

    def towards(k):
        lp = np.log(np.full(3, 0.25))
        lp[k] += 0.45
        return lp - np.log(np.exp(lp).sum())

    def change_hop(k, factor, start=run):
        acc = OnsetAccumulator(3, threshold=1.0, rest=0, rest_factor=factor)
        for _ in range(20):
            acc.update(start)
        first = acc.current
        hop = next(i for i in range(1, 50) if (acc.update(towards(k)), acc.current)[1] != first)
        assert acc.current == k
        return hop

    assert change_hop(0, 1.0) == 3  # 1.35 nats > 1
    assert change_hop(0, 2.0) == 5  # 2.25 > 2
    assert change_hop(0, 4.0) == 9  # 4.05 > 4
    # between targets, and from rest to a target, the threshold is unchanged
    assert change_hop(2, 1.0) == change_hop(2, 4.0) == 3
    rest_run = np.log(np.array([0.5, 0.25, 0.25]))
    assert change_hop(1, 4.0, start=rest_run) == 3


@pytest.mark.parametrize("kwargs, argument", [
    ({"threshold": 0.0}, "change_threshold"), ({"threshold": -1.0}, "change_threshold"),
    ({"threshold": float("nan")}, "change_threshold"), ({"threshold": "1"}, "change_threshold"),
    ({"threshold": True}, "change_threshold"), ({"n_classes": 1}, "n_classes"),
    ({"n_classes": 2.5}, "n_classes"), ({"rest": 3}, "rest"), ({"rest": -1}, "rest"),
    ({"rest": "0"}, "rest"), ({"rest": 0.0}, "rest"), ({"rest_factor": 0.0}, "rest_factor"),
    ({"rest_factor": -2.0}, "rest_factor"), ({"rest_factor": float("nan")}, "rest_factor"),
    ({"rest_factor": "2"}, "rest_factor"), ({"rest_factor": True}, "rest_factor"),
])
def test_accumulator_bad_parameters_raise_naming_the_argument(kwargs, argument):
    args = {"n_classes": 3, "threshold": 1.0, **kwargs}
    with pytest.raises(ValidationError, match=f"^{argument}"):
        OnsetAccumulator(**args)


# ---- in the calibrated detector --------------------------------------------------------

@pytest.fixture(scope="module")
def epochs():
    return ssvep_session(FREQS, n_per_class=6, snr=0.6, random_state=1).epochs(0.0, 5.0)


#: The dynamic window alone (the default until Dec 25), which the accumulation wraps
#: (with a change to rest as easy as any other, unless a test sets ``rest_factor``).
DYNAMIC = {"window": [1.0, 1.25, 1.5, 2.0, 3.0], "accumulate": False, "handover": None,
           "rest_factor": 1.0}


def make(**kw):
    return plugins.create("detector", "ssvep-cca-lr", sfreq=SF, freqs=FREQS,
                          **{**DYNAMIC, **kw})


def stream(det, data, chunk=32):
    det.reset()
    out = []
    for i in range(0, data.shape[1], chunk):
        out += det.update(data[:, i : i + chunk])
    return out


def assert_chunk_independent(det, x, chunks=(1, 7, 500)):
    """The decisions of ``det`` on ``x`` are those of chunks of 32 samples, whatever the
    chunks; their scores are posteriors and ``confident`` follows ``min_proba``."""
    ref = stream(det, x, 32)
    for chunk in chunks:
        out = stream(det, x, chunk)
        assert [d.time for d in out] == [d.time for d in ref]
        assert [d.label for d in out] == [d.label for d in ref]
        np.testing.assert_allclose([d.scores for d in out], [d.scores for d in ref],
                                   rtol=0, atol=1e-12)
    for d in ref:
        assert np.isclose(d.scores.sum(), 1.0) and d.confident == (d.scores.max() >= 0.6)
    return ref


@pytest.fixture(scope="module")
def fitted(epochs):
    return make(accumulate=True).fit(*epochs)


def test_accumulated_decisions_do_not_depend_on_chunking(fitted):
    x = np.concatenate([ssvep_eeg(13.0, 6.0, SF, 8, snr=0.5, random_state=40),
                        ssvep_eeg(21.0, 6.0, SF, 8, snr=0.5, random_state=41)], axis=1)
    assert_chunk_independent(fitted, x)


@pytest.mark.parametrize("threshold, rest_factor", [(0.5, 1.0), (4.0, 1.0), (1.0, 2.0)])
def test_accumulated_decisions_are_the_accumulator_of_the_dynamic_window(epochs, threshold,
                                                                         rest_factor):
    # the detector feeds the dynamic window's posteriors of every hop to the accumulator;
    # rest is the first class (classes_[0] is None)
    x = np.concatenate([ssvep_eeg(13.0, 8.0, SF, 8, snr=0.15, random_state=42),
                        ssvep_eeg(21.0, 8.0, SF, 8, snr=0.15, random_state=43)], axis=1)
    plain = stream(make().fit(*epochs), x)
    det = make(accumulate=True, change_threshold=threshold, rest_factor=rest_factor)
    acc = stream(det.fit(*epochs), x)
    assert det.classes_[0] is None
    reference = OnsetAccumulator(4, threshold, rest=0, rest_factor=rest_factor)
    changed = 0
    for p, a in zip(plain, acc):
        mean = reference.update(np.log(p.scores))
        expected = np.exp(mean - mean.max()) / np.exp(mean - mean.max()).sum()
        np.testing.assert_allclose(a.scores, expected, rtol=0, atol=1e-10)
        changed += a.label != p.label
    if threshold > 1.0:  # at this SNR accumulation past 1 nat changes some decisions
        assert changed > 0


def test_accumulated_decisions_follow_a_gaze_shift(epochs):
    x = np.concatenate([ssvep_eeg(13.0, 8.0, SF, 8, snr=0.5, random_state=42),
                        ssvep_eeg(21.0, 8.0, SF, 8, snr=0.5, random_state=43)], axis=1)
    for threshold in (1.0, 8.0):
        out = stream(make(accumulate=True, change_threshold=threshold).fit(*epochs), x)
        assert np.mean([d.label == 13.0 for d in out if 3.0 < d.time < 8.0]) > 0.9
        # the run was reset by the change, not outvoted by 5 s of 13 Hz evidence
        assert next(d.time for d in out if d.time > 8.0 and d.label == 21.0) < 8.0 + 2.0
        assert all(d.label == 21.0 for d in out if d.time > 8.0 + 3.0)


def test_reset_forgets_the_run(fitted):
    x = ssvep_eeg(17.0, 6.0, SF, 8, snr=0.5, random_state=46)
    y = ssvep_eeg(13.0, 12.0, SF, 8, snr=0.5, random_state=47)
    first = stream(fitted, x)
    stream(fitted, y)
    assert fitted._accumulator.n_hops > 0
    fitted.reset()
    assert fitted._accumulator.n_hops == 0 and fitted._accumulator.current is None
    again = stream(fitted, x)
    assert [d.label for d in first] == [d.label for d in again]
    np.testing.assert_allclose([d.scores for d in first], [d.scores for d in again])


def test_without_accumulation_the_decisions_are_those_of_the_dynamic_window(epochs):
    x = ssvep_eeg(21.0, 6.0, SF, 8, snr=0.5, random_state=48)
    a = stream(make(accumulate=False).fit(*epochs), x)
    b = stream(make().fit(*epochs), x)
    np.testing.assert_array_equal([d.scores for d in a], [d.scores for d in b])


@pytest.mark.parametrize("kwargs, argument", [
    ({"accumulate": "yes"}, "accumulate"), ({"accumulate": 1}, "accumulate"),
    ({"change_threshold": 0.0}, "change_threshold"),
    ({"change_threshold": -2.0}, "change_threshold"),
    ({"change_threshold": float("inf")}, "change_threshold"),
    ({"change_threshold": "1"}, "change_threshold"),
    ({"rest_factor": 0.0}, "rest_factor"), ({"rest_factor": "2"}, "rest_factor"),
    ({"rest_factor": float("nan")}, "rest_factor"),
])
def test_calibrated_accumulation_bad_parameters_raise_naming_the_argument(kwargs, argument,
                                                                          epochs):
    with pytest.raises(ValidationError, match=f"^{argument}") as err:
        make(**kwargs).fit(*epochs)
    assert repr(kwargs[argument]) in str(err.value) or str(kwargs[argument]) in str(err.value)


# the design the leave-one-subject-out choice picks (docs/ssvep.md): 0.5 and 0.75 s windows
# in the short pool, 0.5-nat CUSUM
SHORT_DESIGN = {"window": [0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 3.0], "short": [0.5, 0.75, 1.0],
                "accumulate": True, "change_threshold": 0.5}


def test_short_window_design_is_chunk_independent_and_follows_a_gaze_shift(epochs):
    det = make(**SHORT_DESIGN).fit(*epochs)
    assert len(det.temperatures_) == 7
    ref = assert_chunk_independent(det, gaze_shift(0.5), chunks=(1, 500))
    assert np.mean([d.label == 13.0 for d in ref if 3.0 < d.time < 8.0]) > 0.9
    assert next(d.time for d in ref if d.time > 8.0 and d.label == 21.0) < 8.0 + 1.5
    assert all(d.label == 21.0 for d in ref if d.time > 8.0 + 3.0)


@settings(max_examples=60, deadline=None)
@given(n=st.integers(1, 100), k=st.integers(2, 5), seed=st.integers(0, 10_000),
       threshold=st.sampled_from([0.5, 1.0, 4.0]), fast=st.sampled_from([0.25, 0.5, 1.0]),
       handover=st.sampled_from([0.0, 3.0, 6.0, 1e9]), slack=st.sampled_from([0.0, 2.0]))
def test_handover_matches_the_plain_reference(n, k, seed, threshold, fast, handover, slack):
    dyn, short, grown = (_log_posteriors(n, k, seed + j) for j in range(3))
    slow_mean, slow_onset, _ = _reference(dyn, threshold)
    _, fast_onset, fast_class = _reference(short, fast)
    slow_len, fast_len = np.arange(1, n + 1) - slow_onset, np.arange(1, n + 1) - fast_onset
    acc = HandoverAccumulator(k, threshold, fast, handover, slack)
    since = 0  # the fast decision averages since the hop its class last changed
    for i in range(n):
        if i > 0 and fast_class[i] != fast_class[i - 1]:
            since = i
        assert acc.onset(short[i]) == fast_len[i] + slack
        got = acc.update(dyn[i], grown[i])
        expected = slow_mean[i] if slow_len[i] >= handover else grown[since : i + 1].mean(0)
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-10)


@pytest.mark.parametrize("kwargs, argument", [
    ({"fast_threshold": 0.0}, "fast_threshold"), ({"fast_threshold": "1"}, "fast_threshold"),
    ({"handover": -1.0}, "handover"), ({"handover": float("nan")}, "handover"),
    ({"handover": True}, "handover"), ({"slack": -0.5}, "slack"),
])
def test_handover_accumulator_bad_parameters_raise_naming_the_argument(kwargs, argument):
    args = {"n_classes": 4, "threshold": 1.0, "fast_threshold": 0.5, "handover": 6.0,
            "slack": 2.0, **kwargs}
    with pytest.raises(ValidationError, match=f"^{argument}"):
        HandoverAccumulator(**args)


# ---- the hand-over in the calibrated detector -------------------------------------------

HANDOVER_WINDOWS = [0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 3.0]


def make_handover(**kw):
    return make(**{"window": HANDOVER_WINDOWS, "short": [0.5, 0.75, 1.0, 1.25],
                   "accumulate": True, **kw})


def gaze_shift(snr, seed=42):
    return np.concatenate([ssvep_eeg(13.0, 8.0, SF, 8, snr=snr, random_state=seed),
                           ssvep_eeg(21.0, 8.0, SF, 8, snr=snr, random_state=seed + 1)],
                          axis=1)


def test_handover_zero_is_the_accumulated_detector_and_a_late_one_is_not(epochs):
    x = gaze_shift(0.15)
    accumulated = stream(make_handover().fit(*epochs), x)
    at_once = stream(make_handover(handover=0.0).fit(*epochs), x)
    np.testing.assert_array_equal([d.scores for d in at_once],
                                  [d.scores for d in accumulated])
    never = stream(make_handover(handover=1e6).fit(*epochs), x)
    assert sum(a.label != b.label for a, b in zip(never, accumulated)) > 0


def test_handover_decisions_do_not_depend_on_chunking(epochs):
    det = make_handover(handover=1.5).fit(*epochs)
    x = gaze_shift(0.5, seed=40)
    assert_chunk_independent(det, x)


def test_handover_follows_a_gaze_shift_no_later_than_the_accumulation(epochs):
    x = gaze_shift(0.5)
    first = {}
    for handover in (None, 1.5):
        out = stream(make_handover(handover=handover).fit(*epochs), x)
        assert np.mean([d.label == 13.0 for d in out if 3.0 < d.time < 8.0]) > 0.9
        assert all(d.label == 21.0 for d in out if d.time > 8.0 + 3.0)
        first[handover] = next(d.time for d in out if d.time > 8.0 and d.label == 21.0)
    assert first[1.5] <= first[None] < 8.0 + 2.0


@pytest.mark.parametrize("kwargs, argument", [
    ({"handover": -1.0}, "handover"), ({"handover": "1"}, "handover"),
    ({"handover": 1.0, "fast_threshold": -1.0}, "fast_threshold"),
    ({"handover": 1.0, "fast_short": [0.6]}, "fast_short"),
    ({"handover": 1.0, "fast_short": []}, "fast_short"),
])
def test_handover_bad_parameters_raise_naming_the_argument(kwargs, argument, epochs):
    with pytest.raises(ValidationError, match=f"^{argument}"):
        make_handover(**kwargs).fit(*epochs)


def test_a_saved_handover_decoder_loads_to_the_same_decisions(epochs, tmp_path):
    det = make_handover(handover=1.5, fast_short=[0.5, 0.75]).fit(*epochs)
    names = [f"O{i}" for i in range(epochs[0].shape[1])]
    save_decoder(det, tmp_path / "decoder", ch_names=names)
    stored = json.loads((tmp_path / "decoder.json").read_text())
    params = json.dumps(stored)
    assert '"handover": 1.5' in params and '"fast_short": [0.5, 0.75]' in params
    loaded = load_decoder(tmp_path / "decoder").detector
    x = gaze_shift(0.3)
    a, b = stream(det, x), stream(loaded, x)
    assert [d.label for d in a] == [d.label for d in b]
    np.testing.assert_array_equal([d.scores for d in a], [d.scores for d in b])


def test_the_default_is_the_handover_after_one_and_a_half_seconds(epochs):
    # the registered default is the design chosen leave one subject out (docs/ssvep.md)
    default = plugins.create("detector", "ssvep-cca-lr", sfreq=SF, freqs=FREQS)
    params = default.get_params()
    assert list(params["window"]) == HANDOVER_WINDOWS and params["short"] is None
    assert params["accumulate"] is True and params["handover"] == 1.5
    assert params["rest_factor"] == 2.0
    assert default.accumulates_evidence
    x = np.concatenate([gaze_shift(0.3), ssvep_eeg(None, 8.0, SF, 8, random_state=7)], axis=1)
    a = stream(default.fit(*epochs), x)
    b = stream(make_handover(handover=1.5, rest_factor=2.0).fit(*epochs), x)
    np.testing.assert_array_equal([d.scores for d in a], [d.scores for d in b])
    # both runs of the hand-over ask rest (classes_[0]) for twice the evidence
    assert default.classes_[0] is None
    for run in (default._handover.slow, default._handover.fast):
        assert run.rest == 0 and run.rest_factor == 2.0


def test_without_a_rest_class_no_change_is_made_harder(epochs):
    X, y = epochs
    targets = y != 0.0
    det = make_handover(handover=1.5, rest_factor=4.0).fit(X[targets], y[targets])
    assert None not in list(det.classes_)
    assert det._handover.slow.rest is None and det._handover.fast.rest is None
    x = gaze_shift(0.3)
    a = stream(det, x)
    b = stream(make_handover(handover=1.5).fit(X[targets], y[targets]), x)
    np.testing.assert_array_equal([d.scores for d in a], [d.scores for d in b])


def test_a_decoder_stored_before_rest_factor_loads_with_its_old_behaviour(epochs, tmp_path):
    det = make_handover(handover=1.5, rest_factor=1.0).fit(*epochs)
    names = [f"O{i}" for i in range(epochs[0].shape[1])]
    save_decoder(det, tmp_path / "decoder", ch_names=names)
    path = tmp_path / "decoder.json"
    stored = json.loads(path.read_text())

    def drop(node):  # the JSON as a version without the parameter wrote it
        if isinstance(node, dict):
            node.pop("rest_factor", None)
            for v in node.values():
                drop(v)
        elif isinstance(node, list):
            for v in node:
                drop(v)

    assert '"rest_factor": 1.0' in json.dumps(stored)
    drop(stored)
    assert "rest_factor" not in json.dumps(stored)
    path.write_text(json.dumps(stored))
    loaded = load_decoder(tmp_path / "decoder").detector
    assert loaded.rest_factor == 1.0  # not the new default
    x = np.concatenate([gaze_shift(0.3), ssvep_eeg(None, 8.0, SF, 8, random_state=7)], axis=1)
    np.testing.assert_array_equal([d.scores for d in stream(loaded, x)],
                                  [d.scores for d in stream(det, x)])


def test_without_accumulation_the_handover_is_ignored(epochs):
    x = gaze_shift(0.3)
    a = stream(make(handover=1.0).fit(*epochs), x)
    b = stream(make().fit(*epochs), x)
    np.testing.assert_array_equal([d.scores for d in a], [d.scores for d in b])
    assert not make(handover=1.0).accumulates_evidence


def test_without_a_window_of_one_second_the_fast_run_uses_the_shortest(epochs):
    x = gaze_shift(0.15)
    kw = {"window": [1.25, 2.0], "short": [1.25], "accumulate": True, "handover": 1.0}
    a = stream(make(**kw).fit(*epochs), x)
    b = stream(make(**kw, fast_short=[1.25]).fit(*epochs), x)
    np.testing.assert_array_equal([d.scores for d in a], [d.scores for d in b])
    # the fast run decides after each onset: not the accumulated run's posteriors
    accumulated = stream(make(**{**kw, "handover": None}).fit(*epochs), x)
    assert not np.allclose([d.scores for d in a], [d.scores for d in accumulated], atol=1e-3)
