"""How the single-flash AUC grows with the calibration a user records.

A lab's first question before a session is how many characters to calibrate on. The
character-grouped protocol of :func:`~bcicore.p300.evaluation.grouped_cv_auc` answers it
when each fold's classifier is trained on only ``n`` of its training characters:
:func:`auc_by_calibration_size` fits, for every ``n``, on every subset of ``n`` training
characters (or a seeded sample of at most ``max_subsets`` of them) and scores the same
held-out characters, so the sizes differ only in how much calibration the classifier saw.
At a size equal to every fold's training characters the figure is that of
``grouped_cv_auc``.

The curve is read in doublings of the calibration:
:meth:`CalibrationSizeCurve.gain_per_doubling` is the AUC gained from ``n / 2`` to ``n``
characters (interpolated in ``log n``). Learning curves of linear classifiers flatten as
the data grow (the gain per doubling shrinks: Perlich, Provost and Simonoff, "Tree
induction vs. logistic regression: a learning-curve analysis", JMLR 4, 2003), so
:meth:`CalibrationSizeCurve.characters_for` -- the calibration at which the last measured
gain per doubling, kept constant, would reach a target -- is an optimistic bound: a user
needs at least that much.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable
from dataclasses import dataclass
from math import comb

import numpy as np
from sklearn.base import clone
from sklearn.model_selection import GroupKFold

from .._validation import check_int, check_number, check_random_state
from ..errors import ValidationError
from .sgd import roc_auc

__all__ = ["CalibrationSizeCurve", "auc_by_calibration_size"]


@dataclass(frozen=True)
class CalibrationSizeCurve:
    """AUC of held-out characters against the number of calibration characters.

    Attributes
    ----------
    sizes : tuple of int
        Calibration characters per fit, increasing.
    fold_auc : ndarray, shape (n_sizes, n_splits)
        Per size and held-out fold, the mean AUC over the fitted subsets.
    n_subsets : ndarray of int, shape (n_sizes, n_splits)
        Subsets fitted per size and fold.
    n_epochs : ndarray, shape (n_sizes,)
        Mean calibration epochs per fit.
    """

    sizes: tuple[int, ...]
    fold_auc: np.ndarray
    n_subsets: np.ndarray
    n_epochs: np.ndarray

    @property
    def auc(self) -> np.ndarray:
        """The figure per size: the mean of the fold AUCs (as ``grouped_cv_auc``)."""
        return self.fold_auc.mean(axis=1)

    def gain_per_doubling(self) -> float:
        """AUC gained from half the largest calibration to all of it (linear in
        ``log2 n`` between the two nearest measured sizes)."""
        sizes = np.log2(np.asarray(self.sizes, dtype=np.float64))
        if sizes.size < 2:
            raise ValidationError("sizes", "at least two calibration sizes", self.sizes)
        half = np.interp(sizes[-1] - 1.0, sizes, self.auc)
        return float(self.auc[-1] - half)

    def characters_for(self, target: float) -> float:
        """Calibration characters at which ``target`` would be reached if every further
        doubling gained what the last one did: a lower bound when the curve flattens.
        ``inf`` when the last doubling gained nothing; the largest size if reached."""
        target = check_number(target, "target", 0.0, 1.0)
        last = float(self.auc[-1])
        if last >= target:
            return float(self.sizes[-1])
        gain = self.gain_per_doubling()
        if gain <= 0.0:
            return float("inf")
        return float(self.sizes[-1] * 2.0 ** ((target - last) / gain))

    def to_dict(self) -> dict:
        """Plain JSON-ready values."""
        return {"sizes": list(self.sizes), "auc": self.auc.tolist(),
                "fold_auc": self.fold_auc.tolist(), "n_subsets": self.n_subsets.tolist(),
                "n_epochs": self.n_epochs.tolist(),
                "gain_per_doubling": (self.gain_per_doubling()
                                      if len(self.sizes) > 1 else None)}


def auc_by_calibration_size(estimator, X, y, groups, sizes=None, n_splits: int = 5,
                            max_subsets: int = 10, random_state=0) -> CalibrationSizeCurve:
    """Character-grouped CV AUC when each fold calibrates on ``n`` characters only.

    Parameters
    ----------
    estimator : classifier
        Cloned for every fit; ``decision_function`` scores the held-out epochs.
    X, y : array-like
        Epochs and binary target labels (1 = attended flash).
    groups : array-like of int
        Character of every epoch; folds and calibration subsets are whole characters.
    sizes : sequence of int, optional
        Calibration characters per fit; default every number from 1 to the fewest
        training characters of any fold. A size may not exceed that number.
    n_splits : int
        Folds of ``GroupKFold``, as in :func:`~bcicore.p300.evaluation.grouped_cv_auc`.
    max_subsets : int
        At most this many subsets of each size per fold (all of them when there are no
        more; otherwise a sample drawn with ``random_state``).
    random_state : int, Generator or None
        Seed of the subset sample.

    Returns
    -------
    CalibrationSizeCurve
    """
    X, y, groups = np.asarray(X), np.asarray(y), np.asarray(groups)
    if not (len(X) == len(y) == len(groups)):
        raise ValidationError("y/groups", f"{len(X)} entries like X", (len(y), len(groups)))
    n_splits = check_int(n_splits, "n_splits", 2)
    max_subsets = check_int(max_subsets, "max_subsets", 1)
    rng = np.random.default_rng(check_random_state(random_state))
    n_groups = np.unique(groups).size
    if n_groups < n_splits:
        raise ValidationError("groups", f"at least n_splits={n_splits} characters", n_groups)
    folds = list(GroupKFold(n_splits).split(X, y, groups))
    fewest = min(np.unique(groups[train]).size for train, _ in folds)
    if sizes is None:
        sizes = range(1, fewest + 1)
    elif isinstance(sizes, str) or not isinstance(sizes, Iterable):
        raise ValidationError("sizes", f"a sequence of integers in [1, {fewest}]", sizes)
    sizes = tuple(sorted(check_int(n, "sizes", 1, fewest) for n in sizes))
    if not sizes or len(set(sizes)) != len(sizes):
        raise ValidationError("sizes", f"distinct integers in [1, {fewest}]", sizes)
    fold_auc = np.zeros((len(sizes), n_splits))
    n_subsets = np.zeros((len(sizes), n_splits), dtype=np.int64)
    n_epochs = np.zeros(len(sizes))
    for f, (train, test) in enumerate(folds):
        characters = np.unique(groups[train])
        for i, n in enumerate(sizes):
            aucs = []
            for subset in _subsets(characters, n, max_subsets, rng):
                fit = train[np.isin(groups[train], subset)]
                if np.unique(y[fit]).size < 2:
                    raise ValidationError("y", "targets and non-targets in every "
                                          "calibration subset of characters",
                                          subset.tolist())
                est = clone(estimator).fit(X[fit], y[fit])
                aucs.append(roc_auc(y[test], est.decision_function(X[test])))
                n_epochs[i] += fit.size
            fold_auc[i, f] = float(np.mean(aucs))
            n_subsets[i, f] = len(aucs)
    return CalibrationSizeCurve(sizes, fold_auc, n_subsets, n_epochs / n_subsets.sum(axis=1))


def _subsets(characters: np.ndarray, n: int, max_subsets: int, rng) -> list[np.ndarray]:
    """Every ``n``-subset of ``characters`` when there are at most ``max_subsets``,
    else that many distinct ones drawn at random."""
    total = comb(characters.size, n)
    if total <= max_subsets:
        return [np.asarray(c) for c in itertools.combinations(characters, n)]
    seen: set[tuple] = set()
    while len(seen) < max_subsets:
        seen.add(tuple(np.sort(rng.choice(characters, n, replace=False)).tolist()))
    return [np.asarray(c) for c in sorted(seen)]
