"""Selection policies: dwell and evidence accumulation (streaming, batch, calibration)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import bcicore.plugins as plugins
from bcicore.errors import NotFittedError, ValidationError
from bcicore.protocols import Decision
from bcicore.stream.policies import DwellPolicy, EvidencePolicy
from bcicore.stream.records import DecisionRecord, TrialLayout

CLASSES = np.array([0.0, 13.0, 17.0, 21.0])
HOP = 0.25


def _record(probas: np.ndarray, t0: float = 0.0) -> DecisionRecord:
    """Decisions of a rest-aware detector whose posteriors are ``probas`` (n, 4)."""
    probas = np.asarray(probas, dtype=np.float64)
    times = t0 + HOP * np.arange(1, len(probas) + 1)
    best = probas.argmax(axis=1)
    labels = np.where(best == 0, np.nan, CLASSES[best])
    return DecisionRecord(times, probas, labels, probas.max(axis=1) >= 0.6, CLASSES)


def _episode(label_index: int, n: int, p: float) -> np.ndarray:
    rows = np.full((n, 4), (1 - p) / 3)
    rows[:, label_index] = p
    return rows


def _reference_posteriors(probas, alpha, hazard):
    """Plain-numpy forward recursion in the probability domain (no logs)."""
    n_classes = probas.shape[1]
    b = np.full(n_classes, 1.0 / n_classes)
    out = []
    for p in probas:
        predicted = (1 - hazard) * b + hazard / n_classes
        b = predicted * p**alpha
        b /= b.sum()
        out.append(b.copy())
    return np.asarray(out)


def _fitted_evidence(**grid) -> EvidencePolicy:
    """An evidence policy fitted on a trivial calibration stream with a one-point grid."""
    params = {"alphas": (0.7,), "hazards": (0.03,), "thresholds": (0.9,), "releases": (0.5,),
              "min_threshold": None}
    params.update(grid)
    rec = _record(np.concatenate([_episode(0, 40, 0.9), _episode(1, 24, 0.9)]))
    layout = TrialLayout([0.25, 10.25], [0.0, 13.0], duration=5.0)
    return EvidencePolicy(**params).fit([rec], [layout])


def test_policies_are_selection_plugins():
    assert {"dwell", "evidence"} <= set(plugins.available("selection"))
    assert isinstance(plugins.create("selection", "dwell", k=3), DwellPolicy)
    assert isinstance(plugins.create("selection", "evidence"), EvidencePolicy)


def test_dwell_selects_after_k_agreeing_confident_decisions_then_waits_refractory():
    pol = DwellPolicy(k=3, ks=None, refractory=1.0)
    t = HOP * np.arange(1, 13)
    labels = [13.0, 13.0, None, 13.0, 13.0, 13.0, 13.0, 13.0, 13.0, 13.0, 13.0, 13.0]
    decisions = [Decision(lab, np.zeros(3), float(ti), True) for lab, ti in zip(labels, t)]
    decisions[7] = Decision(13.0, np.zeros(3), float(t[7]), False)  # not confident
    choices = pol.update(decisions)
    # the None breaks the first run; third in a row at t[5]; the unconfident one at t[7]
    # breaks the next run, which completes at t[10] (>= 1 s after t[5])
    assert [c.time for c in choices] == [t[5], t[10]]
    assert [c.label for c in choices] == [13.0, 13.0]
    assert choices[0].decision is decisions[5]


def test_dwell_different_labels_never_add_up():
    pol = DwellPolicy(k=2, ks=None)
    labels = [13.0, 17.0, 13.0, 17.0, 21.0, 21.0]
    choices = pol.update([Decision(lab, np.zeros(3), HOP * (i + 1), True)
                          for i, lab in enumerate(labels)])
    assert [(c.label, c.time) for c in choices] == [(21.0, HOP * 6)]


def test_evidence_posterior_matches_a_plain_numpy_reference():
    rng = np.random.default_rng(0)
    probas = rng.dirichlet(np.ones(4), size=200)
    pol = _fitted_evidence(alphas=(0.6,), hazards=(0.05,), thresholds=(0.999999,))
    choices_seen = []
    got = []
    for d in _record(probas).decisions():
        choices_seen += pol.update([d])
        got.append(pol._stream.evidence())
    np.testing.assert_allclose(np.asarray(got), _reference_posteriors(probas, 0.6, 0.05),
                               rtol=0, atol=1e-10)


def test_evidence_selects_the_attended_class_once_per_onset_and_not_at_rest():
    pol = _fitted_evidence()
    probas = np.concatenate([_episode(0, 40, 0.7),    # 10 s of rest
                             _episode(2, 24, 0.7),    # 6 s attending 17 Hz
                             _episode(0, 20, 0.7),    # 5 s of rest
                             _episode(2, 24, 0.7)])   # 17 Hz again
    times, labels = pol.run(_record(probas))
    assert labels.tolist() == [17.0, 17.0]
    assert 10.0 < times[0] < 12.0 and 21.0 < times[1] < 23.0


def test_evidence_without_release_repeats_while_attending():
    pol = _fitted_evidence(releases=(None,))
    times, labels = pol.run(_record(np.concatenate([_episode(0, 8, 0.7),
                                                    _episode(1, 40, 0.8)])))
    assert set(labels.tolist()) == {13.0}
    assert len(times) >= 7  # one per refractory second of the 10 s of attention
    assert np.all(np.diff(times) >= 1.0 - 1e-9)


def test_evidence_bad_windows_bring_no_evidence():
    pol = _fitted_evidence()
    probas = np.concatenate([_episode(0, 8, 0.9), np.full((40, 4), np.nan)])
    times, _ = pol.run(_record(probas))
    assert times.size == 0


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), cut=st.lists(st.integers(1, 30), min_size=1,
                                                    max_size=8))
def test_streaming_update_gives_exactly_the_batch_run(seed, cut):
    rng = np.random.default_rng(seed)
    # sticky random attention, noisy posteriors: some selections happen
    states = np.repeat(rng.integers(0, 4, 12), 16)
    probas = np.array([rng.dirichlet(np.where(np.arange(4) == s, 8.0, 1.0)) for s in states])
    rec = _record(probas)
    for pol in (_fitted_evidence(alphas=(0.8,), thresholds=(0.8,), min_threshold=None),
                DwellPolicy(k=3, ks=None, refractory=0.5)):
        times, labels = pol.run(rec)
        pol.reset()
        streamed, decisions, start = [], rec.decisions(), 0
        for size in itertools.cycle(cut):
            if start >= len(decisions):
                break
            streamed += pol.update(decisions[start : start + size])
            start += size
        assert [c.time for c in streamed] == times.tolist()
        assert [c.label for c in streamed] == labels.tolist()


def test_choices_are_invariant_to_a_shift_of_stream_time():
    # nothing in a policy depends on time in session (only on time between decisions)
    rng = np.random.default_rng(3)
    states = np.repeat(rng.integers(0, 4, 10), 20)
    probas = np.array([rng.dirichlet(np.where(np.arange(4) == s, 6.0, 1.0)) for s in states])
    pol = _fitted_evidence(thresholds=(0.85,), min_threshold=None)
    t0, lab0 = pol.run(_record(probas))
    t1, lab1 = pol.run(_record(probas, t0=1234.5))
    assert t0.size > 0
    np.testing.assert_allclose(t1 - 1234.5, t0, atol=1e-9)
    assert lab0.tolist() == lab1.tolist()


def _calibration(n_trials=24, spike_every=3, seed=0):
    """Rest trials with short confident 13 Hz spikes, target trials with long runs."""
    rng = np.random.default_rng(seed)
    probas, cues, labels, t = [], [], [], 0.0
    for i in range(n_trials):
        rest = i % 3 == 0
        label = 0 if rest else int(rng.integers(1, 4))
        rows = _episode(0, 26, 0.8)  # 6.5 s per trial
        if rest and i % spike_every == 0:
            rows[8:10] = _episode(1, 2, 0.95)  # a 0.5 s burst that must not select
        if not rest:
            rows[6:22] = _episode(label, 16, 0.9)  # 1.5 .. 5.5 s attending
        probas.append(rows)
        cues.append(t + HOP / 2)
        labels.append(CLASSES[label])
        t += 26 * HOP
    return _record(np.concatenate(probas)), TrialLayout(cues, labels, duration=5.0)


def test_dwell_fit_chooses_a_run_long_enough_to_skip_rest_bursts():
    rec, layout = _calibration()
    pol = DwellPolicy(ks=(1, 2, 3, 4, 30)).fit([rec], [layout])
    assert pol.k_ in (3, 4)  # 1-2 fire on the bursts, 30 never within a trial
    assert pol.calibration_["target_success"] == 1.0
    assert pol.calibration_["false_per_min"] == 0.0


def test_evidence_fit_picks_a_threshold_above_the_rest_bursts():
    rec, layout = _calibration()
    # with alpha = 1 the bursts reach a posterior of 0.96, the targets 0.999
    pol = EvidencePolicy(alphas=(1.0,), hazards=(0.03,), thresholds=(0.5, 0.9, 0.99, 0.9999),
                         releases=(0.5,)).fit([rec], [layout])
    assert pol.threshold_ == 0.99
    assert pol.calibration_["target_success"] == 1.0
    assert pol.operating_point() == {"alpha": 1.0, "hazard": 0.03, "threshold": 0.99,
                                     "release": 0.5}


def test_fit_respects_the_false_rate_cap_over_utility():
    rec, layout = _calibration()
    # a cap below anything the fast setting achieves forces the slow, quiet one
    pol = DwellPolicy(ks=(1, 3), false_cost=0.0, max_false_per_min=0.5).fit([rec], [layout])
    assert pol.k_ == 3


def test_trade_off_override_runs_another_threshold_without_refitting():
    rec, layout = _calibration()
    pol = EvidencePolicy(alphas=(1.0,), hazards=(0.03,), releases=(0.5,)).fit([rec], [layout])
    strict, _ = pol.run(rec, threshold=0.999999)
    loose, _ = pol.run(rec, threshold=0.5)
    assert loose.size > strict.size
    with pytest.raises(ValidationError, match="overrides"):
        pol.run(rec, nonsense=1)


def test_bad_input_is_named():
    rec, layout = _calibration()
    no_rest = TrialLayout(layout.cues[~layout.is_rest], layout.labels[~layout.is_rest])
    with pytest.raises(ValidationError, match="layouts.*rest"):
        EvidencePolicy().fit([rec], [no_rest])
    with pytest.raises(ValidationError, match="layouts"):
        EvidencePolicy().fit([rec], [])
    with pytest.raises(NotFittedError):
        EvidencePolicy().update([rec.decision(0)])
    without_rest = DecisionRecord(rec.times, rec.scores[:, 1:], rec.labels, rec.confident,
                                  CLASSES[1:])
    with pytest.raises(ValidationError, match="rest class"):
        EvidencePolicy().fit([without_rest], [layout])
    not_probabilities = DecisionRecord(rec.times, rec.scores * 3, rec.labels, rec.confident,
                                       CLASSES)
    with pytest.raises(ValidationError, match="probabilities"):
        EvidencePolicy().fit([not_probabilities], [layout])
    for bad in ({"alphas": (1.5,)}, {"hazards": (0.0,)}, {"thresholds": ()},
                {"releases": (1.0,)}):
        with pytest.raises(ValidationError, match=next(iter(bad))):
            EvidencePolicy(**bad).fit([rec], [layout])
    with pytest.raises(ValidationError, match="refractory"):
        DwellPolicy(refractory=0).fit([rec], [layout])
    with pytest.raises(ValidationError, match="ks"):
        DwellPolicy(ks=(0,)).fit([rec], [layout])
    pol = _fitted_evidence()
    with pytest.raises(ValidationError, match="decisions"):
        pol.update([Decision(13.0, np.array([0.5, 0.5]), 1.0, True)])


def test_void_clears_evidence_but_keeps_a_selected_class_disarmed():
    pol = _fitted_evidence()
    probas = np.concatenate([_episode(0, 8, 0.9), _episode(1, 20, 0.9)])
    decisions = _record(probas).decisions()
    first = pol.update(decisions)
    assert [c.label for c in first] == [13.0]
    pol.void()
    assert np.allclose(pol._stream.evidence(), 0.25)
    # still attending 13 Hz after the screen changed: no second selection of it
    later = _record(_episode(1, 20, 0.9), t0=decisions[-1].time).decisions()
    assert pol.update(later) == []
    assert math.isclose(first[0].evidence.sum(), 1.0)


def test_rearm_keeps_the_evidence_and_releases_a_selected_class():
    pol = _fitted_evidence()
    decisions = _record(np.concatenate([_episode(0, 8, 0.9), _episode(1, 20, 0.9)])).decisions()
    assert [c.label for c in pol.update(decisions)] == [13.0]
    later = _record(_episode(1, 8, 0.9), t0=decisions[-1].time).decisions()
    assert pol.update(later) == []  # still attending: disarmed, no second selection
    before = pol._stream.evidence().copy()
    pol.rearm()
    assert np.array_equal(pol._stream.evidence(), before)  # the evidence is kept
    assert before[1] > 0.9
    # the class is armed again and the refractory forgotten: the next decision selects
    more = _record(_episode(1, 1, 0.9), t0=later[-1].time).decisions()
    assert [c.label for c in pol.update(more)] == [13.0]


def test_rearm_keeps_rest_evidence_where_reset_starts_uniform():
    # minutes of rest, a rearm, then a short burst of stimulus-like decisions: from the
    # kept rest evidence the burst does not select; from a uniform start (reset) it does
    burst = _episode(1, 3, 0.9)
    for restart, selects in (("rearm", False), ("reset", True)):
        pol = _fitted_evidence(hazards=(0.01,))
        rest = _record(_episode(0, 200, 0.9)).decisions()
        assert pol.update(rest) == []
        getattr(pol, restart)()
        if restart == "reset":
            rest = []
        out = pol.update(_record(burst, t0=rest[-1].time if rest else 0.0).decisions())
        assert bool(out) is selects, restart


def test_dwell_rearm_forgets_the_refractory_time():
    rec = _record(np.concatenate([_episode(0, 8, 0.9), _episode(1, 24, 0.9)]))
    layout = TrialLayout([0.25, 2.25], [0.0, 13.0], duration=5.0)
    pol = DwellPolicy(ks=(2,), refractory=30.0).fit([rec], [layout])
    decisions = _record(_episode(1, 6, 0.9)).decisions()
    assert len(pol.update(decisions[:2])) == 1
    assert pol.update(decisions[2:4]) == []  # inside the 30 s refractory time
    pol.rearm()
    assert len(pol.update(decisions[4:6])) == 1


def test_reset_starts_a_new_stream():
    pol = _fitted_evidence()
    decisions = _record(np.concatenate([_episode(0, 8, 0.9), _episode(1, 20, 0.9)])).decisions()
    first = pol.update(decisions)
    pol.reset()  # a new stream from time 0: the same decisions select the same way
    assert [(c.label, c.time) for c in pol.update(decisions)] == [
        (c.label, c.time) for c in first]


def test_rearm_resets_a_policy_whose_runner_cannot_rearm():
    class _Runner:  # a third-party runner without rearm()
        def void(self):
            pass

    pol = _fitted_evidence()
    pol.update(_record(_episode(0, 4, 0.9)).decisions())
    pol._stream = _Runner()
    pol.rearm()  # falls back to reset: a new stream, not an AttributeError
    assert pol._stream is None
    # and a fresh policy that has not streamed yet has nothing to rearm
    fresh = _fitted_evidence()
    fresh.rearm()
    assert getattr(fresh, "_stream", None) is None


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), at=st.integers(1, 150))
def test_rearm_never_changes_the_evidence_and_never_delays_a_selection(seed, at):
    rng = np.random.default_rng(seed)
    states = np.repeat(rng.integers(0, 4, 12), 16)
    probas = np.array([rng.dirichlet(np.where(np.arange(4) == s, 8.0, 1.0)) for s in states])
    decisions = _record(probas).decisions()
    plain = _fitted_evidence(alphas=(0.8,), thresholds=(0.8,), min_threshold=None)
    rearmed = _fitted_evidence(alphas=(0.8,), thresholds=(0.8,), min_threshold=None)
    before = plain.update(decisions[:at])
    assert [c.time for c in rearmed.update(decisions[:at])] == [c.time for c in before]
    rearmed.rearm()
    assert np.array_equal(rearmed._stream.evidence(), plain._stream.evidence())
    a = plain.update(decisions[at:])
    b = rearmed.update(decisions[at:])
    # the same posterior path, so the rearmed policy (every class armed, no refractory)
    # selects first no later than the plain one
    assert np.array_equal(rearmed._stream.evidence(), plain._stream.evidence())
    if a:
        assert b and b[0].time <= a[0].time
