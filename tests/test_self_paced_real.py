"""Issue 11 and 22: self-paced figures measured on the continuous ssvep-exo recordings.

Within subject, leave one session out: every held-out session is streamed from its first
sample to its last through ``ssvep-cca-lr`` (2 s window) fitted on the other session, and
the ``evidence`` policy whose parameters were chosen on 8-fold out-of-fold decision
streams of that training session only. A target trial succeeds when the first selection
in [cue + 1 s, cue + 5 s] is its stimulus (grace = the policy's refractory time, 1 s);
selections inside rest trials [cue, cue + 5 s] are false selections. Every trial counts.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import bcicore.plugins as plugins
from bcicore.evaluation.selfpaced import (
    choose_leave_one_subject_out,
    score_streams,
    session_streams,
    summarize_subject,
)
from bcicore.evaluation.split import leave_one_session_out
from bcicore.io.datasets import EXO_FREQS, load_ssvep_exo

pytestmark = pytest.mark.data


def test_real_eeg_user_selects_from_spliced_held_out_sessions(ssvep_exo_path):
    from bcicore.simulate.stream_users import real_eeg_stream_selector

    sessions = load_ssvep_exo(3, path=ssvep_exo_path)
    sel = real_eeg_stream_selector(sessions, calibration=1, n_folds=4, random_state=0)
    assert "session(s) [2]" in sel.source.name  # the calibration session is never streamed
    rng = np.random.default_rng(1)
    right = 0
    for _ in range(24):
        target = int(rng.integers(3))
        sel.reset()
        for _ in range(60):  # up to 6 s
            s = sel.step(target, 3, 0.1)
            if s is not None:
                right += s.index == target
                break
        for _ in range(20):  # 2 s of rest between selections
            sel.step(None, 3, 0.1)
    # subject 03 is among the clearest: most attempts select what the user attends
    assert right >= 16, right


def _detector():
    # the self-paced configuration: the evidence policy accumulates, not the detector
    return plugins.create("detector", "ssvep-cca-lr", sfreq=256.0, freqs=EXO_FREQS,
                          window=2.0, accumulate=False)


def _evidence(**params):
    return lambda: plugins.create("selection", "evidence", **params)


def test_operating_point_is_bounded_and_adapted_on_a_real_subject(ssvep_exo_path):
    sessions = load_ssvep_exo(3, path=ssvep_exo_path)
    streams = session_streams(_detector, [sessions[0]], sessions[1])
    res = score_streams(streams, _evidence())
    cal = res.calibration
    # 40 s of calibration rest: the 70 % upper bound passes 2/min only without a false one
    assert cal["rest_s"] == 40.0 and cal["n_false"] == 0
    assert cal["false_bound_per_min"] <= 2.0
    theta = res.operating_point["threshold"]
    assert math.log(theta / (1 - theta)) >= cal["rest_peak_log_odds"] - 1e-9  # margin 0
    assert theta >= 0.98  # the floor
    assert res.operating_point["release"] == 0.5
    assert cal["n_extra"] <= 0.25 * cal["n_target"]
    # subject 03 is among the clearest: the bounded point still selects most trials
    assert res.score.target_success >= 0.8 and res.score.false_per_min <= 2.0
    assert res.score.n_extra <= 6
    adapted = score_streams(streams, _evidence(), adapt_rest_trials=4)
    assert adapted.score.rest_seconds == 20.0  # the 4 adapting rest trials are not scored
    assert adapted.operating_point["threshold"] >= theta


# the candidates of examples/self_paced_ssvep.py: rest_margin x min_threshold
CANDIDATES = [(m, f) for m in (0.0, 0.5, 1.25, 2.0) for f in (None, 0.9, 0.95, 0.98)]


@pytest.mark.slow
def test_self_paced_nested_and_leave_one_subject_out_figures(ssvep_exo_path):
    nested, candidates = [], {c: {} for c in CANDIDATES}
    for subject in range(1, 9):
        streams = leave_one_session_out(
            load_ssvep_exo(subject, path=ssvep_exo_path),
            lambda train, test: session_streams(_detector, train, test))
        for m, f in CANDIDATES:
            results = [score_streams(st, _evidence(rest_margin=m, min_threshold=f))
                       for st in streams]
            assert all(r.operating_point["threshold"] < 1 for r in results)
            candidates[(m, f)][subject] = summarize_subject(results)
        nested.append(candidates[(0.0, 0.98)][subject])  # the default
    assert sum(s["n_target"] for s in nested) == 8 * 2 * 24  # every trial counted
    success = np.mean([s["target_success"] for s in nested])
    false = np.mean([s["false_per_min"] for s in nested])
    report = [(round(s["target_success"], 3), round(s["false_per_min"], 2)) for s in nested]
    assert success >= 0.80, report
    assert false <= 1.0, report
    assert max(s["false_per_min"] for s in nested) <= 2.0, report
    # the example's rule: one standard error, the a-priori order wider margin, higher floor
    chosen = choose_leave_one_subject_out(candidates,
                                          conservative=lambda c: (c[0], c[1] or 0.0))
    loso = [candidates[chosen[s]][s] for s in range(1, 9)]
    loso_success = np.mean([s["target_success"] for s in loso])
    loso_false = np.mean([s["false_per_min"] for s in loso])
    report = [(chosen[s], round(p["target_success"], 3), round(p["false_per_min"], 2))
              for s, p in zip(range(1, 9), loso)]
    # issue 22's targets, leave one subject out (docs/results/self_paced.json: 82.0 % at
    # 0.56 / min, worst subject 1.50)
    assert loso_false <= 1.0, report
    assert loso_success >= 0.80, report
    assert max(p["false_per_min"] for p in loso) <= 2.0, report
