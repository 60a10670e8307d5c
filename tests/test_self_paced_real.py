"""Issue 11's self-paced figure, measured on the continuous ssvep-exo recordings.

Within subject, leave one session out: every held-out session is streamed from its first
sample to its last through ``ssvep-cca-lr`` (2 s window) fitted on the other session, and
the ``evidence`` policy whose parameters were chosen on 8-fold out-of-fold decision
streams of that training session only. A target trial succeeds when the first selection
in [cue + 1 s, cue + 5 s] is its stimulus (grace = the policy's refractory time, 1 s);
selections inside rest trials [cue, cue + 5 s] are false selections. Every trial counts.
"""

from __future__ import annotations

import numpy as np
import pytest

import bcicore.plugins as plugins
from bcicore.evaluation.selfpaced import evaluate_self_paced, summarize_subject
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


@pytest.mark.slow
def test_self_paced_evidence_policy_reaches_70_percent_at_under_2_false_per_min(
        ssvep_exo_path):
    def detector():
        return plugins.create("detector", "ssvep-cca-lr", sfreq=256.0, freqs=EXO_FREQS,
                              window=2.0)

    per_subject = []
    for subject in range(1, 9):
        results = evaluate_self_paced(detector,
                                      lambda: plugins.create("selection", "evidence"),
                                      load_ssvep_exo(subject, path=ssvep_exo_path))
        assert all(r.operating_point["threshold"] < 1 for r in results)
        per_subject.append(summarize_subject(results))
    assert sum(s["n_target"] for s in per_subject) == 8 * 2 * 24  # every trial counted
    success = np.mean([s["target_success"] for s in per_subject])
    false = np.mean([s["false_per_min"] for s in per_subject])
    report = [(round(s["target_success"], 3), round(s["false_per_min"], 2))
              for s in per_subject]
    assert success >= 0.70, report
    assert false <= 2.0, report
