"""SGD logistic regression: numba kernel vs numpy reference, optimum, CV, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st
from sklearn.linear_model import LogisticRegression
from sklearn.metrics import roc_auc_score

from bcicore.errors import NotFittedError, ValidationError
from bcicore.p300 import SGDLogisticRegression, SGDLogisticRegressionCV
from bcicore.p300.sgd import roc_auc, sgd_logistic_kernel, sgd_logistic_reference


def _problem(n=300, d=12, seed=0):
    rng = np.random.default_rng(seed)
    X = rng.standard_normal((n, d))
    w = rng.standard_normal(d)
    y = (X @ w + 0.8 * rng.standard_normal(n) > 0.7).astype(int)
    return X, y


@settings(max_examples=25, deadline=None)
@given(n=st.integers(2, 60), d=st.integers(1, 15), n_epochs=st.integers(1, 4),
       avg_start=st.integers(0, 4), alpha=st.floats(1e-5, 1.0), eta0=st.floats(1e-3, 2.0),
       seed=st.integers(0, 1000))
@example(n=52, d=6, n_epochs=3, avg_start=3, alpha=0.0078125, eta0=1.0, seed=0)
@example(n=52, d=4, n_epochs=4, avg_start=0, alpha=0.00390625, eta0=2.0, seed=0)
@example(n=39, d=13, n_epochs=4, avg_start=4, alpha=5.6574946521982934e-05,
         eta0=0.9649425640104738, seed=963)
def test_kernel_matches_numpy_reference(n, d, n_epochs, avg_start, alpha, eta0, seed):
    rng = np.random.default_rng(seed)
    X = rng.standard_normal((n, d)) * 3
    s = np.where(rng.random(n) > 0.5, 1.0, -1.0)
    order = np.stack([rng.permutation(n) for _ in range(n_epochs)])
    w1, b1 = sgd_logistic_kernel(X, s, order, alpha, eta0, n_epochs, avg_start)
    w2, b2 = sgd_logistic_reference(X, s, order, alpha, eta0, n_epochs, avg_start)
    # The two differ only by rounding (numba's exp and summation order), which SGD's
    # steps carry on from sample to sample and, with large steps, amplify: how much is
    # measured on the reference itself, by moving its input one ulp. A fixed 1e-10 of
    # the solution's scale failed on a fresh clone (eta0=2, 4 epochs: 4.7e-10 apart, while
    # one ulp on X moved the reference by 6.9e-10); with 100x the measured sensitivity
    # the worst of 2,000 random draws used 3 % of the tolerance. A wrong kernel (another
    # step, averaging or order) differs by orders of magnitude more.
    ulp = 2.0**-52
    sensitivity = 0.0
    for Xp, eta in ((X * (1 + ulp), eta0), (X * (1 - ulp), eta0), (X, eta0 * (1 + ulp))):
        w3, b3 = sgd_logistic_reference(Xp, s, order, alpha, eta, n_epochs, avg_start)
        sensitivity = max(sensitivity, float(np.abs(w3 - w2).max()), abs(b3 - b2))
    scale = max(1.0, float(np.abs(w2).max()), abs(b2))
    assume(sensitivity <= 1e-6 * scale)  # not chaotic: rounding cannot decide the result
    tol = 1e-10 * scale + 100 * sensitivity
    assert np.abs(w1 - w2).max() <= tol and abs(b1 - b2) <= tol


def test_reaches_the_l2_logistic_optimum():
    X, y = _problem()
    alpha = 1e-2
    sgd = SGDLogisticRegression(alpha=alpha, n_epochs=60, eta0=0.5).fit(X, y)
    ref = LogisticRegression(C=1.0 / (alpha * len(y)), tol=1e-10, max_iter=5000).fit(X, y)
    np.testing.assert_allclose(sgd.coef_[0], ref.coef_[0], atol=0.03)
    assert abs(sgd.intercept_[0] - ref.intercept_[0]) < 0.03


def test_probabilities_and_predictions():
    X, y = _problem()
    clf = SGDLogisticRegression().fit(X, y)
    p = clf.predict_proba(X)
    np.testing.assert_allclose(p.sum(axis=1), 1.0)
    np.testing.assert_array_equal(clf.predict(X), (p[:, 1] > 0.5).astype(int))
    assert roc_auc(y, clf.decision_function(X)) > 0.9


def test_cv_picks_best_grid_point_and_is_deterministic():
    X, y = _problem(n=400, d=40, seed=1)
    cv = SGDLogisticRegressionCV(alphas=(1e-4, 1e-2, 10.0), eta0_factors=(1.0,), cv=5)
    cv.fit(X, y)
    assert cv.cv_scores_.shape == (1, 3)
    assert cv.alpha_ == (1e-4, 1e-2, 10.0)[int(np.argmax(cv.cv_scores_[0]))]
    cv2 = SGDLogisticRegressionCV(alphas=(1e-4, 1e-2, 10.0), eta0_factors=(1.0,), cv=5)
    np.testing.assert_array_equal(cv2.fit(X, y).coef_, cv.coef_)


def test_roc_auc_matches_sklearn():
    rng = np.random.default_rng(3)
    y = rng.integers(0, 2, 200)
    s = np.round(rng.standard_normal(200), 1)  # with ties
    assert roc_auc(y, s) == pytest.approx(roc_auc_score(y, s), abs=1e-12)


def test_bad_input():
    X, y = _problem()
    with pytest.raises(ValidationError, match="labels, one per epoch"):
        SGDLogisticRegression().fit(X, y[:-1])
    with pytest.raises(ValidationError, match="one class"):
        SGDLogisticRegression().fit(X, np.zeros(len(y)))
    Xn = X.copy()
    Xn[4, 2] = np.nan
    with pytest.raises(ValidationError, match="NaN"):
        SGDLogisticRegression().fit(Xn, y)
    with pytest.raises(ValidationError, match="alpha"):
        SGDLogisticRegression(alpha=0).fit(X, y)
    with pytest.raises(ValidationError, match="alphas"):
        SGDLogisticRegressionCV(alphas=()).fit(X, y)
    with pytest.raises(NotFittedError):
        SGDLogisticRegression().decision_function(X)
    clf = SGDLogisticRegression().fit(X, y)
    with pytest.raises(ValidationError, match="features"):
        clf.decision_function(X[:, :3])
