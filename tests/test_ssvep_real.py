"""Issue 13's SSVEP figures, measured on ssvep-exo with the pseudo-online protocol.

Leave one session out within subject (subjects 01-08, subject 08 session 1 excluded),
held-out trials cut [cue - 1.5 s, cue + 5 s] and streamed in a seeded shuffled order in
chunks of 32 samples, each trial scored by the last decision at or before cue + t (see
bcicore.evaluation.trials). Each detector is streamed once per held-out session and scored
at every time from that one stream (a module-scoped cache), so the file runs each
evaluation once. The targets are asserted as such; measured (docs/results/ssvep.json):
88.3 % and 75.4 % (4 classes, at 4 s and 2 s), 92.7 % (3 classes): the 4-class margins are
1.5 and 2 trials of 512.
"""

from __future__ import annotations

import numpy as np
import pytest

import bcicore.plugins as plugins
from bcicore.evaluation.trials import evaluate_trials
from bcicore.io.datasets import EXO_FREQS, load_ssvep_exo

pytestmark = pytest.mark.data

SUBJECTS = range(1, 9)
_cache: dict = {}


def _results(name, fit, score_at=(4.0,), **params):
    key = (name, fit, score_at, tuple(sorted(params.items())))
    if key not in _cache:
        if "sessions" not in _cache:
            _cache["sessions"] = {s: load_ssvep_exo(s) for s in SUBJECTS}
        _cache[key] = [evaluate_trials(
            lambda: plugins.create("detector", name, sfreq=256.0, freqs=EXO_FREQS, **params),
            _cache["sessions"][s], fit=fit, score_at=score_at) for s in SUBJECTS]
    return _cache[key]


def _mean(results, at=4.0, targets_only=False):
    per_subject = [r.accuracy(targets_only=targets_only, at=at) for r in results]
    return float(np.mean(per_subject)), per_subject


@pytest.mark.slow
def test_calibrated_detector_4_class_at_cue_plus_4_s_and_2_s(ssvep_exo_path):
    results = _results("ssvep-cca-lr", True, score_at=(2.0, 4.0))
    at4, per4 = _mean(results, 4.0)
    at2, per2 = _mean(results, 2.0)
    assert len(results) == 8 and all(len(r.trials) == 64 for r in results)
    assert at4 >= 0.88, per4
    assert at2 >= 0.75, per2
    assert at2 < at4  # the later decision has more evidence


def test_training_free_detector_3_class_reaches_90_percent(ssvep_exo_path):
    mean, per_subject = _mean(_results("ssvep-tdcca", False), targets_only=True)
    assert mean >= 0.90, per_subject
    # the previous default (one 4 s window, no adaptation) is clearly lower: the gain
    # comes from the design, not from this run
    before, _ = _mean(_results("ssvep-tdcca", False, window=4.0, adapt=False),
                      targets_only=True)
    assert before < mean - 0.04


def test_seed_welch_detector_is_far_below_the_better_ones(ssvep_exo_path):
    # the seed's method at Oz: the 1/f background biases it toward 13 Hz (NOTES.md)
    mean, _ = _mean(_results("ssvep-welch", False, channels=(0,)), targets_only=True)
    assert 0.34 < mean < 0.70
