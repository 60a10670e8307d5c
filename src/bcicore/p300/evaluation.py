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
* :func:`dynamic_stopping`: the same selection with the calibrated posterior, stopping
  as soon as it reaches a threshold (ITR: :mod:`bcicore.p300.stopping`).
* :func:`virtual_codes`: stimulus codes for a recording that stored only target /
  non-target per flash (p300-unicorn), so its real EEG can drive a grid speller.
* :func:`runs_as_subject`: several runs of one subject as one subject (epochs, labels and
  character groups numbered across the runs), as the BCI2000 sample subject is evaluated.
* :func:`leave_one_subject_out_choice`: every design choice made on the *other*
  development subjects, so the figure of the left-out subject is what a new user can
  expect; :func:`fold_bootstrap_ci` gives its confidence interval.
"""

from __future__ import annotations

import numpy as np
from sklearn.base import clone
from sklearn.model_selection import GroupKFold

from ..errors import ValidationError
from .preprocessing import causal_bandpass
from .sgd import roc_auc
from .speller import CommandGrid, SpellerDecoder

__all__ = ["grouped_cv_auc", "anchor_pipeline", "anchor_epochs", "spelling_accuracy",
           "dynamic_stopping", "virtual_codes", "runs_as_subject",
           "leave_one_subject_out_choice", "fold_bootstrap_ci"]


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


def dynamic_stopping(llr, codes, groups, grid: CommandGrid, threshold: float = 0.99,
                     max_repetitions: int | None = None, min_repetitions: int = 1):
    """Select every character with a posterior threshold (checked after each repetition).

    Parameters
    ----------
    llr : array, shape (n_flashes,)
        Calibrated per-flash evidence :math:`\\lambda_k` (log-likelihood ratio).
    codes, groups : array, shape (n_flashes,)
        Stimulus code and character index of every flash, flashes of one character in
        presentation order.
    grid : CommandGrid
    threshold : float
        Stop once the best cell's posterior reaches it.
    max_repetitions : int or None
        Select at this many repetitions at the latest (default: all recorded).
    min_repetitions : int
        Never stop earlier.

    Returns
    -------
    list of dict
        Per character: ``selected`` label, ``repetitions`` used, ``posterior`` of the
        selection.
    """
    llr, codes, groups = np.asarray(llr, float), np.asarray(codes), np.asarray(groups)
    if not (llr.shape == codes.shape == groups.shape):
        raise ValidationError("codes/groups", f"one per flash, shape {llr.shape}",
                              (codes.shape, groups.shape))
    out = []
    for g in np.unique(groups):
        idx = np.flatnonzero(groups == g)
        dec = SpellerDecoder(grid, threshold=threshold, min_repetitions=min_repetitions)
        reps = 0
        for i in idx:
            dec.update(codes[i], llr[i])
            reps = dec.n_repetitions
            if dec.should_stop() or (max_repetitions is not None
                                     and reps >= max_repetitions):
                break
        label, post = dec.select()
        out.append({"character": int(g), "selected": label, "repetitions": int(reps),
                    "posterior": float(post)})
    return out


def virtual_codes(is_target, groups, grid: CommandGrid, targets, random_state=None):
    """Stimulus codes for flashes known only as target / non-target.

    Every repetition of ``grid.n_codes`` consecutive flashes of a character must hold
    exactly two targets (its row and its column), as p300-unicorn does (15 x 16
    flashes, 2 targets in every 16). The two target flashes get the row and the column
    code of ``targets[character]`` (in random order), the others a random permutation of
    the remaining codes. The EEG stays the recorded one: only which cell a flash belongs
    to is assigned, consistently with what the user attended.

    Returns
    -------
    codes : ndarray of int, shape (n_flashes,)
    """
    is_target = np.asarray(is_target, dtype=bool)
    groups = np.asarray(groups)
    rng = np.random.default_rng(random_state)
    n_codes = grid.n_codes
    codes = np.zeros(is_target.size, dtype=np.int64)
    for ci, g in enumerate(np.unique(groups)):
        idx = np.flatnonzero(groups == g)
        if idx.size % n_codes:
            raise ValidationError("groups", f"characters of whole repetitions of {n_codes} "
                                  "flashes", f"character {g}: {idx.size} flashes")
        row, col = grid.codes_of(targets[ci])
        others = np.array([c for c in range(1, n_codes + 1) if c not in (row, col)])
        for rep in idx.reshape(-1, n_codes):
            hit = np.flatnonzero(is_target[rep])
            if hit.size != 2:
                raise ValidationError("is_target", "2 target flashes per repetition",
                                      f"{hit.size} in character {g}")
            codes[rep[hit]] = rng.permutation([row, col])
            codes[rep[~is_target[rep]]] = rng.permutation(others)
    return codes


def runs_as_subject(runs, tmin: float = 0.0, tmax: float = 0.6):
    """Epochs ``X``, labels ``y`` and character ``groups`` of several runs of one subject,
    the characters numbered on across the runs (so grouped folds never split one)."""
    runs = list(runs)
    if not runs:
        raise ValidationError("runs", "at least one P300 session", runs)
    epochs = [r.epochs(tmin, tmax) for r in runs]
    offsets = np.cumsum([0] + [int(np.max(r.groups)) + 1 for r in runs[:-1]])
    groups = np.concatenate([np.asarray(r.groups) + o for r, o in zip(runs, offsets,
                                                                       strict=True)])
    return (np.concatenate([e[0] for e in epochs]), np.concatenate([e[1] for e in epochs]),
            groups)


def leave_one_subject_out_choice(fold_auc: dict) -> dict:
    """The design each subject gets when it is left out of the choice.

    Parameters
    ----------
    fold_auc : dict
        ``{design: {subject: per-fold AUCs}}``, every design measured on every subject
        with the same protocol (a subject's figure is the mean of its fold AUCs).

    Returns
    -------
    dict
        ``{subject: design}``: the design with the highest mean over the *other*
        subjects of their figures (ties: the first in ``fold_auc``'s order), so no
        choice sees the subject it is measured on. With one subject only there are no
        others and the choice is made on all (``"all"`` key: the design chosen on every
        subject, what a new user gets).
    """
    designs = list(fold_auc)
    if not designs:
        raise ValidationError("fold_auc", "at least one design", fold_auc)
    subjects = list(fold_auc[designs[0]])
    for d in designs:
        if list(fold_auc[d]) != subjects:
            raise ValidationError("fold_auc", f"the subjects {subjects} for every design",
                                  f"{d}: {list(fold_auc[d])}")
    figure = {d: {s: float(np.mean(fold_auc[d][s])) for s in subjects} for d in designs}

    def best(on):
        scores = [np.mean([figure[d][s] for s in on]) for d in designs]
        return designs[int(np.argmax(scores))]

    choice = {s: best([o for o in subjects if o != s] or subjects) for s in subjects}
    choice["all"] = best(subjects)
    return choice


def fold_bootstrap_ci(fold_aucs, n_boot: int = 10000, level: float = 0.95,
                      random_state=0) -> tuple[float, float]:
    """Percentile bootstrap interval of a mean over subjects of mean fold AUCs.

    ``fold_aucs`` is one sequence of per-fold AUCs per subject (a single subject: one
    sequence in a list). Every draw resamples each subject's folds (held-out characters)
    with replacement, independently across subjects, and averages the subjects' means:
    the interval says how much the figure depends on which characters were recorded.
    """
    folds = [np.asarray(f, dtype=np.float64) for f in fold_aucs]
    if not folds or any(f.ndim != 1 or f.size == 0 for f in folds):
        raise ValidationError("fold_aucs", "one non-empty sequence of AUCs per subject",
                              [np.shape(f) for f in folds])
    rng = np.random.default_rng(random_state)
    draws = np.mean([f[rng.integers(0, f.size, (n_boot, f.size))].mean(axis=1)
                     for f in folds], axis=0)
    tail = 100.0 * (1.0 - level) / 2.0
    lo, hi = np.percentile(draws, [tail, 100.0 - tail])
    return float(lo), float(hi)
