"""Fit what a P300 calibration recorded: the online detector, its figures, a report.

:func:`fit_p300_calibration` reads the flashes of a calibration folder
(:func:`~bcicore.live.calibrate_p300.p300_flashes`), cuts their epochs
(:func:`bcicore.p300.epochs_from_events`), and

* cross-validates the classifier plugin with folds grouped by sequence (a cued cell's
  overlapping epochs never sit on both sides of a split): the ROC AUC of every fold,
  their mean (the figure of ``docs/p300.md``) and its 95 % interval
  (:func:`bcicore.p300.evaluation.fold_bootstrap_ci`), and the out-of-fold selection
  accuracy after 1..N repetitions (every held-out sequence decoded from its summed
  out-of-fold scores, the row and column of largest sum; Wilson 95 % intervals);
* fits the detector on every flash: the classifier wrapped in
  :class:`~bcicore.p300.calibration.CalibratedP300` (its scores are log-likelihood
  ratios) inside a :class:`~bcicore.p300.online.P300StreamDetector` with the
  ITR-optimal stopping threshold (:func:`bcicore.simulate.p300_stream.train_detector`).

:func:`write_p300_report` makes the one-file HTML report (the SSVEP report's writer).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from sklearn.model_selection import GroupKFold

from .. import plugins
from ..errors import ValidationError
from ..p300 import epochs_from_events
from ..p300.evaluation import fold_bootstrap_ci
from ..p300.sgd import roc_auc
from ..simulate.p300_stream import train_detector
from ..stream.recording import read_recording
from .calibrate_p300 import Flashes, P300CalibrationProtocol, p300_flashes
from .fitting import save_report, wilson_interval

__all__ = ["P300CalibrationFit", "fit_p300_calibration", "write_p300_report",
           "DEFAULT_CLASSIFIER", "DEFAULT_CARRY", "selection_accuracy"]

#: The strongest registered P300 classifier (mean AUC 0.953 on p300-unicorn S1-S3,
#: docs/results/p300.json; docs/p300.md).
DEFAULT_CLASSIFIER = "p300-ensemble"

#: Unconfident decisions whose evidence the next flashes build on: the live session
#: selects only confident decisions, and without carrying a user whose 3 repetitions
#: never make a decisive posterior (accuracy 0.53 of the Study I draw, simulated: 95
#: unconfident decisions and no selection in 600 s) could never select.
DEFAULT_CARRY = 2


@dataclass
class P300CalibrationFit:
    """The fitted detector and the figures of the report."""

    detector: Any
    flashes: Flashes
    X: np.ndarray
    scores: np.ndarray  # out-of-fold decision score of every flash
    summary: dict[str, Any] = field(default_factory=dict)


def selection_accuracy(scores: np.ndarray, flashes: Flashes, protocol: Any,
                       n_repetitions: int) -> np.ndarray:
    """Correct selections of every sequence after 1..``n_repetitions`` repetitions.

    Returns
    -------
    ndarray of bool, shape (n_sequences, n_repetitions)
        Sequence ``i`` (in increasing sequence number) decoded right from the summed
        scores of its flashes of the first ``r + 1`` repetitions.
    """
    grid = protocol.grid
    rows, cols = np.arange(1, grid.n_rows + 1), np.arange(grid.n_rows + 1, grid.n_codes + 1)
    out = []
    for trial in np.unique(flashes.trial):
        sel = flashes.trial == trial
        ok = []
        for r in range(n_repetitions):
            use = sel & (flashes.repetition <= r)
            total = {int(c): float(scores[use & (flashes.codes == c)].sum())
                     for c in range(1, grid.n_codes + 1)}
            row = int(rows[np.argmax([total[int(c)] for c in rows])]) - 1
            col = int(cols[np.argmax([total[int(c)] for c in cols])]) - grid.n_rows - 1
            ok.append(grid.label(row, col) == flashes.cells[int(trial)])
        out.append(ok)
    return np.asarray(out, dtype=bool).reshape(-1, n_repetitions)


def fit_p300_calibration(folder, protocol: P300CalibrationProtocol,
                         classifier: str = DEFAULT_CLASSIFIER, n_folds: int = 4,
                         tmin: float = 0.0, tmax: float = 0.6, carry: int = DEFAULT_CARRY
                         ) -> P300CalibrationFit:
    """Fit the P300 detector on a calibration recording and cross-validate it.

    ``carry``: the detector's unconfident decisions in a row whose evidence the next
    flashes build on (:class:`~bcicore.p300.online.P300StreamDetector`).

    Raises
    ------
    ValidationError
        Fewer complete sequences (cued cells with flashes of every repetition) than
        ``max(2, n_folds)``, or a classifier that is not a registered plugin.
    """
    flashes = p300_flashes(folder, tmax, grid=protocol.grid)
    complete = [t for t in np.unique(flashes.trial)
                if np.sum(flashes.trial == t) == protocol.n_codes * protocol.n_repetitions]
    keep = np.isin(flashes.trial, complete)
    flashes = Flashes(flashes.onsets[keep], flashes.codes[keep], flashes.trial[keep],
                      flashes.repetition[keep], flashes.target[keep], flashes.cells,
                      flashes.n_cued)
    need = max(2, int(n_folds))
    if len(complete) < need:
        raise ValidationError("sequences", f"at least {need} complete cued cells for a "
                              f"{n_folds}-fold cross-validation (--sequences, --folds)",
                              f"{len(complete)} complete of {flashes.n_cued} cued")
    raw = read_recording(folder)
    sf = float(raw.info["sfreq"])
    X = epochs_from_events(raw.get_data(), sf, flashes.onsets, tmin, tmax)
    y = flashes.target.astype(np.int64)
    scores = np.zeros(len(y))
    fold_auc = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # convergence chatter of small calibrations
        for train, test in GroupKFold(int(n_folds)).split(X, y, flashes.trial):
            clf = plugins.create("classifier", classifier, sfreq=sf).fit(X[train], y[train])
            scores[test] = np.asarray(clf.decision_function(X[test]), dtype=np.float64)
            fold_auc.append(roc_auc(y[test], scores[test]))
        detector = train_detector(X, y, protocol.grid, sf, classifier=classifier,
                                  n_repetitions=protocol.n_repetitions,
                                  seconds_per_flash=protocol.flash_duration + protocol.isi,
                                  pause=protocol.pause, carry=carry)
    correct = selection_accuracy(scores, flashes, protocol, protocol.n_repetitions)
    n = correct.shape[0]
    by_reps = {}
    for r in range(protocol.n_repetitions):
        k = int(correct[:, r].sum())
        by_reps[str(r + 1)] = {"accuracy": k / n, "ci95": list(wilson_interval(k, n))}
    lo, hi = fold_bootstrap_ci([fold_auc])
    summary = {
        "paradigm": "p300", "detector": "p300-stream", "classifier": classifier,
        "calibrated": True, "n_folds": int(n_folds), "tmin": tmin, "tmax": tmax,
        "sequences_cued": flashes.n_cued, "sequences_used": n,
        "flashes_used": int(len(y)), "targets": int(y.sum()),
        "cv_auc": float(np.mean(fold_auc)), "cv_auc_ci95": [lo, hi],
        "cv_auc_folds": [float(a) for a in fold_auc], "cv_auc_pooled": roc_auc(y, scores),
        "accuracy_vs_repetitions": by_reps,
        "chance": 1.0 / (protocol.grid.n_rows * protocol.grid.n_cols),
        "threshold": detector.threshold, "n_repetitions": detector.n_repetitions,
        "carry": detector.carry,
    }
    return P300CalibrationFit(detector, flashes, X, scores, summary)


def _erp_figure(fit: P300CalibrationFit, sfreq: float, tmin: float):
    import matplotlib.pyplot as plt

    t = tmin + np.arange(fit.X.shape[2]) / sfreq
    ch = int(np.argmax(np.abs(fit.X[fit.flashes.target].mean(0)
                              - fit.X[~fit.flashes.target].mean(0)).max(axis=1)))
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for sel, name in ((fit.flashes.target, "target"), (~fit.flashes.target, "non-target")):
        ax.plot(t, 1e6 * fit.X[sel, ch].mean(0), label=f"{name} ({int(sel.sum())})")
    ax.axhline(0, color="grey", lw=0.5)
    ax.set(xlabel="seconds after flash onset", ylabel="µV",
           title=f"channel {ch + 1}: mean ERP (largest target - non-target difference)")
    ax.legend()
    fig.tight_layout()
    return fig


def _repetitions_figure(fit: P300CalibrationFit):
    import matplotlib.pyplot as plt

    reps = fit.summary["accuracy_vs_repetitions"]
    r = np.array([int(k) for k in reps])
    acc = np.array([v["accuracy"] for v in reps.values()])
    ci = np.array([v["ci95"] for v in reps.values()])
    fig, ax = plt.subplots(figsize=(5, 3.2))
    ax.errorbar(r, acc, yerr=[acc - ci[:, 0], ci[:, 1] - acc], fmt="o-", capsize=3)
    ax.axhline(fit.summary["chance"], color="grey", ls="--", label="chance")
    ax.set(xlabel="repetitions", ylabel="selection accuracy", ylim=(0, 1.02),
           xticks=r, title="out-of-fold selection accuracy vs repetitions")
    ax.legend()
    fig.tight_layout()
    return fig


def write_p300_report(path, fit: P300CalibrationFit, protocol: P300CalibrationProtocol,
                      sfreq: float):
    """The P300 calibration report as one HTML file (figures embedded)."""
    s = fit.summary
    lo, hi = s["cv_auc_ci95"]
    reps = ", ".join(f"{k}: {v['accuracy']:.0%}" for k, v in
                     s["accuracy_vs_repetitions"].items())
    rows = [("detector", f"p300-stream, {s['classifier']} (calibrated log-likelihood "
                         "ratios)"),
            ("sequences used / cued", f"{s['sequences_used']} / {s['sequences_cued']}"),
            ("flashes (targets)", f"{s['flashes_used']} ({s['targets']})"),
            ("CV AUC (mean of folds)", f"{s['cv_auc']:.3f} (95 % CI {lo:.3f} - {hi:.3f}; "
                                       f"{s['n_folds']} folds by sequence; chance 0.5)"),
            ("selection accuracy vs repetitions", f"{reps} (chance {s['chance']:.0%})"),
            ("stopping threshold (ITR-optimal)", s["threshold"]),
            ("protocol", protocol.to_dict())]
    return save_report(path, rows, [
        ("Target vs non-target ERPs", lambda: _erp_figure(fit, sfreq, s["tmin"])),
        ("Accuracy vs repetitions", lambda: _repetitions_figure(fit))])
