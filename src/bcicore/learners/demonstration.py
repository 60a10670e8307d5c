"""Programming by demonstration: DTW-aligned demos -> GMM on (time, state) -> GMR.

The P300 seed's recipe after Calinon, Guenter & Billard (IEEE Trans. SMC-B 37(2), 2007):
demonstrations of different lengths are aligned by DTW to a reference, a time input
``t in [0, 1]`` is added, a GMM is fitted on the joint ``(t, x)`` data, and reproduction is
GMR of ``x`` given ``t`` (mean and covariance at every step).

Orientation blocks given as unit quaternions are normalised and sign-aligned (``q`` and
``-q`` are the same rotation; averaging them would cancel) before fitting, and the
reproduced mean quaternions are normalised and made sign-continuous again.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import Any

import numpy as np
from sklearn.base import BaseEstimator

from .._validation import (
    array_to_list,
    as_array,
    check_fitted,
    check_format,
    check_int,
    check_nonnegative,
    check_number,
    check_numbers,
    check_option,
    check_random_state,
)
from ..errors import ValidationError
from .dtw import align_demonstrations, check_demos
from .gmm import GaussianMixture, per_feature_ridge
from .gmr import GMR

__all__ = ["DemonstrationModel", "normalize_quaternions"]

_FORMAT = "bcicore.learners.DemonstrationModel"
#: Default start and ``reg_time`` (units of the squared component width) of
#: DemonstrationModel, chosen together by leave-one-demonstration-out cross-validation
#: (docs/learners.md).
INIT = "time-bins"
REG_TIME = 0.01


def normalize_quaternions(Q: np.ndarray, reference: np.ndarray | None = None) -> np.ndarray:
    """Unit quaternions ``(T, 4)``, signs made continuous along time.

    The first sample is flipped to the hemisphere of ``reference`` (if given), every next
    sample to the hemisphere of its predecessor.
    """
    norm = np.linalg.norm(Q, axis=1, keepdims=True)
    if np.any(norm < 1e-12):
        raise ValidationError("quaternion", "non-zero 4-vectors", "a zero quaternion")
    Q = Q / norm
    out = Q.copy()
    prev = reference if reference is not None else Q[0]
    for t in range(Q.shape[0]):
        if np.dot(out[t], prev) < 0:
            out[t] = -out[t]
        prev = out[t]
    return out


def time_ridge(reg_covar: Any, reg_time: Any, n_components: int,
               n_features: int) -> np.ndarray:
    """The ridge per column of ``(t, state)`` data: ``reg_covar``, plus
    ``reg_time / n_components**2`` on the phase column 0 (see :class:`DemonstrationModel`)."""
    reg = per_feature_ridge(reg_covar, n_features)
    reg[0] += check_nonnegative(reg_time, "reg_time") / n_components**2
    return reg


class DemonstrationModel(BaseEstimator):
    """GMM/GMR trajectory model learned from demonstrations (the ``gmm-gmr`` plugin).

    Parameters
    ----------
    n_components : int
        Gaussians of the joint (time, state) mixture.
    align : {"dtw", None}
        "dtw": warp the demos onto a reference demo (same length); None: each demo keeps
        its own samples with time normalised to [0, 1].
    reference : "medoid" or int
        DTW reference demo (see :func:`align_demonstrations`).
    window : int or None
        Sakoe-Chiba band for DTW.
    quaternion_dims : sequence of int
        First column of each 4-column quaternion block (w, x, y, z in any fixed order).
    init, max_iter, tol, reg_covar, random_state, n_init
        Passed to :class:`GaussianMixture`. The default start here is ``"time-bins"``
        (equal time slices, Calinon's choice; deterministic, so ``random_state`` does
        not matter), chosen together with ``reg_time`` (below).
    reg_time : float
        Variance added to the time column of every component, in units of the squared
        component width ``(1 / n_components)^2`` of the phase in [0, 1] (so it does not
        depend on the units of the state, and means the same at any ``n_components``):
        a floor on how short a stretch of the motion one Gaussian may cover, so GMR
        blends neighbouring components instead of switching between them. 0 leaves the
        time column with ``reg_covar`` alone. The defaults of ``init`` and
        ``reg_time`` were chosen together by leave-one-demonstration-out
        cross-validation inside the training demonstrations of the dev shapes
        (docs/learners.md).

    Attributes
    ----------
    gmr_ : GMR
        Conditional model of the state given time.
    mean_demo_ : ndarray (T_ref, D)
        Mean of the aligned demonstrations (None when ``align`` is None).
    n_steps_ : int
        Length of the aligned demos (or of the longest demo).
    """

    def __init__(self, n_components: int = 8, align: str | None = "dtw",
                 reference="medoid", window: int | None = None,
                 quaternion_dims: Sequence[int] = (), init: str = INIT,
                 max_iter: int = 100, tol: float = 1e-4, reg_covar: float = 1e-6,
                 random_state=None, n_init: int = 1, reg_time: float = REG_TIME):
        self.n_components = n_components
        self.align = align
        self.reference = reference
        self.window = window
        self.quaternion_dims = quaternion_dims
        self.init = init
        self.max_iter = max_iter
        self.tol = tol
        self.reg_covar = reg_covar
        self.random_state = random_state
        self.n_init = n_init
        self.reg_time = reg_time

    def _quat_blocks(self, D: int) -> list[int]:
        blocks = [int(q) for q in self.quaternion_dims]
        for q in blocks:
            if q < 0 or q + 4 > D:
                raise ValidationError("quaternion_dims", f"block starts in [0, {D - 4}]", q)
        return blocks

    def _prepare(self, demos: list[np.ndarray]) -> list[np.ndarray]:
        blocks = self._quat_blocks(demos[0].shape[1])
        if not blocks:
            return demos
        out: list[np.ndarray] = []
        for d in demos:
            d = d.copy()
            for q in blocks:
                # every demo's first quaternion goes to the first demo's hemisphere
                ref = normalize_quaternions(demos[0][:1, q:q + 4])[0] if out else None
                d[:, q:q + 4] = normalize_quaternions(d[:, q:q + 4], ref)
            out.append(d)
        return out

    def fit(self, demos, y=None):
        """Learn from ``demos``: a list of ``(T_i, D)`` arrays (T_i >= 2) or ``(n, T, D)``."""
        # validation of the parameters before any work
        check_option(self.align, "align", ("dtw", None))
        if not (self.reference == "medoid" if isinstance(self.reference, str) else
                isinstance(self.reference, int) and not isinstance(self.reference, bool)
                and self.reference >= 0):
            raise ValidationError("reference", "'medoid' or the index of a demonstration",
                                  self.reference)
        check_numbers(self.quaternion_dims, "quaternion_dims", 0, 10_000, integer=True,
                      min_len=0, distinct=True)
        check_number(self.window, "window", 1, 10**9, allow_none=True)
        check_int(self.max_iter, "max_iter", 1, 10**6)
        check_int(self.n_init, "n_init", 1, 10_000)
        check_number(self.tol, "tol", 0.0, 1e6)
        check_random_state(self.random_state)
        ds = self._prepare(check_demos(demos))
        if self.align == "dtw":
            aligned, self.reference_index_ = align_demonstrations(ds, self.reference,
                                                                   self.window)
            blocks = self._quat_blocks(aligned.shape[2])
            for k in range(aligned.shape[0]):
                for q in blocks:  # averaging during warping denormalises quaternions
                    aligned[k, :, q:q + 4] = normalize_quaternions(
                        aligned[k, :, q:q + 4], aligned[0, 0, q:q + 4])
            ds = list(aligned)
            self.mean_demo_ = aligned.mean(axis=0)
        else:
            self.mean_demo_ = None
        Z = np.vstack([np.column_stack([np.linspace(0.0, 1.0, len(d)), d]) for d in ds])
        K = check_int(self.n_components, "n_components", 1)
        reg = time_ridge(self.reg_covar, self.reg_time, K, Z.shape[1])
        gmr = GMR(K, input_dims=(0,), init=self.init,
                  max_iter=self.max_iter, tol=self.tol, reg_covar=reg,
                  random_state=self.random_state, n_init=self.n_init)
        self.gmr_ = gmr.fit(Z)
        self.n_steps_ = int(max(len(d) for d in ds))
        self.n_features_in_ = ds[0].shape[1]
        return self

    def _times(self, t) -> np.ndarray:
        if isinstance(t, (int, np.integer)) and not isinstance(t, bool):
            n = check_int(t, "n_steps", 2, 10_000_000)  # beyond: memory, not a trajectory
            return np.linspace(0.0, 1.0, n)
        arr = as_array(t, "t", np.float64)
        if arr.ndim != 1 or arr.size == 0 or not np.isfinite(arr).all():
            raise ValidationError("t", "an int n_steps >= 2 or a finite 1-D array of times",
                                  arr.shape)
        return arr

    def reproduce(self, t=None):
        """GMR mean ``(n, D)`` and covariance ``(n, D, D)``.

        Parameters
        ----------
        t : int or array or None
            Number of evenly spaced steps over [0, 1], or the phase values themselves;
            None = ``n_steps_``.
        """
        check_fitted(self, "gmr_")
        times = self._times(self.n_steps_ if t is None else t)
        mean, cov = self.gmr_.predict(times[:, None], return_cov=True)
        for q in self._quat_blocks(mean.shape[1]):
            mean[:, q:q + 4] = normalize_quaternions(mean[:, q:q + 4])
        return mean, cov

    def rmse_to_mean_demo(self) -> float:
        """RMSE (units of the data) of the reproduction to the mean aligned demo."""
        check_fitted(self, "gmr_")
        if self.mean_demo_ is None:
            raise ValidationError("align", "'dtw' (a mean demo needs aligned demos)", None)
        mean, _ = self.reproduce(self.mean_demo_.shape[0])
        return float(np.sqrt(np.mean(np.sum((mean - self.mean_demo_) ** 2, axis=1))))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict: parameters, the GMR and the mean demo."""
        check_fitted(self, "gmr_")
        params = self.get_params()
        params["quaternion_dims"] = [int(q) for q in params["quaternion_dims"]]
        if not (params["random_state"] is None or isinstance(params["random_state"], int)):
            params["random_state"] = None
        return {"format": _FORMAT, "version": 1, "params": params,
                "gmr": self.gmr_.to_dict(), "n_steps": self.n_steps_,
                "n_features": self.n_features_in_,
                "mean_demo": None if self.mean_demo_ is None else array_to_list(
                    self.mean_demo_)}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> DemonstrationModel:
        """Rebuild from :meth:`to_dict`."""
        check_format(data, _FORMAT)
        est = cls(**data["params"])
        est.gmr_ = GMR.from_dict(data["gmr"])
        est.n_steps_ = int(data["n_steps"])
        est.n_features_in_ = int(data["n_features"])
        md = data["mean_demo"]
        est.mean_demo_ = None if md is None else np.asarray(md, dtype=np.float64)
        return est

    def to_json(self) -> str:
        """:meth:`to_dict` as a JSON string."""
        return json.dumps(self.to_dict())


def _gmm_from_sklearn(sk) -> GaussianMixture:  # used by the example and the benchmark
    return GaussianMixture.from_parameters(sk.weights_, sk.means_, sk.covariances_)
