"""L2-regularised logistic regression trained by (averaged) stochastic gradient descent.

Objective (seed 001: "L2-regularised logistic regression, stochastic gradient descent"):

.. math::

    J(w, b) = \\frac1n \\sum_i \\log\\bigl(1 + e^{-s_i (w^\\top x_i + b)}\\bigr)
              + \\frac{\\alpha}{2} \\lVert w \\rVert^2, \\qquad s_i \\in \\{-1, +1\\}.

One step on sample :math:`i` at step :math:`t` (Bottou 2012, "Stochastic gradient descent
tricks", eq. 10-11):
:math:`\\eta_t = \\eta_0 / (1 + \\alpha \\eta_0 t)`,
:math:`g = -s_i\\,\\sigma(-s_i (w^\\top x_i + b))`,
:math:`w \\leftarrow (1 - \\eta_t \\alpha) w - \\eta_t g x_i`, :math:`b \\leftarrow b - \\eta_t g`.
From the second epoch on, the iterates are averaged (Polyak-Ruppert averaging, Bottou's
ASGD), which makes a handful of epochs enough. The hyper-parameters (:math:`\\alpha` and
:math:`\\eta_0`) are chosen by K-fold cross-validated ROC AUC in
:class:`SGDLogisticRegressionCV`.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from sklearn.model_selection import StratifiedKFold

from .._validation import check_int, check_labels, is_real
from ..errors import ValidationError
from .linear import LinearBinaryClassifier, check_features

__all__ = [
    "SGDLogisticRegression",
    "SGDLogisticRegressionCV",
    "sgd_logistic_kernel",
    "sgd_logistic_reference",
    "roc_auc",
]


# reassociation lets the dot products use SIMD; NaN/inf semantics are kept
@njit(cache=True, fastmath={"reassoc", "contract", "nsz"})
def sgd_logistic_kernel(X, s, order, alpha, eta0, n_epochs, avg_start):  # pragma: no cover
    """Numba ASGD loop; returns (w, b) = averaged iterate (or last one if no averaging).

    ``X`` (n, d) C-contiguous, ``s`` in {-1, +1}, ``order`` (n_epochs, n) sample order.
    """
    n, d = X.shape
    w = np.zeros(d)
    b = 0.0
    wa = np.zeros(d)
    ba = 0.0
    t = 0
    n_avg = 0
    for ep in range(n_epochs):
        for k in range(n):
            i = order[ep, k]
            eta = eta0 / (1.0 + alpha * eta0 * t)
            z = b
            for j in range(d):
                z += w[j] * X[i, j]
            m = s[i] * z
            # sigma(-m) computed without overflow
            if m > 0:
                e = np.exp(-m)
                g = -s[i] * e / (1.0 + e)
            else:
                g = -s[i] / (1.0 + np.exp(m))
            shrink = 1.0 - eta * alpha
            for j in range(d):
                w[j] = shrink * w[j] - eta * g * X[i, j]
            b -= eta * g
            t += 1
            if ep >= avg_start:
                n_avg += 1
                r = 1.0 / n_avg
                for j in range(d):
                    wa[j] += (w[j] - wa[j]) * r
                ba += (b - ba) * r
    if n_avg == 0:
        return w, b
    return wa, ba


def sgd_logistic_reference(X, s, order, alpha, eta0, n_epochs, avg_start):
    """Plain-numpy version of :func:`sgd_logistic_kernel` (same arithmetic order)."""
    n, d = X.shape
    w, b = np.zeros(d), 0.0
    wa, ba = np.zeros(d), 0.0
    t = n_avg = 0
    for ep in range(n_epochs):
        for i in order[ep]:
            eta = eta0 / (1.0 + alpha * eta0 * t)
            z = b + float(np.dot(w, X[i]))
            m = s[i] * z
            g = -s[i] * np.exp(-m) / (1.0 + np.exp(-m)) if m > 0 else -s[i] / (1.0 + np.exp(m))
            w = (1.0 - eta * alpha) * w - eta * g * X[i]
            b -= eta * g
            t += 1
            if ep >= avg_start:
                n_avg += 1
                wa = wa + (w - wa) / n_avg
                ba += (b - ba) / n_avg
    return (w, b) if n_avg == 0 else (wa, ba)


def roc_auc(y, score) -> float:
    """ROC AUC by the Mann-Whitney rank statistic (ties count one half)."""
    y = np.asarray(y).astype(bool)
    n_pos = int(y.sum())
    n_neg = y.size - n_pos
    if n_pos == 0 or n_neg == 0:
        return 0.5
    from scipy.stats import rankdata

    ranks = rankdata(score)
    return float((ranks[y].sum() - n_pos * (n_pos + 1) / 2) / (n_pos * n_neg))


def _orders(rng, n, n_epochs):
    return np.stack([rng.permutation(n) for _ in range(n_epochs)]).astype(np.int64)


def _auto_eta0(X):
    """Step size from the data scale: 1 / (mean squared norm / 4) bounds the curvature."""
    sq = float(np.mean(np.einsum("ij,ij->i", X, X)))
    return 4.0 / max(sq, 1e-12)


class _SGDBinary(LinearBinaryClassifier):
    """The SGD fitting shared by both estimators."""

    def _fit_one(self, X, s, alpha, eta0, n_epochs, rng):
        order = _orders(rng, X.shape[0], n_epochs)
        avg_start = 1 if (self.average and n_epochs > 1) else (0 if self.average else n_epochs)
        w, b = sgd_logistic_kernel(X, s, order, float(alpha), float(eta0), int(n_epochs),
                                   int(avg_start))
        return w, b

    def _check_common(self):
        check_int(self.n_epochs, "n_epochs")


class SGDLogisticRegression(_SGDBinary):
    """Binary L2 logistic regression by averaged SGD (numba loop).

    Parameters
    ----------
    alpha : float
        L2 penalty :math:`\\alpha` (per-sample objective above); ``C = 1/(alpha n)`` in
        scikit-learn's ``LogisticRegression`` terms.
    eta0 : float or "auto"
        Initial step; ``"auto"`` = :math:`4/\\overline{\\lVert x\\rVert^2}`.
    n_epochs : int
        Passes over the data.
    average : bool
        Average the iterates from the second epoch on (ASGD).
    random_state : int or None
        Seed of the sample order.
    """

    def __init__(self, alpha: float = 1e-3, eta0="auto", n_epochs: int = 8,
                 average: bool = True, random_state=0):
        self.alpha = alpha
        self.eta0 = eta0
        self.n_epochs = n_epochs
        self.average = average
        self.random_state = random_state

    def fit(self, X, y):
        """Fit on ``X`` (n_samples, n_features), ``y`` with two classes; returns self."""
        X = check_features(X)
        self.classes_, y01 = check_labels(y, X.shape[0])
        self._check_common()
        if not (is_real(self.alpha) and self.alpha > 0):
            raise ValidationError("alpha", "a positive penalty", self.alpha)
        eta0 = _auto_eta0(X) if self.eta0 == "auto" else self.eta0
        if not (is_real(eta0) and eta0 > 0):
            raise ValidationError("eta0", "'auto' or a positive step size", self.eta0)
        rng = np.random.default_rng(self.random_state)
        w, b = self._fit_one(np.ascontiguousarray(X), 2.0 * y01 - 1.0, self.alpha, eta0,
                             self.n_epochs, rng)
        self.coef_ = w[None, :]
        self.intercept_ = np.array([b])
        self.n_features_in_ = X.shape[1]
        self.eta0_ = float(eta0)
        return self


class SGDLogisticRegressionCV(_SGDBinary):
    """:class:`SGDLogisticRegression` with ``alpha`` and ``eta0`` chosen by K-fold CV AUC.

    The folds are ``StratifiedKFold(cv)`` without shuffling: for epochs in recording
    order, each validation fold is a contiguous stretch of the session, so overlapping
    neighbouring epochs rarely sit on both sides (the same folds
    ``LogisticRegressionCV(cv=10)`` uses). The CV runs on the data given to ``fit`` only.

    Parameters
    ----------
    alphas : sequence of float
        Penalties tried.
    eta0_factors : sequence of float
        Step sizes tried, as factors of the automatic step (see
        :class:`SGDLogisticRegression`).
    cv : int
        Number of folds (seed: 10).
    n_epochs, average, random_state
        As in :class:`SGDLogisticRegression`.

    Attributes
    ----------
    alpha_, eta0_ : float
        The chosen hyper-parameters.
    cv_scores_ : ndarray, shape (n_eta0, n_alphas)
        Mean validation AUC of each pair.
    """

    def __init__(self, alphas=(1e-4, 1e-3, 1e-2, 3e-2, 1e-1, 3e-1), eta0_factors=(1.0, 0.25),
                 cv: int = 10, n_epochs: int = 5, average: bool = True, random_state=0):
        self.alphas = alphas
        self.eta0_factors = eta0_factors
        self.cv = cv
        self.n_epochs = n_epochs
        self.average = average
        self.random_state = random_state

    def fit(self, X, y):
        """Choose ``alpha``/``eta0`` by CV AUC, then refit on all of ``X``; returns self."""
        X = np.ascontiguousarray(check_features(X))
        self.classes_, y01 = check_labels(y, X.shape[0])
        self._check_common()
        alphas = np.atleast_1d(np.asarray(self.alphas, dtype=np.float64))
        factors = np.atleast_1d(np.asarray(self.eta0_factors, dtype=np.float64))
        if alphas.size == 0 or not (alphas > 0).all():
            raise ValidationError("alphas", "a non-empty sequence of positive penalties",
                                  self.alphas)
        if factors.size == 0 or not (factors > 0).all():
            raise ValidationError("eta0_factors", "a non-empty sequence of positive factors",
                                  self.eta0_factors)
        s = 2.0 * y01 - 1.0
        n_min = int(min(y01.sum(), (1 - y01).sum()))
        n_splits = int(self.cv)
        if n_splits < 2:
            raise ValidationError("cv", "an integer >= 2", self.cv)
        rng = np.random.default_rng(self.random_state)
        scores = np.zeros((factors.size, alphas.size))
        if n_min >= n_splits and alphas.size * factors.size > 1:
            folds = StratifiedKFold(n_splits).split(X, y01)
            for train, test in folds:
                Xtr, Xte = np.ascontiguousarray(X[train]), X[test]
                eta_auto = _auto_eta0(Xtr)
                for a, f in np.ndindex(factors.size, alphas.size):
                    w, b = self._fit_one(Xtr, s[train], alphas[f], eta_auto * factors[a],
                                         self.n_epochs, rng)
                    scores[a, f] += roc_auc(y01[test], Xte @ w + b) / n_splits
        best_a, best_f = np.unravel_index(int(np.argmax(scores)), scores.shape)
        self.cv_scores_ = scores
        self.alpha_ = float(alphas[best_f])
        self.eta0_ = float(_auto_eta0(X) * factors[best_a])
        w, b = self._fit_one(X, s, self.alpha_, self.eta0_, self.n_epochs, rng)
        self.coef_ = w[None, :]
        self.intercept_ = np.array([b])
        self.n_features_in_ = X.shape[1]
        return self
