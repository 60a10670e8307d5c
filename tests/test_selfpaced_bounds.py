"""Operating points that carry over (issue 22): the false rate bounded by a Poisson upper
confidence bound, the rest margin and its adaptation to a new session, the extra-selection
rule, per-subject intervals and the leave-one-subject-out choice of a design."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import bcicore.plugins as plugins
from bcicore.errors import NotFittedError, ValidationError
from bcicore.evaluation.selfpaced import (
    choose_leave_one_subject_out,
    proportion_interval,
    rate_interval,
    score_streams,
    session_streams,
)
from bcicore.protocols import Decision
from bcicore.simulate.attention import SyntheticSSVEPStream, attention_session
from bcicore.stream.policies import THRESHOLDS, EvidencePolicy, poisson_rate_upper
from bcicore.stream.records import DecisionRecord, TrialLayout

CLASSES = np.array([0.0, 13.0, 17.0, 21.0])
HOP = 0.25


def _record(probas, t0=0.0):
    probas = np.asarray(probas, dtype=np.float64)
    times = t0 + HOP * np.arange(1, len(probas) + 1)
    best = probas.argmax(axis=1)
    labels = np.where(best == 0, np.nan, CLASSES[best])
    return DecisionRecord(times, probas, labels, probas.max(axis=1) >= 0.6, CLASSES)


def _episode(label_index, n, p):
    rows = np.full((n, 4), (1 - p) / 3)
    rows[:, label_index] = p
    return rows


def _calibration(n_trials=24, burst=0.95, burst_len=2, seed=0):
    """Rest trials with one confident 13 Hz burst each, target trials with long runs."""
    rng = np.random.default_rng(seed)
    probas, cues, labels, t = [], [], [], 0.0
    for i in range(n_trials):
        rest = i % 3 == 0
        label = 0 if rest else int(rng.integers(1, 4))
        rows = _episode(0, 26, 0.8)
        if rest:
            rows[8:8 + burst_len] = _episode(1, burst_len, burst)
        else:
            rows[6:22] = _episode(label, 16, 0.9)
        probas.append(rows)
        cues.append(t + HOP / 2)
        labels.append(CLASSES[label])
        t += 26 * HOP
    return _record(np.concatenate(probas)), TrialLayout(cues, labels, duration=5.0)


# ---------------------------------------------------------------------------------------
# the Poisson bound

def test_poisson_upper_bound_known_values():
    # no event in one minute: -ln(1 - c) events per minute
    assert poisson_rate_upper(0, 60.0, 0.95) == pytest.approx(-math.log(0.05), rel=1e-9)
    assert poisson_rate_upper(0, 40.0, 0.7) == pytest.approx(-math.log(0.3) * 1.5, rel=1e-9)
    # 1 event in 60 s at 95 %: 4.7439 (tables of the exact Poisson limits)
    assert poisson_rate_upper(1, 60.0, 0.95) == pytest.approx(4.7439, abs=1e-3)
    np.testing.assert_allclose(poisson_rate_upper([0, 1], [60.0, 60.0], 0.95),
                               [2.9957, 4.7439], atol=1e-3)


@settings(max_examples=60, deadline=None)
@given(n=st.integers(0, 200), seconds=st.floats(1.0, 1e4),
       confidence=st.floats(0.5, 0.999))
def test_poisson_upper_bound_exceeds_the_estimate_and_orders(n, seconds, confidence):
    up = float(poisson_rate_upper(n, seconds, confidence))
    assert up > 60.0 * n / seconds
    assert float(poisson_rate_upper(n + 1, seconds, confidence)) > up
    assert float(poisson_rate_upper(n, 2 * seconds, confidence)) < up
    assert float(poisson_rate_upper(n, seconds, min(confidence + 5e-4, 0.9995))) >= up


@pytest.mark.parametrize("rate_per_min", [0.5, 2.0, 6.0])
def test_poisson_upper_bound_covers_the_true_rate(rate_per_min):
    # 40 s of rest as in one ssvep-exo session; coverage of the one-sided 70 % bound
    rng = np.random.default_rng(int(rate_per_min * 10))
    counts = rng.poisson(rate_per_min * 40.0 / 60.0, size=20_000)
    covered = np.mean(poisson_rate_upper(counts, 40.0, 0.7) >= rate_per_min)
    assert covered >= 0.70 - 0.01, covered


def test_poisson_bound_and_intervals_bad_input_named():
    for bad in (0.0, 1.0, 1.5, "a", None, float("nan")):
        with pytest.raises(ValidationError, match="confidence"):
            poisson_rate_upper(1, 60.0, bad)
    with pytest.raises(ValidationError, match="n_events"):
        poisson_rate_upper(-1, 60.0, 0.9)
    with pytest.raises(ValidationError, match="n_events"):
        poisson_rate_upper(1.5, 60.0, 0.9)
    with pytest.raises(ValidationError, match="seconds"):
        poisson_rate_upper(1, 0.0, 0.9)
    with pytest.raises(ValidationError, match="n_events"):
        rate_interval(-2, 60.0)
    with pytest.raises(ValidationError, match="seconds"):
        rate_interval(2, -1.0)
    with pytest.raises(ValidationError, match="level"):
        rate_interval(2, 60.0, level=1.0)
    with pytest.raises(ValidationError, match="k"):
        proportion_interval(5, 4)
    with pytest.raises(ValidationError, match="n"):
        proportion_interval(0, 0)


def test_intervals_known_values_and_cover_the_estimate():
    lo, hi = rate_interval(0, 80.0)
    assert lo == 0.0 and hi == pytest.approx(-math.log(0.025) * 0.75, rel=1e-9)
    lo, hi = rate_interval(3, 80.0)
    assert lo < 2.25 < hi
    # Clopper-Pearson 40 / 48: [0.6977, 0.9254]
    lo, hi = proportion_interval(40, 48)
    assert lo == pytest.approx(0.6977, abs=5e-4) and hi == pytest.approx(0.9254, abs=5e-4)
    assert proportion_interval(48, 48)[1] == 1.0 and proportion_interval(0, 48)[0] == 0.0


# ---------------------------------------------------------------------------------------
# fit with the bound, the margin and the extra rule

def test_the_upper_bound_refuses_a_setting_the_point_estimate_accepts():
    rec, layout = _calibration()  # 8 rest trials = 40 s, one burst each
    grid = {"alphas": (1.0,), "hazards": (0.03,), "thresholds": (0.9, 0.99999),
            "releases": (0.5,), "rest_margin": None, "false_cost": 0.0,
            "min_threshold": None}
    point = EvidencePolicy(false_confidence=None, max_false_per_min=20.0, **grid).fit(
        [rec], [layout])
    assert point.threshold_ == 0.9 and point.calibration_["n_false"] == 8  # 12 / min
    bounded = EvidencePolicy(false_confidence=0.7, max_false_per_min=20.0, **grid).fit(
        [rec], [layout])
    # 8 false in 40 s: the 70 % bound is 15.4 / min, under 20 / min: still feasible
    assert bounded.threshold_ == 0.9
    capped = EvidencePolicy(false_confidence=0.7, max_false_per_min=14.0, **grid).fit(
        [rec], [layout])
    assert capped.threshold_ == 0.99999  # the point estimate (12) would have passed 14
    assert capped.calibration_["false_bound_per_min"] == pytest.approx(
        float(poisson_rate_upper(0, 40.0, 0.7)))


def test_the_threshold_clears_the_calibration_rest_evidence_by_the_margin():
    rec, layout = _calibration(burst=0.93, burst_len=2)
    top = math.log(THRESHOLDS[-1] / (1 - THRESHOLDS[-1]))
    for margin in (0.0, 1.0, 2.5, 20.0):
        pol = EvidencePolicy(alphas=(1.0,), hazards=(0.03,), releases=(0.5,),
                             rest_margin=margin, false_confidence=None,
                             min_threshold=None).fit([rec], [layout])
        logit = math.log(pol.threshold_ / (1 - pol.threshold_))
        if pol.rest_peak_ + margin <= top:
            assert logit >= pol.rest_peak_ + margin - 1e-9
        else:  # no threshold clears it: the one that clears the rest evidence by the most
            assert pol.threshold_ == THRESHOLDS[-1]
        # the bursts reach a posterior above 0.9, below what the attended trials reach
        assert math.log(9.0) < pol.rest_peak_ < top
    loose = EvidencePolicy(alphas=(1.0,), hazards=(0.03,), releases=(0.5,), rest_margin=None,
                           false_confidence=None, min_threshold=None).fit([rec], [layout])
    assert loose.threshold_ < pol.threshold_


def test_the_extra_rule_refuses_repeated_selections_in_a_trial():
    rec, layout = _calibration()
    grid = {"alphas": (1.0,), "hazards": (0.03,), "thresholds": (0.99,),
            "rest_margin": None}
    repeat = EvidencePolicy(releases=(None,), max_extra_per_trial=None, **grid).fit(
        [rec], [layout])
    assert repeat.calibration_["n_extra"] > 0  # 4 s of attention, refractory 1 s
    once = EvidencePolicy(releases=(None, 0.5), max_extra_per_trial=0.0, **grid).fit(
        [rec], [layout])
    assert once.release_ == 0.5 and once.calibration_["n_extra"] == 0


def test_new_parameters_bad_input_named():
    rec, layout = _calibration()
    for bad in ({"false_confidence": 1.0}, {"false_confidence": 0.0},
                {"false_confidence": "high"}, {"max_extra_per_trial": -1},
                {"max_extra_per_trial": "x"}, {"rest_margin": -0.5},
                {"rest_margin": float("nan")}, {"min_threshold": 1.0},
                {"min_threshold": -0.1}, {"min_threshold": "high"}):
        name = next(iter(bad))
        with pytest.raises(ValidationError, match=name):
            EvidencePolicy(**bad).fit([rec], [layout])
    with pytest.raises(ValidationError, match="min_threshold.*largest of thresholds"):
        EvidencePolicy(thresholds=(0.7, 0.8), min_threshold=0.9).fit([rec], [layout])
    with pytest.raises(ValidationError, match="false_confidence"):
        plugins.create("selection", "dwell", false_confidence=2).fit([rec], [layout])


def test_fit_never_goes_below_the_floor():
    rec, layout = _calibration()
    free = EvidencePolicy(alphas=(1.0,), hazards=(0.03,), rest_margin=None,
                          false_confidence=None, min_threshold=None).fit([rec], [layout])
    assert free.threshold_ < 0.99
    for floor in (0.99, 0.999):
        pol = EvidencePolicy(alphas=(1.0,), hazards=(0.03,), rest_margin=None,
                             false_confidence=None, min_threshold=floor).fit([rec], [layout])
        assert pol.threshold_ >= floor
        assert pol.threshold_ == min(t for t in THRESHOLDS if t >= floor)


# ---------------------------------------------------------------------------------------
# the rest model adapted to the new session

def _fitted(**kw):
    rec, layout = _calibration()
    params = {"alphas": (1.0,), "hazards": (0.03,), "releases": (0.5,), "rest_margin": 1.0,
              "min_threshold": None}
    params.update(kw)
    return EvidencePolicy(**params).fit([rec], [layout])


def test_adapt_rest_raises_the_threshold_above_new_rest_bursts_and_never_lowers_it():
    pol = _fitted()
    fitted = pol.threshold_
    quiet = _record(_episode(0, 40, 0.9))
    assert pol.adapt_rest(quiet) == fitted  # quieter rest: nothing changes
    # a new session whose rest shows longer bursts than the calibration's
    noisy = np.concatenate([_episode(0, 10, 0.8), _episode(2, 3, 0.95), _episode(0, 10, 0.8)])
    before, _ = pol.run(_record(noisy))
    assert before.size >= 1  # the fitted threshold selects on this rest
    raised = pol.adapt_rest(_record(noisy).decisions())
    assert raised > fitted and pol.fit_threshold_ == fitted
    logit = math.log(raised / (1 - raised))
    # rest_margin above the new rest evidence, but never above what the attended class
    # reached in half of the calibration's target trials (the user must still select)
    ceiling = min(pol.target_peak_, math.log(THRESHOLDS[-1] / (1 - THRESHOLDS[-1])))
    assert logit == pytest.approx(min(pol.rest_peak_ + 1.0, ceiling), abs=1e-9)
    assert pol.calibration_["target_peak_log_odds"] == pol.target_peak_
    after, _ = pol.run(_record(noisy))
    assert after.size == 0  # the same rest no longer selects
    assert pol.adapt_rest(quiet) == raised  # calls accumulate, never lower
    # an attended stimulus is still selected at the raised threshold
    times, labels = pol.run(_record(np.concatenate([_episode(0, 8, 0.8),
                                                    _episode(3, 24, 0.99)])))
    assert labels.tolist() == [21.0]


def test_adapt_rest_never_raises_the_threshold_beyond_the_attended_evidence():
    pol = _fitted()
    # rest that looks like attention for 10 s: the threshold stops at the target peak
    pol.adapt_rest(_record(_episode(2, 40, 0.97)))
    assert pol.threshold_ == pytest.approx(1 / (1 + math.exp(-pol.target_peak_)))
    rec, layout = _calibration()
    times, labels = pol.run(rec)
    assert times.size >= 1  # the calibration's looks still select


def test_adapt_rest_applies_to_a_running_stream():
    burst = np.concatenate([_episode(0, 8, 0.8), _episode(1, 3, 0.95), _episode(0, 8, 0.8)])
    target = _record(burst)
    head, tail = target.decisions()[:4], target.decisions()[4:]
    plain = _fitted()
    assert len(plain.update(head) + plain.update(tail)) == 1  # the fitted threshold fires
    pol = _fitted()
    pol.update(head)
    pol.adapt_rest(_record(burst, t0=-100.0))  # the same burst seen at known rest
    streamed = pol.update(tail)
    fresh, _ = pol.run(target)
    assert len(streamed) == fresh.size == 0


def test_adapt_rest_bad_input_named():
    with pytest.raises(NotFittedError):
        EvidencePolicy().adapt_rest(_record(_episode(0, 4, 0.9)))
    pol = _fitted()
    for bad in ([], "rest", [1, 2], None):
        with pytest.raises(ValidationError, match="decisions"):
            pol.adapt_rest(bad)
    other = DecisionRecord(np.array([0.25]), np.array([[0.5, 0.5]]), np.array([np.nan]),
                           np.array([False]), np.array([0.0, 13.0]))
    with pytest.raises(ValidationError, match="decisions"):
        pol.adapt_rest(other)
    with pytest.raises(ValidationError, match="scores"):
        pol.adapt_rest([Decision(13.0, np.array([0.5, 0.5]), 1.0, True)])


# ---------------------------------------------------------------------------------------
# evaluation: the held-out session's first rest trials, leave one subject out

def _sessions():
    stream = SyntheticSSVEPStream((13.0, 17.0, 21.0), snr=0.6, random_state=0)
    return [attention_session(stream, n_per_class=4, session=k, random_state=k)
            for k in (1, 2)]


def test_adapted_rest_trials_leave_the_score():
    train, test = _sessions()

    def detector():
        return plugins.create("detector", "ssvep-cca-lr", sfreq=256.0,
                              freqs=(13.0, 17.0, 21.0), window=2.0, accumulate=False)

    streams = session_streams(detector, [train], test, n_folds=2)
    plain = score_streams(streams, lambda: plugins.create("selection", "evidence"))
    adapted = score_streams(streams, lambda: plugins.create("selection", "evidence"),
                            adapt_rest_trials=2)
    n_rest = int(streams.layout.is_rest.sum())
    assert plain.score.rest_seconds == 5.0 * n_rest
    assert adapted.score.rest_seconds == 5.0 * (n_rest - 2)
    assert adapted.score.n_target == plain.score.n_target
    assert adapted.operating_point["threshold"] >= plain.operating_point["threshold"]
    for bad in (n_rest, -1, 1.5):
        with pytest.raises(ValidationError, match="adapt_rest_trials"):
            score_streams(streams, lambda: plugins.create("selection", "evidence"),
                          adapt_rest_trials=bad)
    with pytest.raises(ValidationError, match="adapt_rest_trials"):
        score_streams(streams, lambda: plugins.create("selection", "dwell"),
                      adapt_rest_trials=1)


def _summary(success, false):
    return {"target_success": success, "false_per_min": false}


def test_leave_one_subject_out_chooses_on_the_other_subjects():
    summaries = {
        "loose": {1: _summary(0.9, 3.0), 2: _summary(0.9, 0.5), 3: _summary(0.9, 0.5)},
        "tight": {1: _summary(0.7, 0.0), 2: _summary(0.8, 0.0), 3: _summary(0.8, 0.0)},
    }
    chosen = choose_leave_one_subject_out(summaries)
    # subject 1's own 3.0 / min does not count for subject 1; it does for the others
    assert chosen == {1: "loose", 2: "tight", 3: "tight"}
    # none qualifies: the lowest worst-subject false rate
    worse = {"a": {1: _summary(1.0, 5.0), 2: _summary(1.0, 5.0), 3: _summary(1.0, 5.0)},
             "b": {1: _summary(0.1, 3.0), 2: _summary(0.1, 3.0), 3: _summary(0.1, 3.0)}}
    assert set(choose_leave_one_subject_out(worse).values()) == {"b"}


def test_leave_one_subject_out_prefers_the_safer_of_candidates_it_cannot_tell_apart():
    # "safe" is 0.01 below "best" on average but not on every subject (paired differences
    # +0.1, -0.08, +0.1, -0.08, ...: far inside one standard error) and has fewer false
    # selections: chosen. "worse" is 0.1 below on every subject: never, however safe.
    subjects = range(1, 10)
    best = {s: _summary(0.8, 1.0) for s in subjects}
    safe = {s: _summary(0.7 if s % 2 else 0.88, 0.25) for s in subjects}
    worse = {s: _summary(0.7, 0.0) for s in subjects}
    summaries = {"best": best, "safe": safe, "worse": worse}
    assert set(choose_leave_one_subject_out(summaries).values()) == {"safe"}
    # k = 0: the highest mean success, as before the rule
    assert set(choose_leave_one_subject_out(summaries, within_se=0).values()) == {"best"}
    # without "safe", the consistently lower "worse" loses to "best" for every subject
    del summaries["safe"]
    assert set(choose_leave_one_subject_out(summaries).values()) == {"best"}
    # a difference the same on every subject has no spread: certain, whatever k is
    assert set(choose_leave_one_subject_out(summaries, within_se=1e6).values()) == {"best"}


def test_leave_one_subject_out_breaks_a_tie_by_the_a_priori_order_not_by_noise():
    # the development data's case (S02 left out): two designs with the same success on
    # the other subjects; the looser one happened to make one false selection fewer there
    subjects = range(1, 8)
    loose = {s: _summary(0.8, 0.0 if s == 1 else 0.75) for s in subjects}
    strict = {s: _summary(0.8, 0.75) for s in subjects}
    summaries = {"loose": loose, "strict": strict}
    assert set(choose_leave_one_subject_out(summaries).values()) == {"loose"}
    order = {"loose": 0, "strict": 1}.__getitem__
    picked = choose_leave_one_subject_out(summaries, conservative=order)
    assert set(picked.values()) == {"strict"}
    # the a-priori order never takes a design whose success is clearly lower
    strict_lower = {s: _summary(0.7, 0.0) for s in subjects}
    picked = choose_leave_one_subject_out({"loose": loose, "strict": strict_lower},
                                          conservative=order)
    assert set(picked.values()) == {"loose"}


@settings(max_examples=40, deadline=None)
@given(values=st.lists(st.tuples(st.floats(0, 1), st.floats(0, 4)), min_size=12,
                       max_size=12),
       own=st.tuples(st.floats(0, 1), st.floats(0, 4), st.floats(0, 1), st.floats(0, 4)))
def test_a_subjects_own_results_never_change_its_choice(values, own):
    subjects = [1, 2, 3, 4]
    cands = ["a", "b", "c"]
    summaries = {c: {s: _summary(*values[3 * i + j]) for j, s in enumerate(subjects[:3])}
                 for i, c in enumerate(cands)}
    for c in cands:
        summaries[c][4] = _summary(own[0], own[1])
    first = choose_leave_one_subject_out(summaries)[4]
    for c in cands:
        summaries[c][4] = _summary(own[2], own[3])
    assert choose_leave_one_subject_out(summaries)[4] == first


def test_leave_one_subject_out_bad_input_named():
    good = {"a": {1: _summary(1, 0), 2: _summary(1, 0)}}
    with pytest.raises(ValidationError, match="summaries"):
        choose_leave_one_subject_out({})
    with pytest.raises(ValidationError, match="summaries"):
        choose_leave_one_subject_out({"a": {1: _summary(1, 0)}})
    with pytest.raises(ValidationError, match="summaries"):
        choose_leave_one_subject_out({**good, "b": {1: _summary(1, 0)}})
    with pytest.raises(ValidationError, match="max_false_per_min"):
        choose_leave_one_subject_out(good, max_false_per_min=0)
    with pytest.raises(ValidationError, match="max_subject_false_per_min"):
        choose_leave_one_subject_out(good, max_subject_false_per_min="2")
    with pytest.raises(ValidationError, match="within_se"):
        choose_leave_one_subject_out(good, within_se=-1)
