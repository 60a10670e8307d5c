"""xDAWN spatial filters, xDAWN covariances, and the Riemannian tangent space.

* xDAWN (Rivet et al., "xDAWN algorithm to enhance evoked potentials", IEEE TBME 56(8),
  2009): filters :math:`V` maximising the evoked-to-total power ratio, from the
  generalised eigenproblem :math:`\\bar P \\bar P^\\top v = \\lambda\\, \\bar C_x v`
  (:math:`\\bar P` the class-average epoch, :math:`\\bar C_x` the mean epoch covariance).
* xDAWN covariances (Barachant & Congedo, "A plug&play P300 BCI using information
  geometry", arXiv:1409.0107, 2014): covariance of the super-trial
  :math:`[V_1^\\top \\bar P_1; V_2^\\top \\bar P_2; V^\\top X]`, estimated with the
  oracle approximating shrinkage (OAS, Chen et al., IEEE TSP 58(10), 2010).
* Tangent space (Barachant et al., IEEE TBME 59(4), 2012): :math:`s = \\mathrm{upper}
  (\\log(M^{-1/2} C M^{-1/2}))` with off-diagonal terms times :math:`\\sqrt2`, around the
  Riemannian (Karcher) mean :math:`M` of the training matrices.
"""

from __future__ import annotations

import numpy as np
from scipy import linalg

from .._validation import check_channels, check_epochs, check_fitted, check_int, check_labels
from ..errors import ValidationError
from .preprocessing import EpochTransformer
from .symeig import eigh_small

__all__ = ["Xdawn", "XdawnCovariances", "TangentSpace", "oas_covariances", "riemann_mean",
           "riemann_mean_reference"]


def _mean_covariance(X):
    """:math:`\\bar C_x = \\frac{1}{N T}\\sum_n X_n X_n^\\top` of epochs ``X``."""
    return np.einsum("nct,ndt->cd", X, X) / (X.shape[0] * X.shape[2])


def _xdawn(X, mask, n_filters, reg=1e-9, Cx=None):
    """Top ``n_filters`` xDAWN filters (columns) for the epochs selected by ``mask``.

    ``Cx``: :func:`_mean_covariance` of ``X`` when the caller has it already.
    """
    P = X[mask].mean(axis=0)
    Cs = P @ P.T / P.shape[1]
    Cx = _mean_covariance(X) if Cx is None else Cx
    Cx = Cx + reg * np.trace(Cx) / Cx.shape[0] * np.eye(Cx.shape[0]) + 1e-300 * np.eye(len(Cx))
    evals, evecs = linalg.eigh(Cs, Cx)
    order = np.argsort(evals)[::-1][:n_filters]
    V = evecs[:, order]
    return V / np.linalg.norm(V, axis=0, keepdims=True), P


def _check_n_filters(n_filters):
    return check_int(n_filters, "n_filters")


class _SupervisedEpochTransformer(EpochTransformer):
    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.target_tags.required = True
        return tags


class Xdawn(_SupervisedEpochTransformer):
    """Project epochs on the target class's xDAWN filters: :math:`V^\\top X`.

    Parameters
    ----------
    n_filters : int
        Number of filters (at most the number of channels).

    Attributes
    ----------
    filters_ : ndarray, shape (n_channels, n_filters)
    """

    def __init__(self, n_filters: int = 4):
        self.n_filters = n_filters

    def fit(self, X, y):
        """Filters for the target class (the last of ``classes_``); returns self."""
        return self._fit_checked(X, y)

    def _fit(self, Xc, y):
        nf = _check_n_filters(self.n_filters)
        self.classes_, idx = check_labels(y, Xc.shape[0], multiclass=True)
        self.filters_, _ = _xdawn(Xc, idx == self.classes_.size - 1, min(nf, Xc.shape[1]))
        return self

    def transform(self, X):
        """Filtered epochs ``(n_epochs, n_filters, n_times)``."""
        return self.apply_checked(self._check_transform(X, "filters_"))

    def apply_checked(self, X):
        return self.filters_.T @ X


def oas_covariances(Z):
    """OAS-shrunk covariance of each ``Z[i]`` (channels x samples), rows centred.

    :math:`\\hat\\Sigma = (1-\\rho) S + \\rho\\,\\mu I`, :math:`\\mu = \\mathrm{tr}(S)/p`,
    :math:`\\rho = \\min\\bigl(1, \\frac{\\overline{S^2} + \\mu^2}{(n+1)(\\overline{S^2} -
    \\mu^2/p)}\\bigr)` (Chen et al. 2010, eq. 23, in the form scikit-learn's ``oas`` uses).
    """
    Z = Z - Z.mean(axis=2, keepdims=True)
    return _oas_shrink(Z @ np.swapaxes(Z, 1, 2) / Z.shape[2], Z.shape[2])


def _oas_shrink(S, n):
    """OAS shrinkage of sample covariances ``S`` (n_matrices, p, p) of ``n`` samples."""
    p = S.shape[1]
    mu = np.trace(S, axis1=1, axis2=2) / p
    a = np.mean(S**2, axis=(1, 2))
    num = a + mu**2
    den = (n + 1) * (a - mu**2 / p)
    rho = np.where(den > 0, np.minimum(num / np.where(den > 0, den, 1.0), 1.0), 1.0)
    # a relative ridge of 1e-12 keeps flat (all-constant) super-trials positive definite
    ridge = rho * mu + 1e-12 * np.maximum(mu, 1e-12)
    return (1 - rho)[:, None, None] * S + ridge[:, None, None] * np.eye(p)


class XdawnCovariances(_SupervisedEpochTransformer):
    """Covariances of xDAWN super-trials (both classes' filters and prototypes).

    Parameters
    ----------
    n_filters : int
        Filters per class (pyriemann's ``nfilter``).

    Attributes
    ----------
    filters_ : ndarray, shape (n_channels, n_classes * n_filters)
    prototypes_ : ndarray, shape (n_classes * n_filters, n_times)
    """

    def __init__(self, n_filters: int = 4):
        self.n_filters = n_filters

    def fit(self, X, y):
        """xDAWN filters and filtered class averages; returns self."""
        return self._fit_checked(X, y)

    def _fit(self, Xc, y):
        nf = min(_check_n_filters(self.n_filters), Xc.shape[1])
        self.classes_, idx = check_labels(y, Xc.shape[0], multiclass=True)
        filters, protos = [], []
        Cx = _mean_covariance(Xc)
        for c in range(self.classes_.size):
            V, P = _xdawn(Xc, idx == c, nf, Cx=Cx)
            filters.append(V)
            protos.append(V.T @ P)
        self.filters_ = np.concatenate(filters, axis=1)
        self.prototypes_ = np.concatenate(protos, axis=0)
        return self

    def transform(self, X):
        """OAS covariance matrices ``(n_epochs, 4 n_filters, 4 n_filters)``."""
        return self.apply_checked(self._check_transform(X, "filters_"))

    def apply_checked(self, X):
        # oas_covariances of [prototypes; V^T X] by blocks: the prototype block is the
        # same for every epoch, so it is computed (and centred) once
        n = X.shape[2]
        P = self.prototypes_ - self.prototypes_.mean(axis=1, keepdims=True)
        F = self.filters_.T @ X
        F -= F.mean(axis=2, keepdims=True)
        k, m = P.shape[0], F.shape[1]
        S = np.empty((X.shape[0], k + m, k + m))
        S[:, :k, :k] = P @ P.T / n
        S[:, :k, k:] = P @ np.swapaxes(F, 1, 2) / n
        S[:, k:, :k] = np.swapaxes(S[:, :k, k:], 1, 2)
        S[:, k:, k:] = F @ np.swapaxes(F, 1, 2) / n
        return _oas_shrink(S, n)


def _eig_fun(C, fun):
    """:math:`U f(\\Lambda) U^\\top` of symmetric matrices (batched)."""
    evals, evecs = eigh_small(C)
    return (evecs * fun(evals)[..., None, :]) @ np.swapaxes(evecs, -1, -2)


def _sqrt_isqrt(M):
    """:math:`M^{1/2}` and :math:`M^{-1/2}` of one SPD matrix (one eigendecomposition)."""
    evals, evecs = eigh_small(M)
    root = np.sqrt(evals)
    return (evecs * root) @ evecs.T, (evecs / root) @ evecs.T


def _mean_logs(C, M_isqrt):
    """Logarithms :math:`\\log(M^{-1/2} C_i M^{-1/2})` of every matrix (the costly step)."""
    return _eig_fun(M_isqrt @ C @ M_isqrt, np.log)


def riemann_mean_reference(C, tol=1e-8, max_iter=50):
    """Karcher mean by plain fixed-point iteration (the definition :func:`riemann_mean` meets).

    From the arithmetic mean, :math:`M \\leftarrow M^{1/2}\\exp(T)M^{1/2}` with
    :math:`T = \\frac1N\\sum_i \\log(M^{-1/2} C_i M^{-1/2})` until
    :math:`\\lVert T\\rVert_F < \\mathrm{tol}` (Moakher, SIAM J. Matrix Anal. Appl. 26(3),
    2005; pyriemann's ``mean_riemann`` with unit step).
    """
    M = C.mean(axis=0)
    for _ in range(max_iter):
        Mh, Mih = _sqrt_isqrt(M)
        T = _mean_logs(C, Mih).mean(axis=0)
        M = Mh @ _eig_fun(T, np.exp) @ Mh
        if np.linalg.norm(T) < tol:
            break
    return M


def _karcher(C, tol=1e-8, max_iter=50, memory=3):
    """Karcher mean ``M``, :math:`M^{-1/2}` and the logs of every matrix at ``M``.

    The fixed point of :func:`riemann_mean_reference`, reached in fewer evaluations of
    the :math:`N` logarithms (each one batched eigendecomposition, the whole cost):

    * start at the geometric mean of the arithmetic and harmonic means,
      :math:`A \\# H = A^{1/2}(A^{-1/2} H A^{-1/2})^{1/2} A^{1/2}` (the Karcher mean of
      two matrices; it lies between the two, like the Karcher mean of all);
    * Anderson mixing of the fixed-point map (Walker & Ni, SIAM J. Numer. Anal. 49(4),
      2011) with ``memory`` past iterates, in the coordinates
      :math:`M = B^{1/2}\\exp(S)B^{1/2}` around the start :math:`B` (a vector space, so
      iterates can be combined); a step that does not shrink :math:`\\lVert T\\rVert`
      restarts from the plain fixed-point step.

    Stops, as the reference, once :math:`\\lVert T(M)\\rVert_F < \\mathrm{tol}`, and
    returns that ``M`` with the logs it was checked on (the training tangent vectors).
    On covariance matrices of p300-unicorn it needs 7 evaluations where the plain
    iteration needs 11.
    """
    A = C.mean(axis=0)
    Ah, Aih = _sqrt_isqrt(A)
    H = np.linalg.inv(np.linalg.inv(C).mean(axis=0))
    B = Ah @ _eig_fun(Aih @ H @ Aih, np.sqrt) @ Ah
    B = (B + B.T) / 2
    Bh, Bih = _sqrt_isqrt(B)
    S = np.zeros_like(B)
    G_hist = []  # Anderson history: fixed-point images and residuals
    F_hist = []
    best = np.inf
    for _ in range(max_iter):
        M = Bh @ _eig_fun(S, np.exp) @ Bh
        M = (M + M.T) / 2
        Mh, Mih = _sqrt_isqrt(M)
        logs = _mean_logs(C, Mih)
        T = logs.mean(axis=0)
        size = float(np.linalg.norm(T))
        if size < tol:
            break
        # the plain fixed-point step, in the coordinates around B
        G = _eig_fun(Bih @ (Mh @ _eig_fun(T, np.exp) @ Mh) @ Bih, np.log).ravel()
        if size >= best:  # no progress: forget the history, take the plain step
            G_hist, F_hist = [], []
        best = min(best, size)
        G_hist, F_hist = (G_hist + [G])[-(memory + 1):], (F_hist + [G - S.ravel()])[-(memory + 1):]
        if len(F_hist) == 1:
            step = G
        else:
            dF = np.diff(np.array(F_hist), axis=0).T
            dG = np.diff(np.array(G_hist), axis=0).T
            gamma = np.linalg.lstsq(dF, F_hist[-1], rcond=None)[0]
            step = G - dG @ gamma
        S = step.reshape(B.shape)
        S = (S + S.T) / 2
    return M, Mih, logs


def riemann_mean(C, tol=1e-8, max_iter=50):
    """Karcher mean of SPD matrices under the affine-invariant metric.

    The matrix :math:`M` with :math:`\\lVert \\frac1N\\sum_i \\log(M^{-1/2} C_i M^{-1/2})
    \\rVert_F < \\mathrm{tol}` (the fixed point of :func:`riemann_mean_reference`), found
    by an accelerated iteration (see :func:`_karcher`).
    """
    return _karcher(C, tol, max_iter)[0]


class TangentSpace(EpochTransformer):
    """Map SPD matrices to the tangent space at their Riemannian mean (vectors).

    Input is ``(n_matrices, p, p)``; output ``(n_matrices, p (p + 1) / 2)``.

    Attributes
    ----------
    reference_ : ndarray, shape (p, p)
        The Karcher mean of the training matrices.
    """

    def fit(self, X, y=None):
        """Riemannian mean of the training matrices; returns self."""
        return self._fit_checked(X, y, self._check_spd)

    def _fit(self, C, y):
        self.reference_, self.reference_isqrt_, _ = _karcher(C)
        return self

    def fit_apply(self, C, y=None):
        # the mean's last iteration computed the training logs at reference_ already
        self._fit_shapes(C, C)
        self.reference_, self.reference_isqrt_, logs = _karcher(C)
        return self._vectors(logs)

    @staticmethod
    def _check_spd(X):
        C = check_epochs(X, allow_2d=False)
        if C.shape[1] != C.shape[2]:
            raise ValidationError("X", "square (n, p, p) SPD matrices", C.shape)
        try:  # a Cholesky factor exists iff positive definite, at a fraction of eigvalsh
            np.linalg.cholesky(C)
        except np.linalg.LinAlgError:
            raise ValidationError("X", "symmetric positive definite matrices",
                                  "a matrix with eigenvalue <= 0") from None
        return C

    def transform(self, X):
        """Tangent vectors (upper triangle, off-diagonal scaled by sqrt(2))."""
        check_fitted(self, "reference_")
        C = self._check_spd(X)
        check_channels(self, C, X)
        return self.apply_checked(C)

    def apply_checked(self, C):
        return self._vectors(_mean_logs(C, self.reference_isqrt_))

    @staticmethod
    def _vectors(L):
        iu = np.triu_indices(L.shape[1])
        coef = np.where(iu[0] == iu[1], 1.0, np.sqrt(2.0))
        return L[:, iu[0], iu[1]] * coef
