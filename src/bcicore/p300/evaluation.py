"""Evaluation protocols used by the tests, the example and the docs.

* :func:`grouped_cv_auc`: ROC AUC with K-fold CV grouped by character, so overlapping
  neighbouring epochs never sit on both sides of a split. The per-subject figure is the
  mean of the per-fold AUCs. Everything an estimator tunes (e.g. the inner 10-fold CV of
  :class:`~bcicore.p300.SGDLogisticRegressionCV`) happens inside ``fit`` on the training
  folds only.
* :func:`anchor_pipeline`: the reference the issue measures against, pyriemann's
  ``XdawnCovariances(4, estimator="oas") + TangentSpace + LogisticRegression``, fed with
  epochs of the causally band-passed continuous signal (:func:`anchor_epochs`).
* :func:`spelling_accuracy`: train on one run, pick the row and column of every
  character of another run from summed classifier scores, after 1..N repetitions.
"""

from __future__ import annotations

import numpy as np
from sklearn.base import clone
from sklearn.model_selection import GroupKFold

from ..errors import ValidationError
from .preprocessing import causal_bandpass
from .sgd import roc_auc
from .speller import CommandGrid, SpellerDecoder

__all__ = ["grouped_cv_auc", "anchor_pipeline", "anchor_epochs", "spelling_accuracy"]


def grouped_cv_auc(estimator, X, y, groups, n_splits: int = 5) -> np.ndarray:
    """Per-fold ROC AUC of ``estimator`` with ``GroupKFold(n_splits)`` over ``groups``."""
    X, y, groups = np.asarray(X), np.asarray(y), np.asarray(groups)
    if not (len(X) == len(y) == len(groups)):
        raise ValidationError("y/groups", f"{len(X)} entries like X", (len(y), len(groups)))
    aucs = []
    for train, test in GroupKFold(n_splits).split(X, y, groups):
        est = clone(estimator).fit(X[train], y[train])
        aucs.append(roc_auc(y[test], est.decision_function(X[test])))
    return np.array(aucs)


def anchor_pipeline():
    """pyriemann ``XdawnCovariances(4, "oas") + TangentSpace + LogisticRegression``."""
    from pyriemann.estimation import XdawnCovariances
    from pyriemann.tangentspace import TangentSpace
    from sklearn.linear_model import LogisticRegression
    from sklearn.pipeline import make_pipeline

    return make_pipeline(XdawnCovariances(4, estimator="oas"), TangentSpace(),
                         LogisticRegression())


def anchor_epochs(session, tmin: float = 0.0, tmax: float = 0.6):
    """Epochs of the continuous signal band-passed causally (4th-order Butterworth,
    0.5-12 Hz, forward only), as the anchor is evaluated."""
    filtered = causal_bandpass(session.data, session.sfreq, 0.5, 12.0, order=4)
    return session.epochs(tmin, tmax, data=filtered)


def spelling_accuracy(clf, train, test, max_repetitions: int = 15, grid=None):
    """Fraction of ``test`` characters spelled right after 1..``max_repetitions``.

    Parameters
    ----------
    clf : estimator
        Fitted here on ``train.epochs()``.
    train, test : P300Session
        Sessions with ``codes`` (stimulus codes), ``groups`` (character index) and
        ``target_text``; the test session's flashes of one character are taken in
        recording order, ``n_codes`` per repetition.
    grid : CommandGrid, optional
        Default: ``test.grid`` laid out as ``test.n_rows x test.n_cols``.

    Returns
    -------
    accuracy : ndarray, shape (max_repetitions,)
    selections : list of list of str
        The selected label of every character after each number of repetitions.
    """
    if grid is None:
        grid = CommandGrid.from_flat(test.grid, test.n_rows, test.n_cols)
    X, y = train.epochs()
    clf = clone(clf).fit(X, y)
    Xt, _ = test.epochs()
    scores = clf.decision_function(Xt)
    text = list(test.target_text)
    acc = np.zeros(max_repetitions)
    chosen: list[list[str]] = []
    for k in range(1, max_repetitions + 1):
        picks = []
        for ci in range(len(text)):
            idx = np.flatnonzero(test.groups == ci)[: grid.n_codes * k]
            dec = SpellerDecoder(grid)
            dec.update(test.codes[idx], scores[idx])
            picks.append(dec.select()[0])
        acc[k - 1] = np.mean([p == t for p, t in zip(picks, text, strict=True)])
        chosen.append(picks)
    return acc, chosen
