"""Fit what a calibration recorded: the decoder, the policy's operating point, a report.

:func:`fit_calibration` reads the trials of a calibration folder
(:func:`~bcicore.live.calibrate.calibration_trials`), streams them through detectors
fitted on the other folds (:func:`bcicore.evaluation.selfpaced.nested_calibration`,
exactly what the self-paced evaluation does), scores those out-of-fold decisions (the
decision at ``cue + w`` for every ``w`` up to the trial's length: accuracy vs window
length, the confusion matrix and the accuracy at the trial's end with a Wilson 95 %
interval), chooses the selection policy's operating point on them (its ``fit``), and
fits the final detector on every trial. :func:`write_report` makes the one-file HTML
report (``mne.Report``).
"""

from __future__ import annotations

import html
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import plugins
from ..errors import ValidationError
from ..evaluation.selfpaced import nested_calibration
from ..simulate.stream_users import DEFAULT_DETECTOR as SELF_PACED_DETECTOR
from ..stream.recording import read_recording
from ..stream.selector import check_evidence_counted_once
from .calibrate import CalibrationProtocol, Trials, calibration_trials

__all__ = ["CalibrationFit", "fit_calibration", "wilson_interval", "write_report",
           "DEFAULT_DETECTOR", "DEFAULT_DETECTOR_PARAMS", "DEFAULT_POLICY", "save_report"]

#: The strongest registered SSVEP detector (84 % on ssvep-exo, 4 classes; NOTES.md).
DEFAULT_DETECTOR = "ssvep-cca-lr"
#: Its parameters by default: the self-paced configuration the closed-loop studies and
#: docs/self_paced.md evaluate (the simulated users of a live experiment run it too).
DEFAULT_DETECTOR_PARAMS: dict = dict(SELF_PACED_DETECTOR[1]) \
    if SELF_PACED_DETECTOR[0] == DEFAULT_DETECTOR else {}
#: The policy that accumulates the detector's posteriors (issue 22's self-paced one).
DEFAULT_POLICY = "evidence"


def wilson_interval(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval of a proportion ``k / n`` (95 % by default)."""
    if n <= 0:
        return (float("nan"), float("nan"))
    p = k / n
    d = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / d
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(0.0, centre - half), min(1.0, centre + half))


@dataclass
class CalibrationFit:
    """The fitted decoder and policy, and the figures of the report."""

    detector: Any
    policy: Any
    trials: Trials
    raw: Any
    summary: dict[str, Any] = field(default_factory=dict)
    confusion: np.ndarray | None = None
    windows: np.ndarray | None = None
    window_accuracy: np.ndarray | None = None


class _Session:
    """The calibration recording as the evaluation's session (onsets, freqs, data)."""

    subject = 0
    session = 0

    def __init__(self, raw, onsets: np.ndarray, freqs: np.ndarray):
        self.raw, self.onsets, self.freqs = raw, onsets, freqs
        self._data = raw.get_data()

    @property
    def sfreq(self) -> float:
        return float(self.raw.info["sfreq"])

    @property
    def data(self) -> np.ndarray:
        return self._data

    def epochs(self, tmin: float = 0.0, tmax: float = 5.0):
        a, b = int(round(tmin * self.sfreq)), int(round(tmax * self.sfreq))
        X = np.stack([self._data[:, s + a:s + b] for s in self.onsets])
        return X, self.freqs.copy()


def _decision_at(rec, t: float, since: float) -> float | None:
    """Label of the last decision at or before ``t`` (not before ``since``), NaN = rest."""
    i = int(np.searchsorted(rec.times, t + 1e-9)) - 1
    if i < 0 or rec.times[i] < since - 1e-9:
        return None
    return float(rec.labels[i])


def fit_calibration(folder, protocol: CalibrationProtocol, detector: str = DEFAULT_DETECTOR,
                    policy: str = DEFAULT_POLICY, n_folds: int = 4,
                    detector_params: dict | None = None,
                    policy_params: dict | None = None) -> CalibrationFit:
    """Fit the decoder and the policy on a calibration recording (see the module).

    Raises
    ------
    ValidationError
        Fewer complete trials of some class than ``n_folds`` (the fit needs every class
        in every fold), or no rest trials for the policy (false selections are measured
        on rest).
    """
    trials = calibration_trials(folder, protocol.duration)
    raw = read_recording(folder)
    sf = float(raw.info["sfreq"])
    classes = [*protocol.freqs, *([0.0] if protocol.rest else [])]
    counts = {c: int(np.sum(np.isclose(trials.freqs, c))) for c in classes}
    if min(counts.values()) < max(2, n_folds):
        have = ", ".join(f"{'rest' if c == 0 else f'{c:g} Hz'}: {n}" for c, n in
                         counts.items())
        raise ValidationError("trials", f"at least {max(2, n_folds)} complete trials of "
                              f"every class for a {n_folds}-fold fit", f"{have} "
                              f"({len(trials.onsets)} complete of {trials.n_cued} cued)")
    defaults = DEFAULT_DETECTOR_PARAMS if detector == DEFAULT_DETECTOR else {}
    params = {"freqs": tuple(protocol.freqs), **defaults, **dict(detector_params or {})}

    def make():
        return plugins.create("detector", detector, sfreq=sf, **params)

    pol = plugins.create("selection", policy, **dict(policy_params or {}))
    check_evidence_counted_once(make(), pol)  # before minutes of fitting, not after
    session = _Session(raw, trials.onsets, trials.freqs)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # convergence chatter of small calibrations
        nested = nested_calibration(make, [session], n_folds=n_folds, tmin=0.0,
                                    tmax=protocol.duration)
        final = make().fit(*session.epochs(0.0, protocol.duration))
    rec, layout = nested[0]
    pol.fit([rec], [layout])
    # out-of-fold decisions at cue + w: accuracy vs window, and at the trial's end
    windows = np.arange(1.0, protocol.duration + 1e-9, 0.5)
    index = {c: i for i, c in enumerate(classes)}
    conf = np.zeros((len(classes), len(classes) + 1), dtype=np.int64)  # + "none"
    acc = np.zeros(windows.size)
    for cue, truth in zip(layout.cues, layout.labels):
        for j, w in enumerate(windows):
            got = _decision_at(rec, cue + w, cue)
            label = None if got is None else (0.0 if np.isnan(got) else got)
            ok = label is not None and np.isclose(label, truth)
            acc[j] += ok
            if j == windows.size - 1:
                hit = None if label is None else next(
                    (c for c in classes if np.isclose(c, label)), None)
                col = len(classes) if hit is None else index[hit]
                conf[index[next(c for c in classes if np.isclose(c, truth))], col] += 1
    n = len(layout.cues)
    k = int(round(acc[-1]))
    lo, hi = wilson_interval(k, n)
    cal = dict(getattr(pol, "calibration_", {}))
    summary = {
        "detector": detector, "policy": policy, "n_folds": n_folds,
        "trials_cued": trials.n_cued, "trials_used": int(n),
        "trials_page_onset": int(trials.page_onset.sum()),
        "per_class": {("rest" if c == 0 else f"{c:g}"): counts[c] for c in classes},
        "cv_accuracy": k / n, "cv_accuracy_ci95": [lo, hi],
        "chance": 1.0 / len(classes),
        "accuracy_vs_window": {f"{w:g}": float(a / n) for w, a in zip(windows, acc)},
        "operating_point": pol.operating_point(),
        "expected_false_per_min": cal.get("false_per_min"),
        "expected_target_success": cal.get("target_success"),
        "expected_latency_s": cal.get("median_latency_s"),
        "classes": ["rest" if c == 0 else c for c in classes],
        "confusion": conf.tolist(),
    }
    return CalibrationFit(final, pol, trials, raw, summary, conf, windows, acc / n)


def _spectra_figure(fit: CalibrationFit, protocol: CalibrationProtocol):
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    import scipy.signal

    data = fit.raw.get_data()
    sf = float(fit.raw.info["sfreq"])
    n = int(round(protocol.duration * sf))
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for c in [*protocol.freqs, *([0.0] if protocol.rest else [])]:
        sel = fit.trials.onsets[np.isclose(fit.trials.freqs, c)]
        if not sel.size:
            continue
        X = np.stack([data[0, s:s + n] for s in sel])
        f, p = scipy.signal.welch(X, sf, nperseg=min(n, int(2 * sf)))
        ax.semilogy(f, p.mean(axis=0), label="rest" if c == 0 else f"{c:g} Hz")
    for c in protocol.freqs:
        ax.axvline(c, color="grey", lw=0.5, ls=":")
    ax.set(xlim=(3, min(45, sf / 2)), xlabel="frequency (Hz)", ylabel="PSD (V²/Hz)",
           title=f"{fit.raw.ch_names[0]}: mean spectrum per cued class")
    ax.legend()
    fig.tight_layout()
    return fig


def _confusion_figure(fit: CalibrationFit):
    import matplotlib.pyplot as plt

    assert fit.confusion is not None
    names = [str(c) if c != "rest" else "rest" for c in fit.summary["classes"]]
    fig, ax = plt.subplots(figsize=(4.5, 4))
    ax.imshow(fit.confusion, cmap="Blues")
    for (i, j), v in np.ndenumerate(fit.confusion):
        ax.text(j, i, str(v), ha="center", va="center")
    ax.set_xticks(range(len(names) + 1), [*names, "none"])
    ax.set_yticks(range(len(names)), names)
    ax.set(xlabel="decoded (out of fold)", ylabel="cued", title="confusion at trial end")
    fig.tight_layout()
    return fig


def _window_figure(fit: CalibrationFit):
    import matplotlib.pyplot as plt

    assert fit.windows is not None and fit.window_accuracy is not None
    fig, ax = plt.subplots(figsize=(5, 3.2))
    ax.plot(fit.windows, fit.window_accuracy, "o-")
    ax.axhline(fit.summary["chance"], color="grey", ls="--", label="chance")
    ax.set(xlabel="seconds after flicker onset", ylabel="accuracy", ylim=(0, 1.02),
           title="out-of-fold accuracy vs window")
    ax.legend()
    fig.tight_layout()
    return fig


def write_report(path, fit: CalibrationFit, protocol: CalibrationProtocol,
                 extra: dict | None = None) -> Path:
    """The calibration report as one HTML file (figures embedded)."""
    s = fit.summary
    lo, hi = s["cv_accuracy_ci95"]
    rows = [("detector", s["detector"]), ("selection policy", s["policy"]),
            ("trials used / cued", f"{s['trials_used']} / {s['trials_cued']}"),
            ("trials per class", s["per_class"]),
            ("CV accuracy at trial end", f"{s['cv_accuracy']:.1%} (95 % CI {lo:.1%} - "
                                         f"{hi:.1%}; chance {s['chance']:.0%})"),
            ("operating point", s["operating_point"]),
            ("expected false selections / min of rest", s["expected_false_per_min"]),
            ("expected target success", s["expected_target_success"]),
            ("expected median latency (s)", s["expected_latency_s"]),
            ("protocol", protocol.to_dict()), *(extra or {}).items()]
    return save_report(path, rows, [
        ("Per-class spectra", lambda: _spectra_figure(fit, protocol)),
        ("Confusion matrix", lambda: _confusion_figure(fit)),
        ("Accuracy vs window length", lambda: _window_figure(fit))])


def save_report(path, rows: list[tuple[str, Any]], figures: list[tuple[str, Any]]) -> Path:
    """A calibration report as one HTML file: a summary table, then the figures.

    Parameters
    ----------
    path : path
        The HTML file written.
    rows : list of (str, object)
        The summary table's rows (values shown as their ``str``).
    figures : list of (str, callable)
        Title and a function making the matplotlib figure (closed once added).
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    import mne

    table = "<table>" + "".join(f"<tr><th style='text-align:left'>{html.escape(str(k))}"
                                f"</th><td>{html.escape(str(v))}</td></tr>"
                                for k, v in rows) + "</table>"
    report = mne.Report(title="bcicore calibration", verbose=False)
    report.add_html(table, title="Summary")
    for title, make in figures:
        fig = make()
        report.add_figure(fig, title=title)
        plt.close(fig)
    out = Path(path)
    report.save(out, open_browser=False, overwrite=True, verbose=False)
    return out
