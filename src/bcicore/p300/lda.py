"""Binary shrinkage LDA in closed form (Ledoit-Wolf shrinkage of each class covariance).

The discriminant of Blankertz et al. ("Single-trial analysis and classification of ERP
components -- a tutorial", NeuroImage 56, 2011):

.. math:: s(x) = w^\\top x + b,\\qquad w = \\hat\\Sigma^{-1}(\\mu_1 - \\mu_0),

.. math:: b = -\\tfrac12\\bigl(\\mu_1^\\top \\hat\\Sigma^{-1}\\mu_1
          - \\mu_0^\\top\\hat\\Sigma^{-1}\\mu_0\\bigr) + \\log\\frac{\\pi_1}{\\pi_0},

with :math:`\\hat\\Sigma = \\sum_c \\pi_c \\hat\\Sigma_c` and each class covariance shrunk
by the Ledoit-Wolf lemma (Ledoit & Wolf, J. Multivariate Anal. 88, 2004) on standardised
features and scaled back:
:math:`\\hat\\Sigma_c = D_c\\bigl((1-\\gamma_c) R_c + \\gamma_c \\nu_c I\\bigr)D_c`
(:math:`D_c` the feature SDs, :math:`R_c` the correlation matrix,
:math:`\\nu_c = \\mathrm{tr}(R_c)/d`). This is what scikit-learn's
``LinearDiscriminantAnalysis(solver="lsqr", shrinkage="auto")`` computes (the tests
match it to 1e-10); here the Ledoit-Wolf statistics come from one Gram matrix per class
(:math:`\\sum_{ij} (X^{2\\top} X^2)_{ij} = \\sum_n (\\sum_i x_{ni}^2)^2`) and the system
is solved by Cholesky, not by an SVD least-squares solve, which makes ``fit`` several
times faster on P300 feature vectors (240 features, ~1000 epochs).
"""

from __future__ import annotations

import numpy as np
from scipy import linalg
from sklearn.base import BaseEstimator, ClassifierMixin

from .._validation import check_epochs, check_fitted, check_labels, n_features_in
from ..errors import ValidationError
from .linear import LinearBinaryClassifier, check_features

__all__ = ["ShrinkageLDA", "ledoit_wolf_shrinkage", "BlockToeplitzLDA",
           "block_toeplitz_covariance", "block_toeplitz_reference"]


def ledoit_wolf_shrinkage(Z: np.ndarray, gram: np.ndarray) -> float:
    """Ledoit-Wolf :math:`\\gamma` of centred data ``Z`` (n, d) with ``gram = Z.T Z / n``.

    :math:`\\gamma = \\min(\\beta, \\delta)/\\delta`,
    :math:`\\delta = \\lVert S - \\nu I\\rVert_F^2 / d`,
    :math:`\\beta = \\frac{1}{d\\,n}\\bigl(\\frac1n\\sum_n \\lVert z_n\\rVert^4 -
    \\lVert S\\rVert_F^2\\bigr)` (scikit-learn's ``ledoit_wolf_shrinkage`` with
    ``assume_centered=True``).
    """
    n, d = Z.shape
    if d == 1:
        return 0.0
    trace_terms = np.diag(gram)
    mu = float(trace_terms.sum()) / d
    sq_norms = np.einsum("ij,ij->i", Z, Z)
    delta_ = float(np.sum(gram**2))
    beta = (float(np.sum(sq_norms**2)) / n - delta_) / (d * n)
    delta = (delta_ - 2.0 * mu * float(trace_terms.sum()) + d * mu**2) / d
    beta = min(beta, delta)
    return 0.0 if beta == 0 else beta / delta


def _class_covariance(Xg: np.ndarray) -> np.ndarray:
    """Shrunk covariance of one class: standardise, Ledoit-Wolf, scale back."""
    n = Xg.shape[0]
    mean = Xg.mean(axis=0)
    Z = Xg - mean
    var = np.einsum("ij,ij->j", Z, Z) / n
    eps = np.finfo(np.float64).eps
    constant = var <= n * eps * var + (n * mean * eps) ** 2  # scikit-learn's rule
    scale = np.where(constant, 1.0, np.sqrt(var))
    Z = Z / scale
    Z -= Z.mean(axis=0)  # LedoitWolf centres the standardised data again
    gram = Z.T @ Z / n
    gamma = ledoit_wolf_shrinkage(Z, gram)
    mu = float(np.trace(gram)) / gram.shape[0]
    shrunk = (1.0 - gamma) * gram
    shrunk.flat[:: gram.shape[0] + 1] += gamma * mu
    return scale[:, None] * shrunk * scale[None, :]


class ShrinkageLDA(LinearBinaryClassifier):
    """Binary linear discriminant with Ledoit-Wolf shrinkage, in closed form.

    Attributes
    ----------
    coef_ : ndarray, shape (1, n_features)
        :math:`w`.
    intercept_ : ndarray, shape (1,)
        :math:`b`.
    means_ : ndarray, shape (2, n_features)
    priors_ : ndarray, shape (2,)
    classes_ : ndarray, shape (2,)
    """

    def fit(self, X, y):
        """Class means, shrunk pooled covariance and the discriminant; returns self."""
        X = check_features(X)
        self.classes_, y01 = check_labels(y, X.shape[0])
        self.n_features_in_ = X.shape[1]
        groups = [X[y01 == c] for c in (0, 1)]
        self.priors_ = np.array([g.shape[0] for g in groups], dtype=np.float64) / X.shape[0]
        self.means_ = np.array([g.mean(axis=0) for g in groups])
        cov = sum(p * _class_covariance(g) for p, g in zip(self.priors_, groups, strict=True))
        try:
            sol = linalg.solve(cov, self.means_.T, assume_a="pos")
        except (linalg.LinAlgError, ValueError):  # singular: least squares, as sklearn
            sol = linalg.lstsq(cov, self.means_.T)[0]
        intercepts = -0.5 * np.einsum("cj,jc->c", self.means_, sol) + np.log(self.priors_)
        self.coef_ = (sol[:, 1] - sol[:, 0])[None, :]
        self.intercept_ = np.array([intercepts[1] - intercepts[0]])
        return self


def block_toeplitz_covariance(Z: np.ndarray) -> np.ndarray:
    """Block-Toeplitz covariance of centred spatio-temporal epochs ``Z`` (n, C, T).

    The noise of an ERP epoch is taken as stationary within the epoch: the covariance of
    channel :math:`c` at time :math:`t` with channel :math:`d` at time :math:`s` depends
    on the lag :math:`s - t` only (Sosulski & Tangermann, J. Neural Eng. 19, 066001,
    2022). Each lag block is the average over the epoch of the sample cross-covariances
    at that lag, divided by :math:`T` rather than by the number of pairs
    :math:`T - |s - t|` (the Bartlett taper, which keeps the matrix positive
    semi-definite and damps long lags, estimated from the fewest pairs):

    .. math:: B_\\tau = \\frac{1}{T} \\sum_{t=0}^{T-1-\\tau} \\frac1n \\sum_i
              z_{i,:,t}\\, z_{i,:,t+\\tau}^\\top,\\qquad
              \\Sigma_{(c,t),(d,s)} = (B_{s-t})_{cd},\\quad B_{-\\tau} = B_\\tau^\\top.

    Returns the :math:`CT \\times CT` matrix in the order of ``Z.reshape(n, C * T)``
    (channel after channel).
    """
    n, C, T = Z.shape
    S = np.einsum("nct,nds->ctds", Z, Z, optimize=True) / n
    blocks = np.empty((2 * T - 1, C, C))
    for tau in range(T):
        # S[c, t, d, t + tau] for t = 0..T-1-tau, averaged with the Bartlett weight
        lagged = np.diagonal(S, offset=tau, axis1=1, axis2=3).sum(axis=-1) / T
        blocks[T - 1 + tau] = lagged
        blocks[T - 1 - tau] = lagged.T
    t = np.arange(T)
    full = blocks[t[None, :] - t[:, None] + T - 1]  # [t, s, c, d] = B_{s-t}[c, d]
    return np.ascontiguousarray(full.transpose(2, 0, 3, 1).reshape(C * T, C * T))


def block_toeplitz_reference(Z: np.ndarray) -> np.ndarray:
    """:func:`block_toeplitz_covariance` by explicit loops (for the tests)."""
    n, C, T = Z.shape
    out = np.zeros((C * T, C * T))
    for c in range(C):
        for d in range(C):
            for t in range(T):
                for s in range(T):
                    lag = s - t
                    acc = 0.0
                    for u in range(T - abs(lag)):
                        a, b = (u, u + lag) if lag >= 0 else (u - lag, u)
                        acc += float(np.mean(Z[:, c, a] * Z[:, d, b]))
                    out[c * T + t, d * T + s] = acc / T
    return out


class BlockToeplitzLDA(ClassifierMixin, BaseEstimator):
    """Binary LDA on spatio-temporal epochs with a block-Toeplitz, shrunk covariance.

    Input: epochs ``(n_epochs, n_channels, n_times)`` (after band-pass and decimation).
    The class-centred epochs give the block-Toeplitz covariance
    :math:`\\Sigma_T` (:func:`block_toeplitz_covariance`), shrunk towards
    :math:`\\nu I` (:math:`\\nu = \\mathrm{tr}\\,\\Sigma_T / d`) with the Ledoit-Wolf
    :math:`\\gamma` of the flattened centred epochs:
    :math:`\\hat\\Sigma = (1-\\gamma)\\Sigma_T + \\gamma\\nu I`, then
    :math:`w = \\hat\\Sigma^{-1}(\\mu_1 - \\mu_0)`,
    :math:`b = -w^\\top(\\mu_0 + \\mu_1)/2 + \\log(\\pi_1/\\pi_0)`. The Toeplitz
    structure estimates :math:`(2T-1)C^2` numbers instead of :math:`(CT)^2/2`, so the
    epochs can keep a finer time grid (Sosulski & Tangermann, J. Neural Eng. 19,
    066001, 2022).

    Attributes
    ----------
    coef_ : ndarray, shape (1, n_channels * n_times)
    intercept_ : ndarray, shape (1,)
    shrinkage_ : float
    classes_ : ndarray, shape (2,)
    """

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.input_tags.three_d_array = True
        tags.input_tags.two_d_array = False
        tags.classifier_tags.multi_class = False
        return tags

    def fit(self, X, y):
        """Class means, the shrunk block-Toeplitz covariance and the discriminant."""
        X = check_epochs(X)
        self.classes_, y01 = check_labels(y, X.shape[0])
        n, C, T = X.shape
        flat = X.reshape(n, C * T)
        priors = np.array([np.mean(y01 == c) for c in (0, 1)])
        means = np.array([flat[y01 == c].mean(axis=0) for c in (0, 1)])
        Z = flat - means[y01.astype(int)]
        cov = block_toeplitz_covariance(Z.reshape(n, C, T))
        d = C * T
        gamma = ledoit_wolf_shrinkage(Z, Z.T @ Z / n)
        nu = float(np.trace(cov)) / d
        cov *= 1.0 - gamma
        cov.flat[:: d + 1] += gamma * nu + 1e-12 * max(nu, 1e-300)
        diff = means[1] - means[0]
        try:
            w = linalg.solve(cov, diff, assume_a="pos")
        except (linalg.LinAlgError, ValueError):  # degenerate data: least squares
            w = linalg.lstsq(cov, diff)[0]
        self.coef_ = w[None, :]
        self.intercept_ = np.array([-0.5 * float(w @ (means[0] + means[1]))
                                    + float(np.log(priors[1] / priors[0]))])
        self.shrinkage_ = float(gamma)
        self.n_channels_, self.n_times_ = C, T
        self.n_features_in_ = n_features_in(X)
        return self

    def decision_function(self, X):
        """:math:`w^\\top \\mathrm{vec}(X) + b` per epoch (positive = ``classes_[1]``)."""
        check_fitted(self, "coef_")
        X = check_epochs(X)
        if X.shape[1:] != (self.n_channels_, self.n_times_):
            raise ValidationError("X", f"epochs of {self.n_channels_} channels x "
                                  f"{self.n_times_} samples (as at fit)", X.shape)
        return X.reshape(X.shape[0], -1) @ self.coef_[0] + self.intercept_[0]

    def predict_proba(self, X):
        """Class probabilities :math:`\\sigma(\\pm(w^\\top x + b))`, columns = ``classes_``."""
        p1 = 0.5 * (1.0 + np.tanh(0.5 * self.decision_function(X)))
        return np.column_stack([1.0 - p1, p1])

    def predict(self, X):
        """The more probable class."""
        return self.classes_[(self.decision_function(X) > 0).astype(int)]
