"""Generalised regression neural network with Matlab ``newgrnn`` semantics.

Specht, "A general regression neural network", IEEE Trans. Neural Netw. 2(6), 1991; the
hierarchical SSVEP seed calls it an RBF network and builds it with Matlab's
``newgrnn(P, T, spread)``: one radial basis neuron per training point with bias
``b = sqrt(-log 0.5) / spread = 0.8326 / spread`` and a normalised linear output layer::

    a_i(x) = exp(-(b |x - p_i|)^2),    y(x) = sum_i a_i(x) t_i / sum_i a_i(x).

So a neuron answers 0.5 at distance ``spread`` from its centre. Unlike Matlab, the
weights are computed relative to the nearest centre, so queries far from all data give the
nearest neighbour's target instead of 0/0.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np
from numba import njit
from sklearn.base import BaseEstimator, RegressorMixin

from .._validation import (
    array_to_list,
    as_2d,
    as_array,
    check_fitted,
    check_format,
    check_more_xy,
    check_positive,
    check_xy,
)

__all__ = ["GRNN", "GRNN_BIAS", "grnn_predict_numpy"]

GRNN_BIAS = float(np.sqrt(-np.log(0.5)))  # 0.8326, Matlab's newgrnn constant
_FORMAT = "bcicore.learners.GRNN"


@njit(cache=True)
def _grnn_predict(Xq, P, T, b2, want_std, mean, std):
    """Normalised RBF output (and kernel-weighted spread of the targets) per query."""
    n, d = P.shape
    d_out = T.shape[1]
    w = np.empty(n)
    for q in range(Xq.shape[0]):
        rmin = np.inf
        for i in range(n):
            acc = 0.0
            for j in range(d):
                t = Xq[q, j] - P[i, j]
                acc += t * t
            w[i] = acc
            if acc < rmin:
                rmin = acc
        wsum = 0.0
        for o in range(d_out):
            mean[q, o] = 0.0
        for i in range(n):
            e = -b2 * (w[i] - rmin)
            wi = np.exp(e) if e > -700.0 else 0.0  # avoids slow denormal exp()
            w[i] = wi
            wsum += wi
            if wi != 0.0:
                for o in range(d_out):
                    mean[q, o] += wi * T[i, o]
        for o in range(d_out):
            mean[q, o] /= wsum
        if want_std:
            sq = 0.0
            for i in range(n):
                if w[i] != 0.0:
                    for o in range(d_out):
                        dev = T[i, o] - mean[q, o]
                        sq += w[i] * dev * dev
            std[q] = np.sqrt(sq / (wsum * d_out))


def grnn_predict_numpy(Xq: np.ndarray, P: np.ndarray, T: np.ndarray, spread: float):
    """Plain-numpy reference of :class:`GRNN` prediction (mean, spread)."""
    b = GRNN_BIAS / spread
    r2 = ((Xq[:, None, :] - P[None, :, :]) ** 2).sum(-1)
    w = np.exp(-(b**2) * (r2 - r2.min(axis=1, keepdims=True)))
    w /= w.sum(axis=1, keepdims=True)
    mean = w @ T
    var = np.einsum("qi,qio->q", w, (T[None, :, :] - mean[:, None, :]) ** 2) / T.shape[1]
    return mean, np.sqrt(var)


class GRNN(RegressorMixin, BaseEstimator):
    """Generalised regression neural network (Matlab ``newgrnn``).

    Parameters
    ----------
    spread : float
        Distance (units of X) at which a neuron's output falls to 0.5, > 0.

    Attributes
    ----------
    X_train_ : ndarray (n, d_in)
        Neuron centres (the training inputs).
    Y_train_ : ndarray (n, d_out)
        Output-layer weights (the training targets).

    Notes
    -----
    ``predict(X, return_std=True)`` also returns the kernel-weighted standard deviation
    of the targets around the prediction (root mean over outputs). It measures
    disagreement of nearby targets, not data density: a GRNN has no posterior variance.
    """

    def __init__(self, spread: float = 1.0):
        self.spread = spread

    def fit(self, X, y):
        """Store the centres ``X`` (n >= 2, d_in) and targets ``y`` (n,) or (n, d_out)."""
        check_positive(self.spread, "spread")
        X, Y, self._y_1d = check_xy(X, y, min_rows=2)
        self.X_train_, self.Y_train_ = X, Y
        self.n_features_in_ = X.shape[1]
        return self

    def partial_fit(self, X, y):
        """Add neurons for new samples (a GRNN has nothing else to update)."""
        if not hasattr(self, "X_train_"):
            return self.fit(X, y)
        Xn, Yn = check_more_xy(X, y, self.n_features_in_, self.Y_train_.shape[1], "GRNN")
        self.X_train_ = np.vstack([self.X_train_, Xn])
        self.Y_train_ = np.vstack([self.Y_train_, Yn])
        return self

    def predict(self, X, return_std: bool = False):
        """Network output ``(n, d_out)`` (``(n,)`` for 1-D y) and optionally the spread."""
        check_fitted(self, "X_train_")
        spread = check_positive(self.spread, "spread")
        if not hasattr(X, "toarray") and as_array(X, "X").ndim == 1 \
                and self.n_features_in_ > 1:
            X = np.reshape(X, (1, -1))  # one query given as a vector
        Xq = as_2d(X, "X", n_cols=self.n_features_in_,
                   owner="GRNN")
        mean = np.empty((Xq.shape[0], self.Y_train_.shape[1]))
        std = np.empty(Xq.shape[0])
        _grnn_predict(Xq, self.X_train_, self.Y_train_, (GRNN_BIAS / spread) ** 2,
                      return_std, mean, std)
        if self._y_1d:
            mean = mean[:, 0]
        return (mean, std) if return_std else mean

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict: parameters and the neurons."""
        check_fitted(self, "X_train_")
        return {"format": _FORMAT, "version": 1, "params": self.get_params(),
                "y_1d": bool(self._y_1d), "X": array_to_list(self.X_train_),
                "Y": array_to_list(self.Y_train_)}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> GRNN:
        """Rebuild from :meth:`to_dict`."""
        check_format(data, _FORMAT)
        est = cls(**data["params"]).fit(data["X"], data["Y"])
        est._y_1d = bool(data["y_1d"])
        return est

    def to_json(self) -> str:
        """:meth:`to_dict` as a JSON string."""
        return json.dumps(self.to_dict())
