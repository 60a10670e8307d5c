"""Block-Toeplitz LDA (ToeplitzLDAClassifier) and the leave-one-subject-out helpers."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bcicore.errors import DataFormatError, ValidationError
from bcicore.p300 import P300EnsembleClassifier, SpatioTemporalLDAClassifier, ToeplitzLDAClassifier
from bcicore.p300.evaluation import fold_bootstrap_ci, leave_one_subject_out_choice
from bcicore.p300.lda import (
    BlockToeplitzLDA,
    block_toeplitz_covariance,
    block_toeplitz_reference,
    ledoit_wolf_shrinkage,
)
from bcicore.p300.sgd import roc_auc
from bcicore.simulate.p300 import p300_session


@settings(max_examples=25, deadline=None)
@given(n=st.integers(2, 6), c=st.integers(1, 3), t=st.integers(1, 6),
       seed=st.integers(0, 2**31 - 1))
def test_toeplitz_covariance_matches_the_loop_definition_and_is_psd(n, c, t, seed):
    Z = np.random.default_rng(seed).standard_normal((n, c, t))
    S = block_toeplitz_covariance(Z)
    np.testing.assert_allclose(S, block_toeplitz_reference(Z), atol=1e-10, rtol=0)
    np.testing.assert_allclose(S, S.T, atol=1e-12)
    # the Bartlett-weighted lag average is a sum of Gram matrices: never indefinite
    assert np.linalg.eigvalsh(S).min() >= -1e-10 * max(1.0, np.abs(S).max())


def test_toeplitz_blocks_depend_on_the_lag_only():
    Z = np.random.default_rng(3).standard_normal((50, 3, 6))
    S = block_toeplitz_covariance(Z).reshape(3, 6, 3, 6)
    for lag in range(-5, 6):
        blocks = [S[:, t, :, t + lag] for t in range(6) if 0 <= t + lag < 6]
        for b in blocks[1:]:
            np.testing.assert_allclose(b, blocks[0], atol=1e-12)
    # lag 0: the sample covariance averaged over time (no taper at lag 0)
    lag0 = np.einsum("nct,ndt->cd", Z, Z) / (50 * 6)
    np.testing.assert_allclose(S[:, 0, :, 0], lag0, atol=1e-12)


def test_block_toeplitz_lda_solves_its_normal_equations():
    rng = np.random.default_rng(0)
    X = rng.standard_normal((120, 4, 9))
    y = np.r_[np.zeros(90), np.ones(30)]
    X[y == 1, :, 3:6] += 0.8
    lda = BlockToeplitzLDA().fit(X, y)
    flat = X.reshape(120, -1)
    means = np.array([flat[y == c].mean(axis=0) for c in (0, 1)])
    Z = flat - means[y.astype(int)]
    cov = block_toeplitz_covariance(Z.reshape(120, 4, 9))
    gamma = ledoit_wolf_shrinkage(Z, Z.T @ Z / 120)
    nu = np.trace(cov) / 36
    shrunk = (1 - gamma) * cov + gamma * nu * np.eye(36)
    np.testing.assert_allclose(shrunk @ lda.coef_[0], means[1] - means[0], atol=1e-8)
    assert lda.shrinkage_ == pytest.approx(gamma)
    np.testing.assert_allclose(lda.decision_function(X), flat @ lda.coef_[0]
                               + lda.intercept_[0], atol=1e-12)
    assert roc_auc(y, lda.decision_function(X)) > 0.95
    assert set(lda.predict(X)) <= {0.0, 1.0}
    np.testing.assert_allclose(lda.predict_proba(X).sum(axis=1), 1.0)


def test_block_toeplitz_lda_bad_input():
    rng = np.random.default_rng(1)
    X = rng.standard_normal((40, 3, 8))
    y = np.tile([0, 1], 20)
    lda = BlockToeplitzLDA().fit(X, y)
    with pytest.raises(ValidationError, match="3 channels x 8 samples"):
        lda.decision_function(X[:, :, :7])
    with pytest.raises(ValidationError, match="3-D"):
        BlockToeplitzLDA().fit(X.reshape(40, -1), y)
    bad = X.copy()
    bad[0, 0, 0] = np.nan
    with pytest.raises(ValidationError):
        BlockToeplitzLDA().fit(bad, y)
    with pytest.raises(ValidationError):
        BlockToeplitzLDA().fit(X, np.zeros(40))


@pytest.fixture(scope="module")
def sessions():
    train = p300_session(n_characters=6, n_repetitions=5, amplitude=0.6, random_state=0)
    test = p300_session(n_characters=4, n_repetitions=5, amplitude=0.6, random_state=1)
    return train.epochs() + test.epochs()


def test_toeplitz_classifier_separates_synthetic_p300(sessions):
    X, y, Xt, yt = sessions
    clf = ToeplitzLDAClassifier(250.0).fit(X, y)
    auc = roc_auc(yt, clf.decision_function(Xt))
    st_lda = roc_auc(yt, SpatioTemporalLDAClassifier(250.0).fit(X, y).decision_function(Xt))
    assert auc > 0.75 and auc > st_lda - 0.03  # measured 0.84 and 0.83 (chance: 0.5)
    assert clf.named_steps["bandpass"].decim == 2  # 125 Hz: 75 samples x 8 channels
    assert clf.named_steps["clf"].coef_.shape == (1, 8 * 75)


def test_toeplitz_classifier_and_ensemble_member_roundtrip(sessions, tmp_path):
    X, y, Xt, _ = sessions
    clf = ToeplitzLDAClassifier(250.0).fit(X, y)
    clf.save(tmp_path / "t")
    back = ToeplitzLDAClassifier.load(tmp_path / "t")
    np.testing.assert_allclose(back.decision_function(Xt), clf.decision_function(Xt),
                               atol=1e-10)
    members = [("st", SpatioTemporalLDAClassifier(250.0)), ("tl", ToeplitzLDAClassifier())]
    ens = P300EnsembleClassifier(estimators=members, cv=3).fit(X, y)
    ens.save(tmp_path / "e")
    loaded = P300EnsembleClassifier.load(tmp_path / "e")
    np.testing.assert_allclose(loaded.decision_function(Xt), ens.decision_function(Xt),
                               atol=1e-9)
    # the two members share one front end again after loading (as after fit)
    fitted = [m for m in loaded.members_ if m is not None]
    if len(fitted) == 2:
        assert fitted[0].steps_[0][1] is fitted[1].steps_[0][1]
    text = (tmp_path / "e.json").read_text().replace('"ToeplitzLDAClassifier"', '"eval"')
    (tmp_path / "e.json").write_text(text)
    with pytest.raises(DataFormatError, match="eval"):
        P300EnsembleClassifier.load(tmp_path / "e")


def test_leave_one_subject_out_never_chooses_on_the_left_out_subject():
    folds = {
        "a-only": {"A": [0.99, 0.99], "B": [0.80, 0.80], "C": [0.80, 0.80]},
        "steady": {"A": [0.90, 0.90], "B": [0.88, 0.88], "C": [0.88, 0.88]},
        "b-and-c": {"A": [0.70, 0.70], "B": [0.90, 0.90], "C": [0.89, 0.89]},
    }
    choice = leave_one_subject_out_choice(folds)
    # A's own 0.99 is never seen when A is left out: on B and C "b-and-c" is best
    assert choice["A"] == "b-and-c"
    # left out B (C): on A and C (B) "a-only" averages 0.895 > 0.89 ("steady")
    assert choice["B"] == "a-only" and choice["C"] == "a-only"
    assert choice["all"] == "steady"  # 0.887 over all three, "a-only" 0.863
    one = leave_one_subject_out_choice({"x": {"A": [0.6]}, "y": {"A": [0.7]}})
    assert one == {"A": "y", "all": "y"}
    with pytest.raises(ValidationError, match="fold_auc"):
        leave_one_subject_out_choice({})
    with pytest.raises(ValidationError, match="subjects"):
        leave_one_subject_out_choice({"x": {"A": [0.6]}, "y": {"B": [0.7]}})


def test_fold_bootstrap_interval_covers_the_mean_and_shrinks_with_folds():
    rng = np.random.default_rng(0)
    few = [rng.uniform(0.8, 1.0, 5)]
    many = [rng.uniform(0.8, 1.0, 80)]
    for folds in (few, many):
        lo, hi = fold_bootstrap_ci(folds)
        assert lo <= float(np.mean(folds[0])) <= hi
    assert np.diff(fold_bootstrap_ci(many)) < np.diff(fold_bootstrap_ci(few))
    # two subjects: the interval of the mean of their means
    lo, hi = fold_bootstrap_ci([[0.9, 0.9, 0.9], [0.7, 0.7, 0.7]])
    assert lo == pytest.approx(0.8) and hi == pytest.approx(0.8)
    assert fold_bootstrap_ci(few) == fold_bootstrap_ci(few)  # seeded
    with pytest.raises(ValidationError, match="fold_aucs"):
        fold_bootstrap_ci([[]])
