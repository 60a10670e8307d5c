"""Calibrated P300 scores: class-conditional likelihoods of out-of-fold classifier scores.

A speller decides from the product of per-flash evidence, so the evidence must be a
true likelihood ratio. Following BciPy's approach (Memmott et al., "BciPy: brain-computer
interface software in Python", Brain-Computer Interfaces 8, 2021: kernel density
estimates of target / non-target classifier scores), :class:`ScoreLikelihoods` estimates
:math:`p(s \\mid T)` and :math:`p(s \\mid N)` from scores the classifier gave to training
epochs it had *not* seen (out-of-fold), and returns

.. math:: \\lambda(s) = \\log p(s \\mid T) - \\log p(s \\mid N).

Each density is a Gaussian kernel density estimate (Silverman's bandwidth
:math:`h = 0.9 \\min(\\hat\\sigma, \\mathrm{IQR}/1.34)\\, n^{-1/5}`) mixed with one
pseudo-observation spread uniformly over the score range,

.. math:: p(s \\mid c) = \\frac{n_c\\, \\hat f_c(s) + a\\, u(s)}{n_c + a},

so a score beyond every training epoch of one class cannot produce an unbounded ratio;
outside the training range :math:`\\lambda` is held at its value at the edge. A larger
score of a discriminant should never be weaker evidence for "target", so
:math:`\\lambda` is made non-decreasing by isotonic regression on the grid (weighted by
the pooled density), which removes the wiggles a kernel estimate has where one class
has few scores.
:class:`CalibratedP300` wraps any P300 classifier with it; the speller's posterior
(:class:`~bcicore.p300.speller.SpellerDecoder`) then sums :math:`\\lambda` over the
flashes of each row and column.
"""

from __future__ import annotations

import numpy as np
from sklearn.base import BaseEstimator, ClassifierMixin, clone
from sklearn.model_selection import StratifiedKFold

from .._validation import check_epochs, check_fitted, check_int, check_labels, is_real
from ..errors import DataFormatError, ValidationError
from .ensemble import P300EnsembleClassifier, stored_model_class
from .storage import StoredModel, to_jsonable

__all__ = ["ScoreLikelihoods", "CalibratedP300", "out_of_fold_scores"]


def _silverman(x: np.ndarray) -> float:
    sd = float(x.std(ddof=1)) if x.size > 1 else 0.0
    q75, q25 = np.percentile(x, [75, 25])
    spread = min(sd, (q75 - q25) / 1.34) if q75 > q25 else sd
    return 0.9 * spread * x.size ** (-0.2) if spread > 0 else 0.0


class ScoreLikelihoods:
    """Log-likelihood ratio :math:`\\lambda(s)` of target vs non-target for 1-D scores.

    Parameters
    ----------
    pseudo_count : float
        :math:`a`, uniform pseudo-observations mixed into each class's density (>= 0).
    n_grid : int
        :math:`\\lambda` is tabulated on this many points over the score range and
        interpolated linearly (plain arrays, so it stores as JSON + npz).

    Attributes
    ----------
    grid_, llr_ : ndarray, shape (n_grid,)
        Score grid and :math:`\\lambda` on it.
    bandwidths_ : ndarray, shape (2,)
        Kernel bandwidths (non-target, target).
    """

    def __init__(self, pseudo_count: float = 1.0, n_grid: int = 512):
        self.pseudo_count = pseudo_count
        self.n_grid = n_grid

    def fit(self, scores, y) -> ScoreLikelihoods:
        """Estimate both densities from ``scores`` with labels ``y`` (1 = target)."""
        s = np.asarray(scores, dtype=np.float64)
        if s.ndim != 1 or s.size == 0:
            raise ValidationError("scores", "a non-empty 1-D array", s.shape)
        if not np.isfinite(s).all():
            raise ValidationError("scores", "finite values (no NaN or inf)", "NaN/inf")
        _, y01 = check_labels(y, s.size)
        if not (is_real(self.pseudo_count) and self.pseudo_count >= 0):
            raise ValidationError("pseudo_count", "a number >= 0", self.pseudo_count)
        n_grid = check_int(self.n_grid, "n_grid", minimum=2)
        parts = [s[y01 == 0], s[y01 == 1]]
        if min(p.size for p in parts) < 2:
            raise ValidationError("y", "at least 2 scores of each class",
                                  [p.size for p in parts])
        width = float(s.max() - s.min()) or 1.0
        bws = np.array([_silverman(p) or 0.1 * width for p in parts])
        lo, hi = s.min() - 3 * bws.max(), s.max() + 3 * bws.max()
        grid = np.linspace(lo, hi, n_grid)
        uniform = 1.0 / (hi - lo)
        log_dens = []
        for p, h in zip(parts, bws, strict=True):
            kde = np.exp(-0.5 * ((grid[:, None] - p[None, :]) / h) ** 2).sum(axis=1) \
                / (np.sqrt(2 * np.pi) * h)  # = n_c * f_c(s)
            a = float(self.pseudo_count)
            log_dens.append(np.log((kde + a * uniform) / (p.size + a)))
        from sklearn.isotonic import isotonic_regression

        weight = np.exp(log_dens[0]) * parts[0].size + np.exp(log_dens[1]) * parts[1].size
        self.grid_ = grid
        self.llr_ = isotonic_regression(log_dens[1] - log_dens[0], sample_weight=weight,
                                        increasing=True)
        self.bandwidths_ = bws
        return self

    def log_likelihood_ratio(self, scores) -> np.ndarray:
        """:math:`\\lambda(s)` for every score (held constant outside the grid)."""
        check_fitted(self, "llr_")
        s = np.asarray(scores, dtype=np.float64)
        if not np.isfinite(s).all():
            raise ValidationError("scores", "finite values (no NaN or inf)", "NaN/inf")
        return np.interp(s, self.grid_, self.llr_)


def out_of_fold_scores(estimator, X, y, cv: int = 5) -> np.ndarray:
    """Decision scores of every epoch from a clone fitted on the other folds.

    Folds are ``StratifiedKFold(cv)`` without shuffling: contiguous stretches of each
    class in recording order, so neighbouring, overlapping epochs rarely land on both
    sides of a split.
    """
    n_splits = check_int(cv, "cv", minimum=2)
    out = np.zeros(len(y))
    for train, val in StratifiedKFold(n_splits).split(X, y):
        out[val] = clone(estimator).fit(X[train], y[train]).decision_function(X[val])
    return out


class CalibratedP300(StoredModel, ClassifierMixin, BaseEstimator):
    """A P300 classifier whose scores come with calibrated likelihood ratios.

    ``fit`` obtains out-of-fold scores of the training epochs (the estimator's own
    ``oof_decision_`` when it computes them during ``fit``, as
    :class:`~bcicore.p300.ensemble.P300EnsembleClassifier` does; otherwise a ``cv``-fold
    contiguous split), fits :class:`ScoreLikelihoods` on them, and refits the estimator
    on all training epochs.

    Parameters
    ----------
    estimator : P300 classifier (raw epochs in, ``decision_function`` out)
    cv : int
        Folds for the out-of-fold scores when the estimator does not provide them.
    pseudo_count : float
        See :class:`ScoreLikelihoods`.

    Attributes
    ----------
    estimator_ : fitted estimator
    likelihoods_ : ScoreLikelihoods
    prior_ : float
        Fraction of target epochs in the training data.
    oof_scores_, oof_labels_ : ndarray, shape (n_epochs,)
        The out-of-fold scores the likelihoods were fitted on, and their 0/1 labels
        (used by :func:`~bcicore.p300.stopping.itr_optimal_threshold`).
    classes_ : ndarray
    """

    def __init__(self, estimator=None, cv: int = 5, pseudo_count: float = 1.0):
        self.estimator = estimator
        self.cv = cv
        self.pseudo_count = pseudo_count

    def _base(self):
        if self.estimator is None:
            return P300EnsembleClassifier()
        return self.estimator

    def fit(self, X, y):
        """Out-of-fold scores -> likelihoods; refit on all epochs; returns self."""
        Xc = check_epochs(X)
        self.classes_, y01 = check_labels(y, Xc.shape[0])
        yi = y01.astype(int)
        est = clone(self._base()).fit(Xc, yi)
        oof = getattr(est, "oof_decision_", None)
        if oof is None:
            oof = out_of_fold_scores(self._base(), Xc, yi, self.cv)
        self.likelihoods_ = ScoreLikelihoods(self.pseudo_count).fit(oof, yi)
        self.oof_scores_, self.oof_labels_ = np.asarray(oof, dtype=np.float64), yi
        self.estimator_ = est
        self.prior_ = float(yi.mean())
        self.n_features_in_ = getattr(est, "n_features_in_", Xc.shape[1])
        self.n_channels_, self.n_times_ = Xc.shape[1], Xc.shape[2]
        return self

    def log_likelihood_ratio(self, X):
        """:math:`\\lambda = \\log p(s \\mid T) - \\log p(s \\mid N)` of every epoch."""
        check_fitted(self, "estimator_")
        return self.likelihoods_.log_likelihood_ratio(self.estimator_.decision_function(X))

    def decision_function(self, X):
        """Posterior log-odds of "target": :math:`\\lambda + \\log(\\pi / (1 - \\pi))`.

        :math:`\\pi` is the training fraction of targets. Monotone in the wrapped
        classifier's score, so its ROC AUC is the wrapped one's (up to ties).
        """
        prior = min(max(self.prior_ if hasattr(self, "prior_") else 0.5, 1e-12), 1 - 1e-12)
        return self.log_likelihood_ratio(X) + np.log(prior / (1 - prior))

    def predict_proba(self, X):
        """Posterior ``(n_epochs, 2)`` with the training prior, columns as ``classes_``."""
        p1 = 1.0 / (1.0 + np.exp(-self.decision_function(X)))
        return np.column_stack([1.0 - p1, p1])

    def predict(self, X):
        """Label of the larger posterior."""
        return self.classes_[(self.decision_function(X) > 0).astype(int)]

    # -- storage -------------------------------------------------------------------------
    _FORMAT = "bcicore.p300.calibrated/1"
    _FITTED = "estimator_"

    _ARRAYS = ("grid", "llr", "bandwidths", "classes", "oof_scores", "oof_labels")

    def to_state(self, prefix: str, arrays: dict) -> dict:
        """JSON description of the fitted model; its arrays go to ``arrays`` under keys
        starting with ``prefix`` (so it can be stored inside another model's file)."""
        check_fitted(self, "estimator_")
        values = {"grid": self.likelihoods_.grid_, "llr": self.likelihoods_.llr_,
                  "bandwidths": self.likelihoods_.bandwidths_,
                  "classes": np.asarray(self.classes_), "oof_scores": self.oof_scores_,
                  "oof_labels": self.oof_labels_}
        for key in self._ARRAYS:
            arrays[prefix + key] = values[key]
        return {"class": type(self).__name__,
                "params": to_jsonable({"cv": self.cv, "pseudo_count": self.pseudo_count},
                                    "params"),
                "prior": self.prior_, "shape": [self.n_channels_, self.n_times_],
                "n_features_in": int(self.n_features_in_),
                "arrays": {key: prefix + key for key in self._ARRAYS},
                "estimator": self.estimator_.to_state(prefix + "e.", arrays)}

    @classmethod
    def from_state(cls, meta: dict, arrays: dict, where):
        """Rebuild from :meth:`to_state` output; the wrapped model only of bcicore classes."""
        if meta.get("class", cls.__name__) != cls.__name__:
            raise DataFormatError(f"{where}: field class: expected {cls.__name__!r}, "
                                  f"got {meta.get('class')!r}")
        keys = meta.get("arrays") or {key: key for key in cls._ARRAYS}
        got = {}
        for key in cls._ARRAYS:
            if not isinstance(keys, dict) or keys.get(key) not in arrays:
                raise DataFormatError(f"{where}: array {key!r} missing from .npz")
            got[key] = arrays[keys[key]]
        base = stored_model_class(meta["estimator"], where).from_state(
            meta["estimator"], arrays, where)
        est = cls(clone(base), **meta["params"])
        lik = ScoreLikelihoods(est.pseudo_count)
        lik.grid_, lik.llr_, lik.bandwidths_ = got["grid"], got["llr"], got["bandwidths"]
        est.likelihoods_, est.estimator_ = lik, base
        est.classes_, est.prior_ = got["classes"], float(meta["prior"])
        est.oof_scores_, est.oof_labels_ = got["oof_scores"], got["oof_labels"]
        est.n_channels_, est.n_times_ = (int(v) for v in meta["shape"])
        est.n_features_in_ = int(meta["n_features_in"])
        return est
