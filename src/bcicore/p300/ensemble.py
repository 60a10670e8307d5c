"""A P300 ensemble whose member weights are learned by cross-validation inside ``fit``.

Members (default, all on raw 0-600 ms epochs, all behind the same robust front end:
mean removal, spatial whitening, clipping at 2 robust SDs):

* ``st-lda``: band-pass 0.5-12 Hz, decimation to about 50 Hz, shrinkage LDA on the
  spatio-temporal vector (Blankertz et al., NeuroImage 56, 2011);
* ``win-lda``: band-pass 0.5-20 Hz, means of 48 ms windows, shrinkage LDA;
* ``xdawn-ts``: band-pass 0.5-20 Hz, xDAWN covariances (4 filters per class, OAS),
  tangent space, logistic regression (Barachant & Congedo 2014).

Each member's score is standardised by the mean and SD of its own training scores,
:math:`z_m = (s_m - \\mu_m) / \\sigma_m`, and the ensemble score is
:math:`s = \\sum_m w_m z_m` with :math:`w` on the simplex. The weights are learned
from out-of-fold scores of a ``cv``-fold split of the *training* data
(``StratifiedKFold`` without shuffling: contiguous stretches of each class, so
overlapping neighbouring epochs rarely straddle a split): every point of a grid on the
simplex (step ``weight_step``, default :math:`1/(2M)`, so uniform weights are on it)
gets its mean inner-fold ROC AUC :math:`\\bar A(w)`; with :math:`w^*` the best and
:math:`\\mathrm{SE}` the standard error of its fold AUCs, the chosen weights are the
ones closest to uniform among all :math:`w` with
:math:`\\bar A(w) \\ge \\bar A(w^*) - \\mathrm{SE}` (the one-standard-error rule,
Hastie, Tibshirani & Friedman, *Elements of Statistical Learning*, 7.10). Uniform
weights are the safe default; the inner CV moves away from them only when the training
data clearly says a member is worse (then its weight can reach 0). Every member with
:math:`w_m > 0` is refitted on all training data. The out-of-fold ensemble scores are
kept (``oof_decision_``) for score calibration (:mod:`bcicore.p300.calibration`).
"""

from __future__ import annotations

import itertools

import numpy as np
from sklearn.base import BaseEstimator, ClassifierMixin, clone
from sklearn.model_selection import StratifiedKFold

from .._validation import (
    as_list,
    check_channels,
    check_epochs,
    check_fitted,
    check_int,
    check_labels,
    check_params,
)
from .._validation import n_features_in as _n_features_in
from ..errors import DataFormatError, ValidationError
from .classifier import (
    EpochClassifier,
    P300Classifier,
    SpatioTemporalLDAClassifier,
    ToeplitzLDAClassifier,
    XdawnLDAClassifier,
    XdawnTangentSpaceClassifier,
)
from .sgd import roc_auc
from .storage import StoredModel, learned_attributes, restore_attributes, to_jsonable

__all__ = ["P300EnsembleClassifier", "default_members", "simplex_grid", "one_se_choice",
           "stored_model_class"]

#: Classes a stored ensemble may name for its members (nothing else is ever built).
_MEMBER_CLASSES = {c.__name__: c for c in (P300Classifier, SpatioTemporalLDAClassifier,
                                           XdawnLDAClassifier, XdawnTangentSpaceClassifier,
                                           ToeplitzLDAClassifier)}


def default_members(sfreq: float = 250.0, clip: float | None = 2.0) -> list:
    """The three default members for epochs sampled at ``sfreq`` Hz (see module doc)."""
    decim = max(1, int(round(sfreq / 50.0)))
    return [
        ("st-lda", SpatioTemporalLDAClassifier(sfreq, 0.5, 12.0, decim=decim, clip=clip)),
        ("win-lda", SpatioTemporalLDAClassifier(sfreq, 0.5, 20.0, decim=1, window=0.048,
                                                clip=clip)),
        ("xdawn-ts", XdawnTangentSpaceClassifier(sfreq, 4, 0.5, 20.0, clip=clip)),
    ]


def simplex_grid(n_members: int, step: float) -> np.ndarray:
    """All weight vectors with entries in multiples of ``step`` summing to 1."""
    if not (isinstance(step, int | float) and 0 < step <= 1):
        raise ValidationError("weight_step", "1 / an integer, e.g. 0.1 or 0.25", step)
    k = int(round(1.0 / step))
    if abs(k * step - 1.0) > 1e-9:
        raise ValidationError("weight_step", "1 / an integer, e.g. 0.1 or 0.25", step)
    rows = [c for c in itertools.product(range(k + 1), repeat=n_members) if sum(c) == k]
    return np.array(rows, dtype=np.float64) / k


def one_se_choice(fold_auc: np.ndarray, grid: np.ndarray) -> int:
    """Index of the grid point closest to uniform within one SE of the best mean AUC.

    ``fold_auc`` is ``(n_grid, n_folds)``; the SE is that of the best point's fold AUCs.
    """
    mean = fold_auc.mean(axis=1)
    best = int(np.argmax(mean))
    se = float(fold_auc[best].std(ddof=1) / np.sqrt(fold_auc.shape[1])) \
        if fold_auc.shape[1] > 1 else 0.0
    ok = np.flatnonzero(mean >= mean[best] - se - 1e-12)
    uniform = np.full(grid.shape[1], 1.0 / grid.shape[1])
    return int(ok[np.argmin(np.linalg.norm(grid[ok] - uniform, axis=1))])


def _standardise(scores) -> tuple[float, float]:
    sd = float(scores.std())
    return float(scores.mean()), sd if sd > 0 else 1.0


def _fit_member(proto, X, y, cache: dict, evaluate):
    """A fitted clone of ``proto``, its scores of ``X`` and of each array in ``evaluate``.

    bcicore epoch classifiers fitted through one ``cache`` share every equal prefix of
    steps (the robust front end of all default members, the 0.5-20 Hz band-pass of two),
    so each is fitted and applied once per training set; any other estimator is fitted
    on its own.
    """
    est = clone(proto)
    if isinstance(est, EpochClassifier):
        est.classes_, y01 = check_labels(y, X.shape[0])
        train_scores, scores = est.fit_steps(X, y01, cache, evaluate)
        est.n_features_in_ = X.shape[1]
        return est, train_scores, scores
    est.fit(X, y)
    return est, est.decision_function(X), [est.decision_function(E) for E in evaluate]


class P300EnsembleClassifier(StoredModel, ClassifierMixin, BaseEstimator):
    """Weighted ensemble of P300 classifiers, weights by inner CV (``classifier:p300-ensemble``).

    Parameters
    ----------
    sfreq : float
        Sampling rate of the epochs in Hz (for the default members).
    clip : float or None
        Robust clipping level of the default members' front end (None: no whitening or
        clipping).
    estimators : list of (name, estimator) or None
        The members (bcicore epoch classifiers); None = :func:`default_members`.
    cv : int
        Folds of the inner split of the training data that learns the weights.
    weight_step : float or None
        Resolution of the weight grid on the simplex (1 / an integer); None = 1/(2M)
        for M members.

    Attributes
    ----------
    weights_ : ndarray, shape (n_members,)
    member_names_ : list of str
    members_ : list of fitted estimators (None where the weight is 0)
    offsets_, scales_ : ndarray, shape (n_members,)
        Standardisation of each member's score.
    inner_auc_ : dict
        Mean inner-fold AUC of every member and of the chosen ensemble.
    oof_decision_ : ndarray, shape (n_epochs,)
        Out-of-fold ensemble score of every training epoch (for calibration).
    classes_ : ndarray
    """

    def __init__(self, sfreq: float = 250.0, clip: float | None = 2.0, estimators=None,
                 cv: int = 5, weight_step: float | None = None):
        self.sfreq = sfreq
        self.clip = clip
        self.estimators = estimators
        self.cv = cv
        self.weight_step = weight_step

    def _members(self) -> list:
        members = default_members(self.sfreq, self.clip) if self.estimators is None \
            else list(self.estimators)
        if not members or not all(isinstance(m, tuple) and len(m) == 2 for m in members):
            raise ValidationError("estimators", "None or a non-empty list of (name, "
                                  "estimator) pairs", self.estimators)
        return members

    def fit(self, X, y):
        """Learn the weights by inner CV, then refit the members; returns self."""
        check_params(self)
        if self.estimators is not None:
            as_list(self.estimators, "estimators", "None or a list of (name, estimator)")
        Xc = check_epochs(X)
        self.classes_, y01 = check_labels(y, Xc.shape[0])
        yi = y01.astype(int)
        members = self._members()
        n_splits = check_int(self.cv, "cv", minimum=2)
        step = 1.0 / (2 * len(members)) if self.weight_step is None else self.weight_step
        grid = simplex_grid(len(members), step)
        if min(int(yi.sum()), int((1 - yi).sum())) < n_splits:
            raise ValidationError("y", f"at least cv={n_splits} epochs of each class",
                                  np.bincount(yi, minlength=2).tolist())
        folds = list(StratifiedKFold(n_splits).split(Xc, yi))
        oof = np.zeros((Xc.shape[0], len(members)))
        for train, val in folds:
            cache = {}  # members share their common steps within a fold
            for m, (_, proto) in enumerate(members):
                _, train_scores, (val_scores,) = _fit_member(
                    proto, Xc[train], yi[train], cache, (Xc[val],))
                mu, sd = _standardise(train_scores)
                oof[val, m] = (val_scores - mu) / sd
        fold_auc = np.array([[roc_auc(yi[val], oof[val] @ w) for _, val in folds]
                             for w in grid])
        choice = one_se_choice(fold_auc, grid)
        self.weights_ = grid[choice]
        self.member_names_ = [name for name, _ in members]
        self.inner_auc_ = {name: float(np.mean([roc_auc(yi[val], oof[val, m])
                                                for _, val in folds]))
                           for m, name in enumerate(self.member_names_)}
        self.inner_auc_["ensemble"] = float(fold_auc[choice].mean())
        self.inner_auc_["best_on_grid"] = float(fold_auc.mean(axis=1).max())
        self.oof_decision_ = oof @ self.weights_
        self.members_, offsets, scales = [], [], []
        cache = {}
        for w, (_, proto) in zip(self.weights_, members, strict=True):
            if w > 0:
                est, train_scores, _ = _fit_member(proto, Xc, yi, cache, ())
                mu, sd = _standardise(train_scores)
            else:
                est, mu, sd = None, 0.0, 1.0
            self.members_.append(est)
            offsets.append(mu)
            scales.append(sd)
        self.offsets_, self.scales_ = np.array(offsets), np.array(scales)
        self.n_features_in_ = _n_features_in(X)
        self.n_channels_, self.n_times_ = Xc.shape[1], Xc.shape[2]
        return self

    def decision_function(self, X):
        """Ensemble score :math:`\\sum_m w_m z_m` per epoch (larger = more target-like)."""
        check_fitted(self, "members_")
        Xc = check_epochs(X)
        check_channels(self, Xc, X)
        out = np.zeros(Xc.shape[0])
        cache = {}  # outputs of the steps members share, computed once
        for w, est, mu, sd in zip(self.weights_, self.members_, self.offsets_,
                                  self.scales_, strict=True):
            if w > 0:
                s = est.shared_decision(Xc, cache) if isinstance(est, EpochClassifier) \
                    else est.decision_function(Xc)
                out += w * (s - mu) / sd
        return out

    def predict_proba(self, X):
        """Logistic link of the score, ``(n_epochs, 2)`` in ``classes_`` order.

        The ensemble score is a standardised sum, not a log-odds; for probabilities a
        BCI can act on use :class:`~bcicore.p300.calibration.CalibratedP300`.
        """
        z = self.decision_function(X)
        p1 = 1.0 / (1.0 + np.exp(-np.clip(z, -500, 500)))
        return np.column_stack([1.0 - p1, p1])

    def predict(self, X):
        """Predicted label per epoch (score > 0)."""
        check_fitted(self, "members_")
        return self.classes_[(self.decision_function(X) > 0).astype(int)]

    # -- storage as plain arrays + JSON (no pickle) -----------------------------------
    _FORMAT = "bcicore.p300.ensemble/1"
    _FITTED = "members_"

    def to_state(self, prefix: str, arrays: dict) -> dict:
        """JSON description of the fitted ensemble; its arrays go to ``arrays``."""
        params = {k: v for k, v in self.get_params(deep=False).items() if k != "estimators"}
        own = {k: v for k, v in vars(self).items() if k != "members_"}
        return {"class": type(self).__name__, "params": to_jsonable(params, "params"),
                "attrs": learned_attributes(_Attrs(own), prefix, arrays),
                "estimators": None if self.estimators is None else [
                    {"name": name, "class": type(m).__name__,
                     "params": to_jsonable(m.get_params(deep=False), "estimators")}
                    for name, m in self._members()],
                "members": [None if est is None else est.to_state(f"{prefix}m{i}.", arrays)
                            for i, est in enumerate(self.members_)]}

    @classmethod
    def from_state(cls, meta: dict, arrays: dict, where):
        """Rebuild from :meth:`to_state` output; members only of bcicore classes."""
        if meta.get("class") != cls.__name__:
            raise DataFormatError(f"{where}: field class: expected {cls.__name__!r}, "
                                  f"got {meta.get('class')!r}")
        specs = meta.get("estimators")
        estimators = None if specs is None else [
            (spec["name"], stored_model_class(spec, where)(
                **{k: tuple(v) if isinstance(v, list) else v
                   for k, v in spec["params"].items()}))
            for spec in specs]
        est = cls(**meta["params"], estimators=estimators)
        restore_attributes(est, meta["attrs"], arrays, where)
        est.members_ = _share_fitted_steps(
            [None if stored is None else
             stored_model_class(stored, where).from_state(stored, arrays, where)
             for stored in meta["members"]])
        return est


def _same_fitted(a, b) -> bool:
    """Two fitted steps of one class with equal parameters and equal learned state."""
    if type(a) is not type(b) or a.get_params(deep=False) != b.get_params(deep=False):
        return False
    va, vb = vars(a), vars(b)
    if va.keys() != vb.keys():
        return False
    for key, x in va.items():
        other = vb[key]
        if isinstance(x, np.ndarray) or isinstance(other, np.ndarray):
            if not (isinstance(x, np.ndarray) and isinstance(other, np.ndarray)
                    and x.shape == other.shape and np.array_equal(x, other)):
                return False
        elif x != other:
            return False
    return True


def _share_fitted_steps(members: list) -> list:
    """Make equal leading steps of loaded members one object again (as after ``fit``).

    A stored ensemble holds each member's steps separately; the members' common front
    end is recognised by equal learned state and shared, so ``decision_function``
    computes it once per call, as it does for a freshly fitted ensemble.
    """
    seen: list = []
    for est in members:
        if not isinstance(est, EpochClassifier):
            continue
        for other in seen:
            for k, ((name, step), (_, shared)) in enumerate(zip(est.steps_[:-1],
                                                                other.steps_[:-1])):
                if step is not shared and not _same_fitted(step, shared):
                    break
                est.steps_[k] = (name, shared)
        seen.append(est)
    return members


def stored_model_class(stored: dict, where):
    """The bcicore classifier class a stored model's JSON names.

    The one way a stored P300 model (an ensemble's member, the model wrapped by
    :class:`~bcicore.p300.CalibratedP300`) becomes a class: looked up by
    ``stored["class"]`` in a fixed table of bcicore classifiers (nothing is imported or
    unpickled); any other name raises :class:`~bcicore.errors.DataFormatError` naming
    ``where`` (the file being read).
    """
    classes = {**_MEMBER_CLASSES, P300EnsembleClassifier.__name__: P300EnsembleClassifier}
    member_cls = classes.get(stored.get("class"))
    if member_cls is None:
        raise DataFormatError(f"{where}: field members.class: expected one of "
                              f"{sorted(classes)}, got {stored.get('class')!r}")
    return member_cls


class _Attrs:
    """A plain namespace so ``learned_attributes`` can walk a dict of attributes."""

    def __init__(self, attrs: dict):
        self.__dict__.update(attrs)
