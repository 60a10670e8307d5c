"""Gaussian-process regression with an isotropic squared-exponential kernel.

The model of the hierarchical SSVEP seed (robot position -> heading, noise sd 0.1) after
Rasmussen & Williams, *Gaussian Processes for Machine Learning* (2006), Algorithm 2.1::

    k(x, x') = s^2 exp(-|x - x'|^2 / (2 l^2)),   K_y = K + sigma_n^2 I,
    mean(x*) = k*^T K_y^{-1} Y,                   var(x*) = s^2 - k*^T K_y^{-1} k*.

``fit`` builds only the triangle of ``K_y`` that LAPACK reads (half the exponentials),
directly in the column-major layout ``potrf`` wants, and factorises it in place: one
Cholesky, no copy, no inverse. The precision ``K_y^{-1}``, which the single query and
``partial_fit`` read, is formed from that factor on first need (``potri`` in place,
2n^3/3 flops, a third of ``cho_solve(L, I)``) or by ``precompute_precision()``: it
costs about twice the Cholesky and pays back only over many single queries (n = 1000:
11-14x faster than from a triangular inverse or a triangular solve when about 170 points
are in reach, 4-5x when all are; ``test_gp_precision_pays_for_single_query``).

The posterior is stored as a block factorisation that ``partial_fit`` can extend without an
O(n^3) refit: a base precision ``P0 = K_00^{-1}`` (from the Cholesky factor of the first
fit) and, for the points appended later, ``W = P0 K_0a`` and the Cholesky factor ``C`` of
the Schur complement ``S = K_aa - K_a0 P0 K_0a``. Then (block inversion)::

    k*^T K_y^{-1} k* = k0^T P0 k0 + |C^{-1} (W^T k0 - ka)|^2,

so a single query only touches the base points whose kernel value exceeds a tolerance plus
the appended points (found through grid strips of the spatial order, ``_gp_kernels``).
That is what keeps the robot's once-per-control-step query cheap.
When the appended part outgrows half the base, the factorisation is folded into a new base.
"""

from __future__ import annotations

import json
import threading
import warnings
from typing import Any

import numpy as np
from numba import njit
from scipy.linalg import cho_solve, cholesky, lapack, solve_triangular
from scipy.optimize import minimize
from scipy.spatial.distance import pdist, squareform
from sklearn.base import BaseEstimator, RegressorMixin

from .._validation import (
    array_to_list,
    as_2d,
    as_array,
    check_bool,
    check_fitted,
    check_format,
    check_more_xy,
    check_number,
    check_xy,
)
from ..errors import ValidationError
from ._gp_kernels import pack_query_state, packed_query, strip_cells

__all__ = ["GaussianProcess", "se_kernel"]

_FORMAT = "bcicore.learners.GaussianProcess"
_PRECISION_LOCK = threading.Lock()  # module level: a lock attribute would not pickle
_F64 = np.dtype(np.float64)


def se_kernel(A: np.ndarray, B: np.ndarray, length_scale: float, signal_std: float):
    """Squared-exponential kernel matrix ``s^2 exp(-|a - b|^2 / (2 l^2))`` (R&W eq. 2.31).

    Parameters
    ----------
    A : ndarray (n, d)
    B : ndarray (m, d)
    length_scale, signal_std : float
        ``l`` (units of A) and ``s``.

    Returns
    -------
    ndarray (n, m)
    """
    A = np.ascontiguousarray(A, dtype=np.float64)
    B = np.ascontiguousarray(B, dtype=np.float64)
    out = np.empty((A.shape[0], B.shape[0]))
    _se_cross(A, B, float(signal_std) ** 2, 0.5 / float(length_scale) ** 2, out)
    return out


#: Kernel entries below ``exp(-UNDERFLOW_ARG) * signal_std^2`` (1.6e-150 of the signal
#: variance) are written as exact zeros. They change nothing at double precision, but in
#: the Cholesky of a spatially ordered ``K_y`` their products underflow to subnormal
#: numbers, and subnormal arithmetic made LAPACK's factorisation 5x slower (n = 1000 on
#: a 20 m floor, l = 0.5 m: 53 ms -> 11 ms, measured). Far pairs also skip ``exp``.
UNDERFLOW_ARG = 345.0

#: Width, in length scales, of the grid strips of the spatial order. Measured 2 to 12
#: alike for the single query (fewer, longer index runs against more inactive points
#: inside them); 2 keeps the order the Cholesky timings above were measured with.
STRIP_WIDTH = 2.0


@njit(cache=True, inline="always")
def _se_entry(a, b, s2, inv2l2):  # pragma: no cover - numba
    """``s2 exp(-|a - b|^2 inv2l2)`` from summed coordinate differences; exact zero beyond
    :data:`UNDERFLOW_ARG`."""
    r2 = 0.0
    for k in range(a.shape[0]):
        t = a[k] - b[k]
        r2 += t * t
    arg = r2 * inv2l2
    return s2 * np.exp(-arg) if arg < UNDERFLOW_ARG else 0.0


@njit(cache=True)
def _se_cross(A, B, s2, inv2l2, out):
    """``out[i, j] = s2 exp(-|A_i - B_j|^2 inv2l2)``, written in place.

    Distances are summed coordinate differences rather than ``|a|^2 + |b|^2 - 2 a.b``,
    which cancels catastrophically for nearby points far from the origin and needs three
    (n, m) temporaries.
    """
    for i in range(A.shape[0]):
        row = out[i]
        for j in range(B.shape[0]):
            row[j] = _se_entry(A[i], B[j], s2, inv2l2)


@njit(cache=True)
def _se_gram_upper(X, s2, inv2l2, noise2, out):
    """Upper triangle (``out[j, i]``, ``i >= j``) of ``K + noise2 I`` into C-ordered ``out``.

    ``out.T`` is then column-major with ``K_y`` in its lower triangle, which is all that
    LAPACK ``potrf(lower)`` reads: the Cholesky runs in place on that view with no copy,
    and only n(n+1)/2 exponentials are computed. The strict lower triangle of ``out`` is
    not written.
    """
    n = X.shape[0]
    for j in range(n):
        row = out[j]
        for i in range(j, n):
            row[i] = _se_entry(X[i], X[j], s2, inv2l2)
        row[j] += noise2


@njit(cache=True)
def _mirror_upper(A):
    """Copy the upper triangle of square ``A`` onto its strict lower triangle, in place.

    Tiled so that both the rows read and the columns written stay in cache (a plain
    transpose loop strides through memory for n in the thousands).
    """
    n = A.shape[0]
    tile = 64
    for ib in range(0, n, tile):
        for jb in range(0, ib + 1, tile):
            for i in range(ib, min(ib + tile, n)):
                for j in range(jb, min(jb + tile, i)):
                    A[i, j] = A[j, i]


def _cholesky_solve(Ky_upper: np.ndarray, Y: np.ndarray):
    """Cholesky factor of ``K_y`` in place, ``alpha = K_y^-1 Y`` and ``log|K_y|``.

    ``Ky_upper`` is C-ordered with ``K_y`` in its upper triangle (as written by
    :func:`_se_gram_upper`; a full symmetric matrix works too). LAPACK ``potrf(lower)``
    runs on the transposed (column-major) view, so no copy is made; the returned factor
    ``L`` (column-major, lower triangle valid) normally shares ``Ky_upper``'s memory.
    Returns None if ``K_y`` is not numerically positive definite.
    """
    L, info = lapack.dpotrf(Ky_upper.T, lower=1, clean=0, overwrite_a=1)
    if info != 0:
        return None
    alpha, _ = lapack.dpotrs(L, Y, lower=1)
    logdet = 2.0 * float(np.sum(np.log(np.diag(L))))
    return L, np.ascontiguousarray(alpha), logdet


def _invert_from_cholesky(L: np.ndarray) -> np.ndarray:
    """Full symmetric ``K_y^-1`` (C-ordered) from the factor of :func:`_cholesky_solve`.

    LAPACK ``potri`` (``trtri`` + ``lauum``, 2n^3/3 flops, a third of ``cho_solve(L, I)``)
    overwrites ``L``; the result is mirrored into a full matrix in the same memory.
    """
    inv, info = lapack.dpotri(L, lower=1, overwrite_c=1)
    if info != 0:  # a zero pivot; cannot happen after a successful potrf
        raise np.linalg.LinAlgError("potri: singular Cholesky factor")
    P = np.ascontiguousarray(inv.T)  # C view of the column-major lower triangle
    _mirror_upper(P)
    return P


def spatial_order(X: np.ndarray, cell: float) -> np.ndarray:
    """Permutation sorting points by grid strip of the first coordinate, then by the
    second (the first if d = 1), then the rest.

    Points near a query then sit in a few contiguous index runs (the single query reads
    the precision in row segments), found by binary search in the strips
    (``_gp_kernels.packed_query``).
    """
    keys = [X[:, j] for j in range(X.shape[1] - 1, 0, -1)] if X.shape[1] > 1 else [X[:, 0]]
    keys.append(strip_cells(X, cell))
    return np.lexsort(keys)


@njit(cache=True)
def _sparse_rows_product(P0, K, WT):
    """``WT = (P0 K)^T`` for symmetric ``P0`` and a sparse ``K`` (zeros skipped).

    Each row of ``P0`` is read once and added to the rows of ``WT`` whose kernel column
    is non-zero there (axpy on contiguous rows).
    """
    n0, k = K.shape
    WT[:, :] = 0.0
    for i in range(n0):
        Pi = P0[i]
        for c in range(k):
            v = K[i, c]
            if v != 0.0:
                Wc = WT[c]
                for j in range(n0):
                    Wc[j] += v * Pi[j]


class GaussianProcess(RegressorMixin, BaseEstimator):
    """Gaussian-process regressor, isotropic SE kernel, Gaussian likelihood.

    Parameters
    ----------
    length_scale : float
        Kernel length scale ``l`` (units of X), > 0.
    signal_std : float
        Prior standard deviation ``s`` of the latent function, > 0.
    noise_std : float
        Observation noise standard deviation ``sigma_n`` (the seed uses 0.1), > 0.
    optimize : bool
        Fit ``length_scale`` and ``signal_std`` by maximising the log marginal likelihood
        (R&W eq. 5.8) from the given values; the noise stays fixed unless
        ``optimize_noise``.
    optimize_noise : bool
        Also fit ``noise_std`` when ``optimize`` is True.
    normalize_mean : bool
        Use the mean of the training outputs (of the first ``fit``) as prior mean instead
        of zero. ``partial_fit`` keeps that mean fixed.
    kernel_tol : float
        In single-query prediction, base points whose kernel value is below
        ``kernel_tol * signal_std**2`` are skipped (0 = use all). The default 1e-12 keeps
        mean and std within 1e-8 of the exact posterior for outputs of order 1.

    Attributes
    ----------
    X_train_ : ndarray (n, d_in)
    length_scale_, signal_std_, noise_std_ : float
        Hyper-parameters in use (fitted when ``optimize``).
    alpha_ : ndarray (n, d_out)
        ``K_y^{-1} (Y - mean)``.
    y_mean_ : ndarray (d_out,)
    log_marginal_likelihood_ : float
        At the first ``fit`` (summed over outputs, R&W eq. 2.30).

    Notes
    -----
    ``fit`` costs one Cholesky factorisation (R&W Algorithm 2.1). The precision that
    the compiled single query and ``partial_fit`` read is formed on their first call, or
    by :meth:`precompute_precision` (about twice the Cholesky; see the module notes).
    """

    def __init__(
        self,
        length_scale: float = 1.0,
        signal_std: float = 1.0,
        noise_std: float = 0.1,
        optimize: bool = False,
        optimize_noise: bool = False,
        normalize_mean: bool = False,
        kernel_tol: float = 1e-12,
    ):
        self.length_scale = length_scale
        self.signal_std = signal_std
        self.noise_std = noise_std
        self.optimize = optimize
        self.optimize_noise = optimize_noise
        self.normalize_mean = normalize_mean
        self.kernel_tol = kernel_tol

    # ------------------------------------------------------------------ fitting
    def _check_params(self) -> tuple[float, float, float]:
        # validation: beyond 1e100 the squared scales overflow (and below 1e-100 underflow)
        l_ = check_number(self.length_scale, "length_scale", 1e-100, 1e100)
        s = check_number(self.signal_std, "signal_std", 1e-100, 1e100)
        sn = check_number(self.noise_std, "noise_std", 1e-100, 1e100)
        for flag in ("optimize", "optimize_noise", "normalize_mean"):
            check_bool(getattr(self, flag), flag)
        tol = self.kernel_tol
        if isinstance(tol, bool) or not isinstance(tol, (int, float)) or not 0 <= tol < 1:
            raise ValidationError("kernel_tol", "a number in [0, 1)", tol)
        return l_, s, sn

    def fit(self, X, y):
        """Fit on inputs ``X`` (n, d_in) and outputs ``y`` (n,) or (n, d_out)."""
        l_, s, sn = self._check_params()
        X, Y, self._y_1d = check_xy(X, y, min_rows=2)
        self.n_features_in_ = X.shape[1]
        self.y_mean_ = Y.mean(axis=0) if self.normalize_mean else np.zeros(Y.shape[1])
        Yc = Y - self.y_mean_
        if self.optimize:
            order = spatial_order(X, STRIP_WIDTH * l_)  # fast Cholesky: see UNDERFLOW_ARG
            X, Yc = X[order], Yc[order]
            l_, s, sn = self._optimize(X, Yc, l_, s, sn)
        self.length_scale_, self.signal_std_, self.noise_std_ = l_, s, sn
        self._set_base(X, Yc)  # ordered for the final length scale
        return self

    @staticmethod
    def _lml_and_grad(theta: np.ndarray, D2: np.ndarray, Yc: np.ndarray, sn0: float):
        """Negative log marginal likelihood (R&W eq. 5.8) and its gradient in log space."""
        l_, s = np.exp(theta[0]), np.exp(theta[1])
        sn = np.exp(theta[2]) if theta.size == 3 else sn0
        n, d_out = Yc.shape
        arg = 0.5 * D2 / (l_ * l_)
        Kf = np.where(arg < UNDERFLOW_ARG, s * s * np.exp(-np.minimum(arg, UNDERFLOW_ARG)),
                      0.0)  # exact zeros far away: see UNDERFLOW_ARG
        Ky = Kf.copy()
        Ky[np.diag_indices(n)] += sn * sn
        fact = _cholesky_solve(Ky, Yc)
        if fact is None:
            return np.inf, np.zeros_like(theta)
        L, alpha, logdet = fact
        Kinv = _invert_from_cholesky(L)  # the gradient needs all of K^-1
        lml = (-0.5 * np.sum(Yc * alpha) - 0.5 * d_out * logdet
               - 0.5 * n * d_out * np.log(2 * np.pi))
        # R&W eq. 5.9: d lml / d theta = 1/2 tr((a a^T - d_out K^-1) dK/dtheta)
        inner = alpha @ alpha.T - d_out * Kinv
        grads = [0.5 * np.sum(inner * (Kf * D2 / (l_ * l_))), np.sum(inner * Kf)]
        if theta.size == 3:
            grads.append(sn * sn * np.trace(inner))
        return -lml, -np.asarray(grads)

    def _optimize(self, X, Yc, l_, s, sn):
        D2 = squareform(pdist(X, "sqeuclidean"))
        theta0 = np.log([l_, s, sn] if self.optimize_noise else [l_, s])
        bounds = [(np.log(1e-3), np.log(1e3))] * theta0.size
        res = minimize(self._lml_and_grad, theta0, args=(D2, Yc, sn), jac=True,
                       method="L-BFGS-B", bounds=bounds)
        if not np.isfinite(res.fun):
            warnings.warn("GP hyper-parameter optimisation failed; keeping the initial "
                          "values", RuntimeWarning, stacklevel=3)
            return l_, s, sn
        th = np.exp(res.x)
        return float(th[0]), float(th[1]), float(th[2]) if th.size == 3 else sn

    def _kernel(self, A, B):
        return se_kernel(A, B, self.length_scale_, self.signal_std_)

    def _set_base(self, X: np.ndarray, Yc: np.ndarray) -> None:
        """Factorise ``K_y`` of the base points (in spatial order): one kernel triangle,
        one Cholesky."""
        order = spatial_order(X, STRIP_WIDTH * self.length_scale_)  # the query's strips
        X, Yc = X[order], Yc[order]
        n = X.shape[0]
        Ky = np.empty((n, n))
        _se_gram_upper(X, self.signal_std_**2, 0.5 / self.length_scale_**2,
                       self.noise_std_**2, Ky)
        fact = _cholesky_solve(Ky, Yc)
        if fact is None:
            raise ValidationError(
                "noise_std", "a value large enough for K + noise_std^2 I to be numerically "
                "positive definite (duplicate inputs with tiny noise?)", self.noise_std_
            )
        L, alpha, logdet = fact
        d_out = Yc.shape[1]
        self.log_marginal_likelihood_ = float(
            -0.5 * np.sum(Yc * alpha) - 0.5 * d_out * logdet
            - 0.5 * n * d_out * np.log(2 * np.pi))
        self.X_train_ = X
        self._Yc = Yc
        self._n0 = n
        # The precision is formed from L on first need (single query, partial_fit): it
        # costs twice the Cholesky and only pays for many single queries; batch
        # predictions use L as scikit-learn does.
        self._L0: np.ndarray | None = L
        self._P0: np.ndarray | None = None
        self._W = np.zeros((n, 0))
        self._C = np.zeros((0, 0))
        self.alpha_ = alpha
        self._a0 = self.alpha_
        self._prepare_fast()

    def precompute_precision(self) -> GaussianProcess:
        """Form the base precision ``K_y^-1`` now rather than at the first need.

        The compiled single query and ``partial_fit`` read the precision; it is formed
        from the Cholesky factor the first time one of them runs (LAPACK ``potri``, in
        place, about twice the cost of the Cholesky itself). Call this after ``fit`` to
        keep that one-off cost out of a control loop. Returns ``self``.
        """
        check_fitted(self, "alpha_")
        self._precision()
        return self

    def _precision(self) -> np.ndarray:
        if self._P0 is None:
            with _PRECISION_LOCK:  # potri overwrites L: two threads must not both run it
                if self._P0 is None:
                    assert self._L0 is not None
                    self._P0 = _invert_from_cholesky(self._L0)
                    self._L0 = None
        return self._P0

    def _base_quad_forms(self, K0: np.ndarray) -> np.ndarray:
        """``k_i^T P0 k_i`` for the rows of ``K0``, from ``L`` while no precision exists."""
        if self._P0 is None:
            with _PRECISION_LOCK:  # L must not be inverted in place while it is read
                if self._P0 is None:  # no point appended yet: R&W Algorithm 2.1, line 5
                    V = solve_triangular(self._L0, K0.T, lower=True, check_finite=False)
                    return np.einsum("ij,ij->j", V, V)
        return np.einsum("ij,ij->i", K0 @ self._P0, K0)

    def _prepare_fast(self) -> None:
        s2 = self.signal_std_**2
        tol = float(self.kernel_tol)
        cutoff_r2 = -2.0 * self.length_scale_**2 * np.log(tol) if tol > 0 else np.inf
        self._hyper = np.array([s2, 0.5 / self.length_scale_**2, cutoff_r2, tol * s2])
        self._X0 = np.ascontiguousarray(self.X_train_[: self._n0])
        self._Xa = np.ascontiguousarray(self.X_train_[self._n0:])
        d_out = self._d_out = self.alpha_.shape[1]
        # one array for the compiled query (each array argument costs its dispatch)
        self._pack = pack_query_state(self._X0, self._Xa, self.alpha_, self.y_mean_,
                                      self._hyper, STRIP_WIDTH * self.length_scale_)
        # the query writes mean and std into one (1, d_out + 1) row: index it once
        self._out_shape = (1, d_out + 1)
        self._mean_at = (0, slice(0, 1)) if self._y_1d else (slice(None), slice(0, d_out))
        self._std_at = (0, slice(d_out, None))

    def partial_fit(self, X, y):
        """Add observations by extending the factorisation (no O(n^3) refit).

        Costs O(n0^2 k) for ``k`` new points on ``n0`` base points (one matrix product
        with the base precision) plus O(k m^2) for the ``m`` points appended so far.
        Calls ``fit`` if the model is not fitted yet.
        """
        if not hasattr(self, "alpha_"):
            return self.fit(X, y)
        Xn, Yn = check_more_xy(X, y, self.n_features_in_, self._Yc.shape[1], "GaussianProcess")
        n0 = self._n0
        P0 = self._precision()
        X0, Xa = self.X_train_[:n0], self.X_train_[n0:]
        K0n = self._kernel(X0, Xn)
        if self.kernel_tol > 0:
            # kernel terms below the tolerance are skipped here as in the single query:
            # W_n = P0 K_0n becomes a sparse-times-dense product (P0 is symmetric)
            K0n[K0n < self._hyper[3]] = 0.0
            WnT = np.empty((Xn.shape[0], n0))
            _sparse_rows_product(P0, K0n, WnT)
            Wn = WnT.T
        else:
            Wn = P0 @ K0n
        Knn = self._kernel(Xn, Xn)
        Knn[np.diag_indices(Xn.shape[0])] += self.noise_std_**2
        # Schur complement blocks: S_an = K_an - W_a^T K_0n, S_nn = K_nn - K_n0 W_n
        Snn = Knn - K0n.T @ Wn
        C = self._C
        if C.shape[0]:
            San = self._kernel(Xa, Xn) - self._W.T @ K0n
            B = solve_triangular(C, San, lower=True, check_finite=False)
            Snn -= B.T @ B
        else:
            B = np.zeros((0, Xn.shape[0]))
        Snn = 0.5 * (Snn + Snn.T)
        try:
            Cn = cholesky(Snn, lower=True, check_finite=False)
        except np.linalg.LinAlgError:
            raise ValidationError(
                "X", "new points whose posterior covariance is positive definite "
                "(numerically duplicate inputs? increase noise_std)", Xn.shape) from None
        m, k = C.shape[0], Xn.shape[0]
        Cbig = np.zeros((m + k, m + k))
        Cbig[:m, :m] = C
        Cbig[m:, :m] = B.T
        Cbig[m:, m:] = Cn
        self._C = Cbig
        self._W = np.ascontiguousarray(np.hstack([self._W, Wn]))
        self.X_train_ = np.vstack([self.X_train_, Xn])
        self._Yc = np.vstack([self._Yc, Yn - self.y_mean_])
        self._update_alpha()
        if m + k > max(n0 // 2, 64):
            self._fold()
        self._prepare_fast()
        return self

    def _update_alpha(self) -> None:
        n0 = self._n0
        Y0, Ya = self._Yc[:n0], self._Yc[n0:]
        a0 = self._a0  # P0 Y0, kept from the base factorisation
        u = cho_solve((self._C, True), Ya - self._W.T @ Y0, check_finite=False)
        self.alpha_ = np.ascontiguousarray(np.vstack([a0 - self._W @ u, u]))

    def _fold(self) -> None:
        """Make every point part of the base precision (block inverse, O(n^2 m))."""
        G = solve_triangular(self._C, self._W.T, lower=True, check_finite=False).T
        Cinv = solve_triangular(self._C, np.eye(self._C.shape[0]), lower=True,
                                check_finite=False)
        top = self._precision() + G @ G.T
        off = -G @ Cinv
        P = np.block([[top, off], [off.T, Cinv.T @ Cinv]])
        P = 0.5 * (P + P.T)
        # the new base in spatial order too, or the single query's strips would miss it
        order = spatial_order(self.X_train_, STRIP_WIDTH * self.length_scale_)
        self._P0 = np.ascontiguousarray(P[order][:, order])
        self.X_train_, self._Yc = self.X_train_[order], self._Yc[order]
        self.alpha_ = np.ascontiguousarray(self.alpha_[order])
        self._a0 = self.alpha_
        self._n0 = self.X_train_.shape[0]
        self._W = np.zeros((self._n0, 0))
        self._C = np.zeros((0, 0))

    # --------------------------------------------------------------- prediction
    def predict(self, X, return_std: bool = False):
        """Posterior mean ``(n, d_out)`` (``(n,)`` if fitted on 1-D y) and latent std ``(n,)``.

        A single query (1-D array of length d_in, or one row) takes a compiled path that
        skips kernel terms below ``kernel_tol``.
        """
        if type(X) is np.ndarray and X.dtype is _F64 \
                and X.size == getattr(self, "n_features_in_", -1) \
                and (X.ndim == 1 or X.ndim == 2 and X.shape[0] == 1):
            # control-loop fast path: no copies, validation inside the compiled kernel
            P0 = self._P0
            if P0 is None:
                P0 = self._precision()
            out = np.empty(self._out_shape)
            if not packed_query(X if X.ndim == 1 else X[0], P0, self._W, self._C,
                                self._pack, out):
                raise ValidationError("X", "finite values (no NaN/inf)", X.tolist())
            return (out[self._mean_at], out[self._std_at]) if return_std \
                else out[self._mean_at]
        check_fitted(self, "alpha_")
        if not hasattr(X, "toarray") and as_array(X, "X").ndim == 1 \
                and self.n_features_in_ > 1:
            X = np.reshape(X, (1, -1))  # one query given as a vector
        Xq = as_2d(X, "X", n_cols=self.n_features_in_, owner="GaussianProcess")
        mean, std = self._predict_batch(Xq, return_std)
        if self._y_1d:
            mean = mean[:, 0]
        return (mean, std) if return_std else mean

    def _predict_batch(self, Xq: np.ndarray, return_std: bool):
        n0 = self._n0
        K0 = self._kernel(Xq, self.X_train_[:n0])
        Ka = self._kernel(Xq, self.X_train_[n0:])
        mean = K0 @ self.alpha_[:n0] + Ka @ self.alpha_[n0:] + self.y_mean_
        if not return_std:
            return mean, None
        q = self._base_quad_forms(K0)
        if self._C.shape[0]:
            R = solve_triangular(self._C, (K0 @ self._W - Ka).T, lower=True,
                                 check_finite=False)
            q += np.einsum("ij,ij->j", R, R)
        var = self.signal_std_**2 - q
        return mean, np.sqrt(np.maximum(var, 0.0))

    # ------------------------------------------------------------ serialisation
    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict: parameters, fitted hyper-parameters and the training data."""
        check_fitted(self, "alpha_")
        return {
            "format": _FORMAT, "version": 1, "params": self.get_params(),
            "length_scale_": self.length_scale_, "signal_std_": self.signal_std_,
            "noise_std_": self.noise_std_, "y_mean_": array_to_list(self.y_mean_),
            "y_1d": bool(self._y_1d), "X": array_to_list(self.X_train_),
            "Y": array_to_list(self._Yc + self.y_mean_),
        }

    @classmethod
    def load_nbytes(cls, data: dict[str, Any]) -> int:
        """Memory :meth:`from_dict` will allocate for ``data``, from its declared size
        (about four n x n float64 matrices: kernel, factor and work copies), so that a
        store can refuse a small crafted state that asks for gigabytes."""
        check_format(data, _FORMAT)
        n = len(data["X"])
        return 4 * 8 * n * n + 64 * n

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> GaussianProcess:
        """Rebuild a fitted model from :meth:`to_dict` (refactorises, O(n^3))."""
        check_format(data, _FORMAT)
        est = cls(**data["params"])
        est._check_params()
        X = as_2d(data["X"], "data['X']", min_rows=2)
        Y = as_2d(data["Y"], "data['Y']", min_rows=2)
        est.length_scale_ = float(data["length_scale_"])
        est.signal_std_ = float(data["signal_std_"])
        est.noise_std_ = float(data["noise_std_"])
        est.y_mean_ = np.asarray(data["y_mean_"], dtype=np.float64)
        est._y_1d = bool(data["y_1d"])
        est.n_features_in_ = X.shape[1]
        est._set_base(X, Y - est.y_mean_)
        return est

    def to_json(self) -> str:
        """:meth:`to_dict` as a JSON string."""
        return json.dumps(self.to_dict())
