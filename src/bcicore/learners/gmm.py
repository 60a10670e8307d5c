"""Gaussian mixture model with full covariances, fitted by EM (numba E and M steps).

Dempster, Laird & Rubin (1977); Bishop, *Pattern Recognition and Machine Learning*
(2006), section 9.2.2, eqs. 9.23-9.28. The P300 seed learns gestures with a GMM whose EM
starts from k-means; Calinon, Guenter & Billard (2007) start from equal time slices,
also offered here, as are bare k-means++ seeds and ``n_init`` restarts (best
log-likelihood kept).

E-step (responsibilities, in the log domain for stability):

    log r_nk = log pi_k + log N(x_n | mu_k, Sigma_k) - logsumexp_j(...)

M-step: N_k = sum_n r_nk, pi_k = N_k / N, mu_k = sum_n r_nk x_n / N_k,
Sigma_k = sum_n r_nk (x_n - mu_k)(x_n - mu_k)^T / N_k + reg_covar I.

EM stops when the mean log-likelihood per sample changes by less than ``tol`` (the same
rule as scikit-learn's ``GaussianMixture``).
"""

from __future__ import annotations

import json
import warnings
from typing import Any

import numpy as np
from numba import njit
from sklearn.base import BaseEstimator

from .._validation import (
    array_to_list,
    as_2d,
    check_fitted,
    check_format,
    check_int,
    check_positive,
)
from ..errors import ValidationError

__all__ = ["GaussianMixture", "kmeans", "time_slices", "estep_numpy", "mstep_numpy"]

_FORMAT = "bcicore.learners.GaussianMixture"
_INITS = ("kmeans", "kmeans++", "time-bins")
_LOG2PI = float(np.log(2 * np.pi))


@njit(cache=True)
def _cholesky(A, L):
    """Lower Cholesky factor of a small SPD matrix into ``L``; False if not SPD."""
    d = A.shape[0]
    for i in range(d):
        for j in range(i + 1):
            s = A[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            if i == j:
                if not s > 0.0:
                    return False
                L[i, i] = np.sqrt(s)
            else:
                L[i, j] = s / L[j, j]
        for j in range(i + 1, d):
            L[i, j] = 0.0
    return True


@njit(cache=True)
def _chol_all(covs, chols):
    """Cholesky factors of every component; index of the first failure or -1."""
    for k in range(covs.shape[0]):
        if not _cholesky(covs[k], chols[k]):
            return k
    return -1


@njit(cache=True)
def _estep(X, log_w, means, chols, resp):
    """Fill ``resp`` (n, K) with responsibilities; return the mean log-likelihood."""
    n, d = X.shape
    K = means.shape[0]
    z = np.empty(d)
    logp = np.empty(K)
    logdet = np.empty(K)
    for k in range(K):
        s = 0.0
        for j in range(d):
            s += np.log(chols[k, j, j])
        logdet[k] = 2.0 * s
    total = 0.0
    for i in range(n):
        mx = -np.inf
        for k in range(K):
            L = chols[k]
            maha = 0.0
            for j in range(d):  # forward substitution L z = x - mu
                s = X[i, j] - means[k, j]
                for m in range(j):
                    s -= L[j, m] * z[m]
                z[j] = s / L[j, j]
                maha += z[j] * z[j]
            v = log_w[k] - 0.5 * (d * 1.8378770664093453 + logdet[k] + maha)
            logp[k] = v
            if v > mx:
                mx = v
        s = 0.0
        for k in range(K):
            e = logp[k] - mx
            # exp() of very negative numbers is slow (denormals) and rounds to 0 anyway
            r = np.exp(e) if e > -700.0 else 0.0
            resp[i, k] = r
            s += r
        for k in range(K):
            resp[i, k] /= s
        total += mx + np.log(s)
    return total / n


@njit(cache=True)
def _mstep(X, resp, reg_covar, weights, means, covs):
    """Weights, means and regularised covariances from responsibilities ``(n, K)``.

    ``reg_covar`` is one ridge per feature ``(d,)``, added to the diagonal.
    """
    n, d = X.shape
    K = resp.shape[1]
    eps = 10.0 * np.finfo(np.float64).eps  # keeps empty components finite (as sklearn)
    for k in range(K):
        nk = eps
        for j in range(d):
            means[k, j] = 0.0
        for i in range(n):
            r = resp[i, k]
            nk += r
            for j in range(d):
                means[k, j] += r * X[i, j]
        for j in range(d):
            means[k, j] /= nk
        C = covs[k]
        for a in range(d):
            for b in range(d):
                C[a, b] = 0.0
        for i in range(n):
            r = resp[i, k]
            if r == 0.0:
                continue
            for a in range(d):
                da = r * (X[i, a] - means[k, a])
                for b in range(a + 1):
                    C[a, b] += da * (X[i, b] - means[k, b])
        for a in range(d):
            for b in range(a + 1):
                C[a, b] /= nk
                C[b, a] = C[a, b]
            C[a, a] += reg_covar[a]
        weights[k] = nk
    s = 0.0
    for k in range(K):
        s += weights[k]
    for k in range(K):
        weights[k] /= s


def estep_numpy(X, weights, means, covs):
    """Plain-numpy reference E-step: (responsibilities, mean log-likelihood)."""
    d = X.shape[1]
    logp = np.empty((X.shape[0], means.shape[0]))
    for k in range(means.shape[0]):
        L = np.linalg.cholesky(covs[k])
        z = np.linalg.solve(L, (X - means[k]).T)
        logp[:, k] = (np.log(weights[k]) - 0.5 * (d * _LOG2PI + 2 * np.log(np.diag(L)).sum()
                                                  + (z * z).sum(0)))
    mx = logp.max(axis=1, keepdims=True)
    lse = mx[:, 0] + np.log(np.exp(logp - mx).sum(axis=1))
    return np.exp(logp - lse[:, None]), float(lse.mean())


def mstep_numpy(X, resp, reg_covar):
    """Plain-numpy reference M-step: (weights, means, covariances); ``reg_covar`` a
    number or one per feature."""
    ridge = np.diag(np.broadcast_to(np.asarray(reg_covar, dtype=np.float64), X.shape[1:]))
    r = resp
    nk = r.sum(0) + 10 * np.finfo(np.float64).eps
    means = (r.T @ X) / nk[:, None]
    covs = np.empty((r.shape[1], X.shape[1], X.shape[1]))
    for k in range(r.shape[1]):
        D = X - means[k]
        covs[k] = (r[:, k, None] * D).T @ D / nk[k] + ridge
    return nk / nk.sum(), means, covs


@njit(cache=True)
def _lloyd(X, centers, max_iter, labels):
    """Lloyd iterations in place; returns the number of iterations run."""
    n, d = X.shape
    K = centers.shape[0]
    counts = np.zeros(K)
    for it in range(max_iter):
        changed = 0
        for i in range(n):
            best, bk = np.inf, 0
            for k in range(K):
                s = 0.0
                for j in range(d):
                    t = X[i, j] - centers[k, j]
                    s += t * t
                if s < best:
                    best, bk = s, k
            if labels[i] != bk:
                changed += 1
                labels[i] = bk
        new = np.zeros((K, d))
        counts[:] = 0.0
        for i in range(n):
            counts[labels[i]] += 1.0
            for j in range(d):
                new[labels[i], j] += X[i, j]
        for k in range(K):
            if counts[k] > 0:  # an empty cluster keeps its centre
                for j in range(d):
                    centers[k, j] = new[k, j] / counts[k]
        if changed == 0:
            return it + 1
    return max_iter


def _kmeanspp(X: np.ndarray, K: int, rng: np.random.Generator) -> np.ndarray:
    """Greedy k-means++ seeding (Arthur & Vassilvitskii 2007, section 5).

    Each new centre is the best of ``2 + log K`` candidates drawn with probability
    proportional to the squared distance to the nearest chosen centre.
    """
    n = X.shape[0]
    trials = 2 + int(np.log(K))
    centers = [X[rng.integers(n)]]
    d2 = ((X - centers[0]) ** 2).sum(1)
    for _ in range(1, K):
        total = d2.sum()
        if total <= 0:
            cand = rng.integers(n, size=trials)
        else:
            cand = np.searchsorted(np.cumsum(d2), rng.random(trials) * total)
            cand = np.minimum(cand, n - 1)
        best_i, best_pot, best_d2 = -1, np.inf, d2
        for i in cand:
            nd2 = np.minimum(d2, ((X - X[i]) ** 2).sum(1))
            pot = nd2.sum()
            if pot < best_pot:
                best_i, best_pot, best_d2 = int(i), pot, nd2
        centers.append(X[best_i])
        d2 = best_d2
    return np.array(centers)


def time_slices(t: np.ndarray, K: int) -> np.ndarray:
    """Labels of ``K`` equal-width slices of the time values ``t`` (n,).

    Calinon, Guenter & Billard (2007), section III-A: the GMM of a trajectory starts from
    ``K`` equal time intervals, each sample in the slice of its time stamp (so samples of
    the same instant in different demos share a slice). If the time stamps are so uneven
    that a slice holds fewer than 2 samples, equal-count slices of the sorted times are
    used instead (every component then starts with data).
    """
    n = t.shape[0]
    lo, hi = float(t.min()), float(t.max())
    if hi > lo:
        labels = np.minimum(((t - lo) * (K / (hi - lo))).astype(np.int64), K - 1)
        if np.bincount(labels, minlength=K).min() >= 2:
            return labels
    order = np.argsort(t, kind="stable")
    labels = np.empty(n, dtype=np.int64)
    labels[order] = np.minimum((np.arange(n) * K) // n, K - 1)
    return labels


def kmeans(X: np.ndarray, K: int, random_state=None, max_iter: int = 100):
    """k-means (Lloyd) from k-means++ seeds: (centres (K, d), labels (n,))."""
    rng = np.random.default_rng(random_state)
    centers = np.ascontiguousarray(_kmeanspp(X, K, rng))
    labels = np.full(X.shape[0], -1, dtype=np.int64)
    _lloyd(X, centers, max_iter, labels)
    return centers, labels


def per_feature_ridge(reg: Any, d: int) -> np.ndarray:
    """``reg_covar`` as one ridge per feature ``(d,)``: a number for all, or d numbers."""
    expected = f"a finite number >= 0, or {d} of them (one per feature)"
    if isinstance(reg, bool):
        raise ValidationError("reg_covar", expected, reg)
    if isinstance(reg, (int, float)):
        arr = np.full(d, float(reg))
    else:
        try:
            arr = np.asarray(reg, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValidationError("reg_covar", expected, reg) from None
        if arr.shape != (d,):
            raise ValidationError("reg_covar", expected, f"shape {arr.shape}")
    if not (np.isfinite(arr).all() and (arr >= 0).all()):
        raise ValidationError("reg_covar", expected, reg)
    return np.ascontiguousarray(arr)


class GaussianMixture(BaseEstimator):
    """Full-covariance Gaussian mixture fitted by EM.

    Parameters
    ----------
    n_components : int
        Number of Gaussians ``K`` (<= number of samples).
    init : {"kmeans", "kmeans++", "time-bins"}
        Initial hard assignment, from which one M-step gives the start of EM:

        - "kmeans": Lloyd iterations (to convergence, at most 100) from greedy k-means++
          seeds (Arthur & Vassilvitskii 2007);
        - "kmeans++": the k-means++ seeds alone (each sample to its nearest seed), more
          diverse starts for ``n_init``;
        - "time-bins": ``K`` equal-width slices of the first column, read as time
          (Calinon, Guenter & Billard 2007); deterministic, ``n_init`` is ignored.

        The default "kmeans" (with ``n_init=1``) was chosen by leave-one-demonstration-out
        cross-validation of GMR reproductions (docs/learners.md).
    max_iter : int
        Maximum EM iterations.
    tol : float
        Stop when the mean log-likelihood per sample changes by less than this.
    reg_covar : float or array-like (n_features,)
        Added to every covariance diagonal (units of X squared), >= 0; one value per
        feature regularises features of different scales differently (e.g. the time
        column of trajectory data, see :class:`DemonstrationModel`).
    random_state : None, int or numpy.random.Generator
        Seeds the k-means initialisation.
    n_init : int
        Number of starts for the random inits; EM runs from each and the run with the
        highest final mean log-likelihood per sample is kept (the first start is the
        ``n_init=1`` start, so more starts never lower the likelihood).
    means_init, weights_init, covariances_init : array or None
        Start EM from these parameters instead of ``init`` (all three together).

    Attributes
    ----------
    weights_ (K,), means_ (K, d), covariances_ (K, d, d) : ndarray
    converged_ : bool
    n_iter_ : int
    lower_bound_ : float
        Mean log-likelihood per sample at the last E-step.
    """

    def __init__(self, n_components: int = 1, init: str = "kmeans", max_iter: int = 100,
                 tol: float = 1e-4, reg_covar: float = 1e-6, random_state=None,
                 n_init: int = 1, means_init=None, weights_init=None,
                 covariances_init=None):
        self.n_components = n_components
        self.init = init
        self.max_iter = max_iter
        self.tol = tol
        self.reg_covar = reg_covar
        self.random_state = random_state
        self.n_init = n_init
        self.means_init = means_init
        self.weights_init = weights_init
        self.covariances_init = covariances_init

    def _check_params(self, n: int, d: int) -> np.ndarray:
        """Validate the parameters; returns the ridge per feature ``(d,)``."""
        K = check_int(self.n_components, "n_components", 1)
        if K > n:
            raise ValidationError("n_components", f"at most n_samples = {n}", K)
        if not isinstance(self.init, str) or self.init not in _INITS:  # validation
            raise ValidationError("init", f"one of {_INITS}", self.init)
        check_int(self.max_iter, "max_iter", 1)
        check_positive(self.tol, "tol")
        return self._ridge(d)

    def _ridge(self, d: int) -> np.ndarray:
        return per_feature_ridge(self.reg_covar, d)


    def _initial_resp(self, X: np.ndarray, seed=None) -> np.ndarray:
        K, n = self.n_components, X.shape[0]
        if self.init == "time-bins":
            labels = time_slices(X[:, 0], K)
        else:
            rng = np.random.default_rng(self.random_state if seed is None else seed)
            centers = np.ascontiguousarray(_kmeanspp(X, K, rng))
            labels = np.full(n, -1, dtype=np.int64)
            _lloyd(X, centers, 100 if self.init == "kmeans" else 1, labels)
        resp = np.zeros((n, K))
        resp[np.arange(n), labels] = 1.0
        return resp

    def initial_parameters(self, X, seed=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The (weights, means, covariances) that EM starts from on ``X``.

        Lets other implementations (scikit-learn) start from exactly the same point.
        ``seed`` overrides ``random_state`` (used for the restarts of ``n_init``).
        """
        X = as_2d(X, "X", min_rows=2)
        ridge = self._check_params(*X.shape)
        K, d = self.n_components, X.shape[1]
        if self.means_init is not None:
            return (np.asarray(self.weights_init, float), np.asarray(self.means_init, float),
                    np.asarray(self.covariances_init, float))
        w, m, c = np.empty(K), np.empty((K, d)), np.empty((K, d, d))
        _mstep(X, self._initial_resp(X, seed), ridge, w, m, c)
        return w, m, c

    def fit(self, X, y=None):
        """Run EM on ``X`` (n_samples, n_features); ``y`` is ignored.

        With ``n_init > 1`` (random inits only), EM runs from that many k-means starts and
        the run with the highest final mean log-likelihood is kept.
        """
        X = as_2d(X, "X", min_rows=2)
        n_init = check_int(self.n_init, "n_init", 1)
        if n_init == 1 or self.init == "time-bins" or self.means_init is not None:
            seeds: list = [None]
        else:
            # the first start is the n_init=1 start, so more restarts never do worse
            rng = np.random.default_rng(self.random_state)
            seeds = [None] + [int(v) for v in rng.integers(0, 2**31 - 1, n_init - 1)]
        best = None
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            for seed in seeds:
                run = self._em(X, *self.initial_parameters(X, seed))
                if best is None or run[3] > best[3]:
                    best = run
        for w_ in caught:  # re-issue what the runs warned about (singular covariances)
            warnings.warn(w_.message, w_.category, stacklevel=2)
        assert best is not None
        w, m, c, lb, n_iter, converged, chols = best
        self.n_iter_, self.lower_bound_, self.converged_ = n_iter, float(lb), converged
        if not converged:
            warnings.warn(f"GaussianMixture: EM did not converge in {self.max_iter} "
                          f"iterations (tol={self.tol})", RuntimeWarning, stacklevel=2)
        self.weights_, self.means_, self.covariances_ = w, m, c
        self._chols = chols
        self.n_features_in_ = X.shape[1]
        return self

    def _em(self, X, w, m, c):
        K, d = self.n_components, X.shape[1]
        if m.shape != (K, d) or c.shape != (K, d, d) or w.shape != (K,):
            raise ValidationError("means_init/weights_init/covariances_init",
                                  f"shapes ({K}, {d}), ({K},), ({K}, {d}, {d})",
                                  (m.shape, w.shape, c.shape))
        w, m, c = w.copy(), np.ascontiguousarray(m.copy()), np.ascontiguousarray(c.copy())
        chols = np.zeros_like(c)
        resp = np.empty((X.shape[0], K))
        reg = self._ridge(d)
        self._regularise(c, chols, X)
        lb = -np.inf
        converged = False
        n_iter = 0
        while n_iter < self.max_iter:
            n_iter += 1
            prev = lb
            lb = _estep(X, np.log(w), m, chols, resp)
            _mstep(X, resp, reg, w, m, c)
            self._regularise(c, chols, X)
            if abs(lb - prev) < self.tol:
                converged = True
                break
        return w, m, c, lb, n_iter, converged, chols

    def _regularise(self, covs: np.ndarray, chols: np.ndarray, X: np.ndarray) -> None:
        """Cholesky of every covariance; singular ones get a growing ridge and a warning."""
        bad = _chol_all(covs, chols)
        while bad >= 0:
            scale = max(float(np.mean(np.var(X, axis=0))), 1e-300)
            ridge = max(float(self._ridge(X.shape[1]).max()), 1e-10 * scale)
            for _ in range(40):
                covs[bad] += ridge * np.eye(covs.shape[1])
                if _chol_all(covs[bad:bad + 1], chols[bad:bad + 1]) < 0:
                    break
                ridge *= 10.0
            else:
                raise ValidationError("X", "data with finite spread", "degenerate")
            warnings.warn(f"GaussianMixture: covariance of component {bad} was singular; "
                          f"added {ridge:.3g} to its diagonal", RuntimeWarning, stacklevel=3)
            bad = _chol_all(covs, chols)

    def _resp(self, X) -> tuple[np.ndarray, float]:
        check_fitted(self, "means_")
        X = as_2d(X, "X", n_cols=self.n_features_in_,
                   owner="GaussianMixture")
        resp = np.empty((X.shape[0], self.n_components))
        ll = _estep(X, np.log(self.weights_), self.means_, self._chols, resp)
        return resp, ll

    def score(self, X, y=None) -> float:
        """Mean log-likelihood per sample of ``X``."""
        return self._resp(X)[1]

    def score_samples(self, X) -> np.ndarray:
        """Log-likelihood of each sample."""
        check_fitted(self, "means_")
        Xa = as_2d(X, "X", n_cols=self.n_features_in_,
                   owner="GaussianMixture")
        out = np.empty(Xa.shape[0])
        lr = np.empty((1, self.n_components))
        for i in range(Xa.shape[0]):
            out[i] = _estep(Xa[i:i + 1], np.log(self.weights_), self.means_, self._chols, lr)
        return out

    def predict_proba(self, X) -> np.ndarray:
        """Responsibilities ``(n, K)``."""
        return self._resp(X)[0]

    def predict(self, X) -> np.ndarray:
        """Most responsible component per sample."""
        return np.argmax(self._resp(X)[0], axis=1)

    def _n_parameters(self) -> int:
        K, d = self.n_components, self.n_features_in_
        return K - 1 + K * d + K * d * (d + 1) // 2

    def bic(self, X) -> float:
        """Bayesian information criterion ``-2 log L + p log n`` (lower is better)."""
        n = as_2d(X, "X").shape[0]
        return -2.0 * self.score(X) * n + self._n_parameters() * np.log(n)

    def aic(self, X) -> float:
        """Akaike information criterion ``-2 log L + 2 p``."""
        n = as_2d(X, "X").shape[0]
        return -2.0 * self.score(X) * n + 2 * self._n_parameters()

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict of parameters and the fitted mixture."""
        check_fitted(self, "means_")
        params = {k: v for k, v in self.get_params().items()
                  if k not in ("means_init", "weights_init", "covariances_init")}
        if not isinstance(params["reg_covar"], (int, float)):
            params["reg_covar"] = [float(v) for v in params["reg_covar"]]
        if not (params["random_state"] is None or isinstance(params["random_state"], int)):
            params["random_state"] = None
        return {"format": _FORMAT, "version": 1, "params": params,
                "weights": array_to_list(self.weights_), "means": array_to_list(self.means_),
                "covariances": array_to_list(self.covariances_),
                "converged": bool(self.converged_), "n_iter": int(self.n_iter_),
                "lower_bound": float(self.lower_bound_)}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> GaussianMixture:
        """Rebuild from :meth:`to_dict`."""
        check_format(data, _FORMAT)
        return cls.from_parameters(data["weights"], data["means"], data["covariances"],
                                   **data["params"], _meta=data)

    @classmethod
    def from_parameters(cls, weights, means, covariances, _meta=None, **params):
        """A fitted mixture with the given parameters (e.g. from scikit-learn)."""
        est = cls(**params) if params else cls(n_components=len(weights))
        est.weights_ = np.asarray(weights, dtype=np.float64)
        est.means_ = np.ascontiguousarray(np.asarray(means, dtype=np.float64))
        est.covariances_ = np.ascontiguousarray(np.asarray(covariances, dtype=np.float64))
        K, d = est.means_.shape
        if est.weights_.shape != (K,) or est.covariances_.shape != (K, d, d):
            raise ValidationError("weights/covariances", f"shapes ({K},), ({K}, {d}, {d})",
                                  (est.weights_.shape, est.covariances_.shape))
        est.n_components = K
        est.n_features_in_ = d
        est._chols = np.zeros_like(est.covariances_)
        if _chol_all(est.covariances_, est._chols) >= 0:
            raise ValidationError("covariances", "positive definite matrices", "singular")
        meta = _meta or {}
        est.converged_ = bool(meta.get("converged", True))
        est.n_iter_ = int(meta.get("n_iter", 0))
        est.lower_bound_ = float(meta.get("lower_bound", np.nan))
        return est

    def to_json(self) -> str:
        """:meth:`to_dict` as a JSON string."""
        return json.dumps(self.to_dict())
