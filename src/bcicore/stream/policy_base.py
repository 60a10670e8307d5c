"""The base of the selection policies: calibration by grid, streaming and batch runs.

See :mod:`bcicore.stream.policies` for the policies themselves (this module holds
what every policy shares: fit's choice of a setting under an upper confidence bound
of the false rate, the label positions, the rest masks).
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Sequence
from typing import Any

import numpy as np
from scipy.stats import chi2
from sklearn.base import BaseEstimator

from .._validation import as_array, check_number, check_positive
from ..errors import NotFittedError, ValidationError
from ..protocols import Choice, Decision
from .records import DecisionRecord, SelfPacedScore, TrialLayout, score_selections

__all__ = ["BaseSelectionPolicy", "poisson_rate_upper", "THRESHOLDS"]

EPS_T = 1e-9  # seconds: decision times are multiples of the hop up to rounding


def poisson_rate_upper(n_events, seconds, confidence: float) -> np.ndarray:
    """One-sided upper confidence bound of a Poisson rate, per minute.

    The exact (Garwood 1936) bound: with ``n`` events in ``T`` minutes the rate is below
    :math:`\\chi^2_{c}(2n + 2) / (2T)` with confidence :math:`c` (``n = 0`` gives
    :math:`-\\ln(1-c)/T`).

    Parameters
    ----------
    n_events : int or array of int
        Events counted (false selections).
    seconds : float or array of float
        Observation time in seconds (> 0).
    confidence : float
        One-sided confidence level in (0, 1).

    Returns
    -------
    ndarray
        Upper bound of the rate in events per minute.
    """
    c = check_number(confidence, "confidence", 0.0, 1.0, low_open=True, high_open=True)
    n = np.asarray(n_events, dtype=np.float64)
    t = np.asarray(seconds, dtype=np.float64)
    if n.size and (not np.all(np.isfinite(n)) or n.min() < 0 or np.any(n != np.round(n))):
        raise ValidationError("n_events", "non-negative integer counts", n_events)
    if t.size and (not np.all(np.isfinite(t)) or t.min() <= 0):
        raise ValidationError("seconds", "positive finite observation times", seconds)
    return 0.5 * chi2.ppf(c, 2.0 * (n + 1.0)) / (t / 60.0)


def _check_calibration(records, layouts) -> tuple[list[DecisionRecord], list[TrialLayout]]:
    records, layouts = list(records), list(layouts)
    if not records or len(records) != len(layouts):
        raise ValidationError("layouts", f"one TrialLayout per record ({len(records)})",
                              len(layouts))
    for r in records:
        if not isinstance(r, DecisionRecord):
            raise ValidationError("records", "DecisionRecord streams", type(r).__name__)
    for lay in layouts:
        if not isinstance(lay, TrialLayout):
            raise ValidationError("layouts", "TrialLayout objects", type(lay).__name__)
    if not any(lay.is_rest.any() for lay in layouts):
        raise ValidationError("layouts", "calibration streams with rest trials, to "
                              "measure false selections", "no rest trial")
    if not any((~lay.is_rest).any() for lay in layouts):
        raise ValidationError("layouts", "calibration streams with target trials",
                              "only rest trials")
    return records, layouts


class BaseSelectionPolicy(BaseEstimator):
    """Base of the selection policies: streaming, batch runs and calibration by grid.

    It keeps the :class:`~bcicore.protocols.SelectionPolicy` protocol: the runners key on
    the position of a decision's label in the detector's classes (the calibration
    records' ``classes``, else the order in which labels first appear in the stream),
    never on the label's value, so any hashable label works.

    Subclasses define ``_settings()`` (the grid fit searches, as dicts), ``_runner(settings)``
    (a vectorised state machine stepping every setting at once), ``_chosen()`` (the
    setting in use) and ``curve_parameter`` (what the trade-off curve varies).
    """

    requires_fit = False
    curve_parameter = ""

    # ---- calibration --------------------------------------------------------------
    def _check_fit_params(self) -> None:
        for name, rule in self._grid_checks().items():  # validation: the candidate grids
            rule(getattr(self, name), name)
        check_positive(self.refractory, "refractory")
        if not (isinstance(self.false_cost, int | float) and self.false_cost >= 0):
            raise ValidationError("false_cost", "a non-negative number (success points per "
                                  "false selection per minute)", self.false_cost)
        check_positive(self.max_false_per_min, "max_false_per_min")
        check_number(self.false_confidence, "false_confidence", 0.0, 1.0, low_open=True,
                     high_open=True, allow_none=True)
        check_number(self.max_extra_per_trial, "max_extra_per_trial", 0.0, allow_none=True)

    def fit(self, records: Sequence[DecisionRecord], layouts: Sequence[TrialLayout]):
        """Choose the setting from calibration streams with known attention.

        Parameters
        ----------
        records : sequence of DecisionRecord
            Decisions of training data the detector did not learn from (nested).
        layouts : sequence of TrialLayout
            Where the cued trials lie in each record.
        """
        records, layouts = _check_calibration(records, layouts)
        self._check_fit_params()
        self._prepare(records)
        settings = self._settings()
        masks = [_rest_mask(rec, lay) for rec, lay in zip(records, layouts)]
        runs, peaks = zip(*(self._run_settings(settings, rec, rest=m, peaks=True)
                            for rec, m in zip(records, masks)))
        self._rest_peaks = np.max(np.stack(peaks), axis=0)  # (n_settings,) log-odds
        grace = min(float(self.refractory), 1.0)
        scores = []
        for g in range(len(settings)):
            total = SelfPacedScore()
            for run, lay in zip(runs, layouts):
                times, labels = run[g]
                total = total + score_selections(times, labels, lay, grace)
            scores.append(total)
        best = self._best(scores, settings)
        self._adopt(settings[best])
        s = scores[best]
        self.calibration_ = {"target_success": float(s.target_success),
                             "false_per_min": float(s.false_per_min),
                             "false_bound_per_min": float(self._false_measure([s])[0]),
                             "n_false": int(s.n_false), "n_extra": int(s.n_extra),
                             "median_latency_s": float(s.median_latency),
                             "n_target": int(s.n_target), "rest_s": float(s.rest_seconds),
                             "n_settings": len(settings),
                             "rest_peak_log_odds": float(self._rest_peaks[best])}
        self._after_fit(records, layouts, grace)
        self._stream = None  # the next update starts a stream with the chosen setting
        return self

    def _after_fit(self, records, layouts, grace: float) -> None:
        """What a subclass learns from the calibration at the chosen setting."""

    def _false_measure(self, scores: list[SelfPacedScore]) -> np.ndarray:
        """False selections per minute as fit weighs them: the upper confidence bound at
        ``false_confidence`` (None: the point estimate)."""
        if self.false_confidence is None:
            return np.array([s.false_per_min for s in scores])
        return poisson_rate_upper([s.n_false for s in scores],
                                  [s.rest_seconds for s in scores], self.false_confidence)

    def _feasible(self, settings: list[dict]) -> np.ndarray:
        """Settings a subclass allows besides the caps (all by default; never none)."""
        return np.ones(len(settings), dtype=bool)

    def _best(self, scores: list[SelfPacedScore], settings: list[dict]) -> int:
        false = self._false_measure(scores)
        success = np.array([s.target_success for s in scores])
        latency = np.array([s.median_latency if s.latencies else np.inf for s in scores])
        utility = success - float(self.false_cost) * false
        allowed = self._feasible(settings)
        if self.max_extra_per_trial is not None:
            extra = np.array([s.n_extra / max(s.n_target, 1) for s in scores])
            passes = allowed & (extra <= float(self.max_extra_per_trial) + 1e-12)
            # none passes: the allowed settings with the fewest extra selections
            allowed = passes if passes.any() else allowed & (extra == extra[allowed].min())
        feasible = allowed & (false <= float(self.max_false_per_min) + 1e-12)
        if not feasible.any():  # nothing meets the cap: the quietest allowed setting
            feasible = allowed & (false == false[allowed].min())
        utility = np.where(feasible, utility, -np.inf)
        # ties: fewer false selections, then a faster median latency, then grid order
        order = np.lexsort((np.arange(len(scores)), latency, false, -utility))
        return int(order[0])

    def operating_point(self) -> dict:
        """The setting in use (chosen by ``fit``), as plain values."""
        return dict(self._chosen())

    def set_operating_point(self, point: dict) -> None:
        """Use ``point`` (what :meth:`operating_point` returned, e.g. from a saved
        policy) instead of a setting chosen by ``fit``; its names must be this policy's."""
        names = set(self._settings()[0])  # the names of a setting (no fit needed)
        if not isinstance(point, dict) or set(point) != names:
            raise ValidationError("point", f"a dict with the names {sorted(names)}",
                                  sorted(point) if isinstance(point, dict) else point)
        self._adopt(point)

    # ---- running ------------------------------------------------------------------
    def _run_settings(self, settings: list[dict], record: DecisionRecord, rest=None,
                      peaks: bool = False):
        """``(times, labels)`` of the selections of every setting over ``record``; with
        ``peaks``, also the highest non-rest evidence (log-odds, per setting) over the
        decisions where ``rest`` is True (-inf without any, or for a policy without
        evidence)."""
        runner = self._runner(settings)
        classes = list(np.asarray(record.classes).tolist())
        out: list[tuple[list[float], list[Hashable]]] = [([], []) for _ in settings]
        times, scores, conf = record.times, record.scores, record.confident
        index = label_indices(record.labels, classes)
        peak = np.full(len(settings), -np.inf)
        for i in range(len(record)):
            fire, chosen = runner.step(times[i], scores[i], index[i], conf[i])
            if rest is not None and rest[i]:
                level = runner.peak()
                if level is not None:
                    peak = np.maximum(peak, level)
            if fire.any():
                for g in np.flatnonzero(fire):
                    out[g][0].append(float(times[i]))
                    out[g][1].append(classes[int(chosen[g])])
        runs = [(np.asarray(t), np.asarray(lab)) for t, lab in out]
        return (runs, peak) if peaks else runs

    def run(self, record: DecisionRecord, **overrides) -> tuple[np.ndarray, np.ndarray]:
        """Selections ``(times, labels)`` over ``record`` from a fresh state.

        ``overrides`` replace chosen values (e.g. ``threshold=0.9``) for this run only.
        """
        self._check_ready()
        setting = {**self._chosen(), **overrides}
        unknown = set(overrides) - set(self._chosen())
        if unknown:
            raise ValidationError("overrides", f"names among {sorted(self._chosen())}",
                                  sorted(unknown))
        return self._run_settings([setting], record)[0]

    def _check_ready(self) -> None:
        if self.requires_fit and not hasattr(self, "calibration_"):
            raise NotFittedError(f"{type(self).__name__}: call fit(records, layouts) with "
                                 "calibration streams first")

    def update(self, decisions: Sequence[Decision]) -> list[Choice]:
        """Feed decisions in stream order; returns the selections they complete."""
        self._check_ready()
        stream: Any = getattr(self, "_stream", None)
        if stream is None:
            stream = self._stream = self._runner([self._chosen()])
            fitted = getattr(self, "classes_", None)
            # the class positions: the fitted classes, else the order labels appear in
            self._positions = _Positions(None if fitted is None else list(fitted))
        out = []
        for d in decisions:
            if not isinstance(d, Decision):
                raise ValidationError("decisions", "Decision objects", type(d).__name__)
            index = self._positions.index(d.label)
            t = check_number(d.time, "decisions", allow_inf=False)  # validation
            scores = as_array(d.scores, "decisions", np.float64)
            fire, chosen = stream.step(t, scores, index, bool(d.confident))
            if fire[0]:
                out.append(Choice(self._positions.label(int(chosen[0])), float(d.time), d,
                                  stream.evidence()))
        return out

    def reset(self) -> None:
        """Forget the stream (evidence, refractory, disarmed classes); keep what fit learned."""
        self._stream = None

    def void(self) -> None:
        """The options on screen changed: evidence gathered so far is void; the refractory
        time and the release of a just-selected class still hold (the user's gaze and the
        detector's window have not moved)."""
        stream = getattr(self, "_stream", None)
        if stream is not None:
            stream.void()

    def rearm(self) -> None:
        """The wait for a selection timed out: the refractory time and the disarmed
        classes are forgotten, the evidence is kept. A user who keeps attending the class
        just selected gets it again as soon as its evidence holds the threshold; a user
        who watches keeps the rest evidence of the watching, which :meth:`reset` would
        throw away (a uniform start is what lets a burst of stimulus-like EEG select).
        A policy whose runner cannot rearm is reset."""
        stream = getattr(self, "_stream", None)
        if stream is None:
            return
        rearm = getattr(stream, "rearm", None)
        if callable(rearm):
            rearm()
        else:
            self.reset()

    # ---- hooks --------------------------------------------------------------------
    def _grid_checks(self) -> dict:
        """Parameter name -> ``rule(value, name)`` checked before fit (validation)."""
        return {}

    def _prepare(self, records: list[DecisionRecord]) -> None:
        """Learn what the records tell about the detector (classes)."""

    def _settings(self) -> list[dict]:
        raise NotImplementedError

    def _adopt(self, setting: dict) -> None:
        raise NotImplementedError

    def _chosen(self) -> dict:
        raise NotImplementedError

    def _runner(self, settings: list[dict]):
        raise NotImplementedError


class _Positions:
    """Position of each label among the detector's classes (None = rest: NaN)."""

    def __init__(self, classes: list | None):
        self.fixed = classes is not None
        self.classes: list = [] if classes is None else classes
        self._of = {label_key(c): i for i, c in enumerate(self.classes)}

    def index(self, label: Hashable | None) -> float:
        if label is None:
            return math.nan
        try:
            i = self._of.get(label_key(label))
        except TypeError:
            raise ValidationError("decisions", "hashable labels", label) from None
        if i is None:
            if self.fixed:
                raise ValidationError("decisions", f"labels among the classes "
                                      f"{self.classes} seen in fit", label)
            i = self._of[label_key(label)] = len(self.classes)
            self.classes.append(label)
        return float(i)

    def label(self, i: int) -> Hashable:
        return self.classes[i]


#: The default threshold grid of :class:`EvidencePolicy`: log-odds 0.5, 1.0, ..., 8.0 (a
#: uniform grid in the units of ``rest_margin``), rounded to 6 decimals.
THRESHOLDS = tuple(round(1.0 / (1.0 + math.exp(-0.5 * k)), 6) for k in range(1, 17))


def logit(p: float) -> float:
    return math.log(p) - math.log1p(-p)


def sigmoid(x: float) -> float:
    return 1.0 / (1.0 + math.exp(-x)) if x > -700 else 0.0


def _rest_mask(record: DecisionRecord, layout: TrialLayout) -> np.ndarray:
    """Decisions of ``record`` inside the rest trials ``[cue, cue + duration]``."""
    mask = np.zeros(len(record), dtype=bool)
    for cue in layout.cues[layout.is_rest]:
        mask |= (record.times >= cue) & (record.times <= cue + layout.duration)
    return mask


def label_key(label: Hashable) -> Hashable:
    """Dictionary key of a class: NaN (a record's rest) and None are the same class."""
    if label is None or (isinstance(label, float | np.floating) and math.isnan(label)):
        return None
    return label


def label_indices(labels: np.ndarray, classes: list) -> np.ndarray:
    """Position in ``classes`` of each of a record's labels (NaN = rest or bad window)."""
    positions = _Positions(classes)
    return np.array([positions.index(label_key(lab)) for lab in np.asarray(labels).tolist()],
                    dtype=np.float64)
