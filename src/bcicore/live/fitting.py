"""Fit what a calibration recorded: the decoder, the policy's operating point, a report.

:func:`fit_calibration` reads the trials of a calibration folder
(:func:`~bcicore.live.calibrate.calibration_trials`), streams them through detectors
fitted on the other folds (:func:`bcicore.evaluation.selfpaced.nested_calibration`,
exactly what the self-paced evaluation does), scores those out-of-fold decisions (the
decision at ``cue + w`` for every ``w`` up to the trial's length: accuracy vs window
length, the confusion matrix and the accuracy at the trial's end with a Wilson 95 %
interval), chooses the selection policy's operating point on them (its ``fit``), and
fits the final detector on every trial. It also checks that the markers mark the
stimulation (:func:`marker_check`, by :func:`bcicore.evaluation.timing.ssvep_response_timing`,
no decoder): where the SSVEP appears relative to the trials' onsets, against the range
seen on ssvep-exo (:data:`EXPECTED_ONSET_S`); a marker stream that lags or leads the
flicker moves every "cue + t" figure by as much, so the report says so.
:func:`write_report` makes the one-file HTML report (``mne.Report``).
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
from ..evaluation.timing import ResponseTiming, ssvep_response_timing
from ..simulate.stream_users import DEFAULT_DETECTOR as SELF_PACED_DETECTOR
from ..stream.recording import read_recording
from ..stream.selector import check_evidence_counted_once
from .calibrate import CalibrationProtocol, Trials, calibration_trials

__all__ = ["CalibrationFit", "fit_calibration", "wilson_interval", "write_report",
           "DEFAULT_DETECTOR", "DEFAULT_DETECTOR_PARAMS", "DEFAULT_POLICY", "save_report",
           "EXPECTED_ONSET_S", "marker_check"]

#: The strongest registered SSVEP detector (84 % on ssvep-exo, 4 classes; NOTES.md).
DEFAULT_DETECTOR = "ssvep-cca-lr"
#: Its parameters by default: the self-paced configuration the closed-loop studies and
#: docs/self_paced.md evaluate (the simulated users of a live experiment run it too).
DEFAULT_DETECTOR_PARAMS: dict = dict(SELF_PACED_DETECTOR[1]) \
    if SELF_PACED_DETECTOR[0] == DEFAULT_DETECTOR else {}
#: The policy that accumulates the detector's posteriors (issue 22's self-paced one).
DEFAULT_POLICY = "evidence"
#: Where the median SNR course reaches its midpoint relative to the markers (window
#: centre, s) for a marker stream that marks the flicker: ssvep-exo's six subjects with
#: an onset and in-time markers lie at 0.75-2.75 s; its subject 08, whose markers come
#: late, at -1.0 / -0.75 s (docs/ssvep.md, "Do the markers mark the stimulation?").
EXPECTED_ONSET_S = (0.0, 3.0)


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
    timing: ResponseTiming | None = None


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


def marker_check(session, protocol: CalibrationProtocol) -> tuple[ResponseTiming | None,
                                                                   dict[str, Any]]:
    """Where the SSVEP appears relative to a calibration's trial onsets.

    Parameters
    ----------
    session : object with ``data``, ``sfreq``, ``onsets``, ``freqs``
        The calibration recording and its trials (0 Hz: rest).
    protocol : CalibrationProtocol
        Its protocol: windows centred from 3 s before the onsets (as in
        ``examples/ssvep_marker_timing.py``: the course needs a baseline before any
        response, and a previous trial's flicker is mostly at another frequency) to 1 s
        past the flicker's end.

    Returns
    -------
    timing : ResponseTiming or None
        The time course (None when it could not be measured).
    check : dict
        ``onset_s`` (window centre, s, or None), ``censored``, ``n_trials``, ``expected_s``
        (:data:`EXPECTED_ONSET_S`), ``status`` (``"ok"``; ``"early"``: the response is
        there before the markers; ``"late"``; ``"none"``: no onset; ``"not measured"``)
        and ``message``, a sentence for the operator.
    """
    lo, hi = EXPECTED_ONSET_S
    check: dict[str, Any] = {"onset_s": None, "censored": False, "n_trials": 0,
                             "expected_s": [lo, hi]}
    try:
        timing = ssvep_response_timing(session.data, session.sfreq, session.onsets,
                                       session.freqs, tmin=-3.0,
                                       tmax=protocol.duration + 1.0)
    except ValidationError as exc:  # e.g. no target trial whose windows fit
        check.update(status="not measured", message=f"marker check not measured: {exc}")
        return None, check
    check.update(onset_s=timing.onset, censored=timing.censored, n_trials=timing.n_trials)
    where = "docs/ssvep.md, 'Do the markers mark the stimulation?'"
    if timing.censored or (timing.onset is not None and timing.onset < lo):
        at = "before the first window" if timing.censored else f"at {timing.onset:+.2f} s"
        check.update(status="early", message=(
            f"the SSVEP appears {at} relative to the trial onsets, before the flicker "
            f"should have started: the markers lag the stimulation; check the marker "
            f"stream's latency before trusting any 'cue + t' figure ({where})"))
    elif timing.onset is not None and timing.onset > hi:
        check.update(status="late", message=(
            f"the SSVEP appears only at {timing.onset:+.2f} s after the trial onsets "
            f"(expected {lo:g} to {hi:g} s): the markers may lead the stimulation, or "
            f"the response is slow; check the marker stream's latency ({where})"))
    elif timing.onset is None:
        check.update(status="none", message=(
            f"no SSVEP onset found in the {timing.n_trials} target trials (too little "
            f"response, or a course that never holds): the marker timing is not checked"))
    else:
        check.update(status="ok", message=(
            f"the SSVEP appears at {timing.onset:+.2f} s after the trial onsets "
            f"(expected {lo:g} to {hi:g} s)"))
    return timing, check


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
    timing, summary["marker_check"] = marker_check(session, protocol)
    return CalibrationFit(final, pol, trials, raw, summary, conf, windows, acc / n, timing)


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


def _timing_figure(fit: CalibrationFit):
    import matplotlib.pyplot as plt

    assert fit.timing is not None
    t = fit.timing
    fig, ax = plt.subplots(figsize=(6, 3.2))
    ax.plot(t.times, t.snr, "o-", ms=3)
    ax.axhline((t.baseline + t.plateau) / 2, color="grey", ls="--", lw=0.8,
               label="midpoint of the course")
    ax.axvline(0, color="k", lw=0.8)
    lo, hi = EXPECTED_ONSET_S
    ax.axvspan(lo, hi, color="C2", alpha=0.12, label=f"expected onset {lo:g} to {hi:g} s")
    if t.onset is not None:
        ax.axvline(t.onset, color="C3", lw=1.2, label=f"onset {t.onset:+.2f} s")
    ax.set(xlabel="window centre relative to the trial onsets (s)",
           ylabel="median SNR, attended frequency",
           title=f"do the markers mark the flicker? ({t.n_trials} target trials)")
    ax.legend(fontsize=8)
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
            *([("marker check", f"{s['marker_check']['status']}: "
                f"{s['marker_check']['message']}")] if "marker_check" in s else []),
            ("protocol", protocol.to_dict()), *(extra or {}).items()]
    figures = [("Per-class spectra", lambda: _spectra_figure(fit, protocol)),
               ("Confusion matrix", lambda: _confusion_figure(fit)),
               ("Accuracy vs window length", lambda: _window_figure(fit))]
    if fit.timing is not None:
        figures.append(("SSVEP time course around the markers", lambda: _timing_figure(fit)))
    return save_report(path, rows, figures)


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
