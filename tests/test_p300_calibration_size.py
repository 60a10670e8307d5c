"""AUC against the number of calibration characters (bcicore.p300.calibration_size), and
several runs of one subject evaluated as one subject."""

from __future__ import annotations

from math import comb

import numpy as np
import pytest

import bcicore.plugins as plugins
from bcicore.errors import ValidationError
from bcicore.p300 import CalibrationSizeCurve, auc_by_calibration_size
from bcicore.p300.evaluation import grouped_cv_auc, runs_as_subject
from bcicore.simulate import p300_session


def _lda(sfreq: float = 250.0):
    return plugins.create("classifier", "st-lda", sfreq=sfreq)


@pytest.fixture(scope="module")
def session():
    # 10 characters -> 8 training characters in every one of the 5 folds
    s = p300_session(10, n_repetitions=3, amplitude=0.5, random_state=1)
    X, y = s.epochs()
    return X, y, np.asarray(s.groups)


def test_all_training_characters_give_the_grouped_cv_figure(session):
    X, y, g = session
    curve = auc_by_calibration_size(_lda(), X, y, g, sizes=(8,))
    np.testing.assert_allclose(curve.fold_auc[0], grouped_cv_auc(_lda(), X, y, g),
                               rtol=0, atol=1e-12)
    assert curve.n_subsets.tolist() == [[1] * 5]
    assert curve.n_epochs[0] == pytest.approx(len(y) * 8 / 10)


def test_more_calibration_gives_a_better_auc_on_simulated_eeg(session):
    X, y, g = session
    curve = auc_by_calibration_size(_lda(), X, y, g, sizes=(1, 2, 8), max_subsets=4)
    # measured 0.703 / 0.718 / 0.796: all eight characters well above one or two
    assert curve.auc[2] > curve.auc[0] + 0.05
    assert curve.auc[2] > curve.auc[1] + 0.04
    assert curve.gain_per_doubling() > 0.0
    assert curve.sizes == (1, 2, 8)


def test_subsets_are_all_of_them_or_a_seeded_sample(session):
    X, y, g = session
    a = auc_by_calibration_size(_lda(), X, y, g, sizes=(1, 7), max_subsets=5,
                                random_state=3)
    b = auc_by_calibration_size(_lda(), X, y, g, sizes=(1, 7), max_subsets=5,
                                random_state=3)
    # 8 singletons > 5: a sample of 5; C(8, 7) = 8 > 5: a sample too
    assert a.n_subsets.tolist() == [[5] * 5, [5] * 5]
    np.testing.assert_array_equal(a.fold_auc, b.fold_auc)
    c = auc_by_calibration_size(_lda(), X, y, g, sizes=(7,), max_subsets=comb(8, 7))
    assert c.n_subsets.tolist() == [[8] * 5]
    assert c.n_epochs[0] == pytest.approx(len(y) * 7 / 10)


def test_default_sizes_run_up_to_the_fewest_training_characters():
    s = p300_session(7, n_repetitions=2, amplitude=0.8, random_state=2)
    X, y = s.epochs()
    g = np.asarray(s.groups)
    # 7 characters in 5 folds: two folds hold out 2, so the fewest training set is 5
    curve = auc_by_calibration_size(_lda(), X, y, g, max_subsets=1)
    assert curve.sizes == (1, 2, 3, 4, 5)
    assert np.all((curve.auc > 0.5) & (curve.auc <= 1.0))


def _curve(sizes, auc):
    auc = np.asarray(auc, dtype=np.float64)[:, None]
    n = len(sizes)
    return CalibrationSizeCurve(tuple(sizes), auc, np.ones((n, 1), int), np.ones(n))


def test_gain_per_doubling_and_the_optimistic_calibration_bound():
    curve = _curve((1, 2, 4), (0.80, 0.85, 0.90))
    assert curve.gain_per_doubling() == pytest.approx(0.05)
    assert curve.characters_for(0.95) == pytest.approx(8.0)
    assert curve.characters_for(0.90) == 4.0
    # between measured sizes the half is interpolated in log2 n
    odd = _curve((1, 3), (0.80, 0.90))
    half = 0.80 + 0.10 * (np.log2(3) - 1) / np.log2(3)
    assert odd.gain_per_doubling() == pytest.approx(0.90 - half)
    assert _curve((1, 2), (0.8, 0.8)).characters_for(0.9) == float("inf")
    d = curve.to_dict()
    assert d["sizes"] == [1, 2, 4] and d["gain_per_doubling"] == pytest.approx(0.05)


@pytest.mark.parametrize("kwargs, argument", [
    ({"sizes": (9,)}, "sizes"),
    ({"sizes": (0,)}, "sizes"),
    ({"sizes": (2, 2)}, "sizes"),
    ({"sizes": ()}, "sizes"),
    ({"sizes": (1.5,)}, "sizes"),
    ({"sizes": 3}, "sizes"),
    ({"sizes": "12"}, "sizes"),
    ({"sizes": (float("nan"),)}, "sizes"),
    ({"max_subsets": 0}, "max_subsets"),
    ({"n_splits": 1}, "n_splits"),
    ({"n_splits": 11}, "groups"),
    ({"random_state": -1}, "random_state"),
])
def test_bad_arguments_are_named(session, kwargs, argument):
    X, y, g = session
    with pytest.raises(ValidationError) as info:
        auc_by_calibration_size(_lda(), X, y, g, **kwargs)
    assert info.value.argument == argument


def test_mismatched_lengths_and_a_bad_target_are_refused(session):
    X, y, g = session
    with pytest.raises(ValidationError) as info:
        auc_by_calibration_size(_lda(), X, y[:-1], g)
    assert info.value.argument == "y/groups"
    with pytest.raises(ValidationError) as info:
        _curve((1, 2), (0.8, 0.9)).characters_for(1.5)
    assert info.value.argument == "target"
    with pytest.raises(ValidationError) as info:
        _curve((4,), (0.8,)).gain_per_doubling()
    assert info.value.argument == "sizes"


def test_a_character_without_targets_is_refused(session):
    X, y, g = session
    y = y.copy()
    y[g == g[0]] = 0
    with pytest.raises(ValidationError) as info:
        auc_by_calibration_size(_lda(), X, y, g, sizes=(1,), max_subsets=8)
    assert info.value.argument == "y"


def test_runs_of_one_subject_become_one_subject_with_characters_numbered_on():
    runs = [p300_session(k, n_repetitions=2, amplitude=0.8, random_state=k) for k in (3, 2)]
    X, y, g = runs_as_subject(runs)
    parts = [r.epochs() for r in runs]
    np.testing.assert_array_equal(X, np.concatenate([p[0] for p in parts]))
    np.testing.assert_array_equal(y, np.concatenate([p[1] for p in parts]))
    n1 = len(parts[0][1])
    np.testing.assert_array_equal(g[:n1], runs[0].groups)
    np.testing.assert_array_equal(g[n1:], np.asarray(runs[1].groups) + 3)
    assert np.unique(g).size == 5
    with pytest.raises(ValidationError) as info:
        runs_as_subject([])
    assert info.value.argument == "runs"
