"""Selection policies: when does a stream of detector decisions become a selection?

A detector says every hop what the last window looks like; a self-paced BCI must decide
*when* the user means a selection, and must stay silent while the user rests. Two
policies (plugins of kind ``"selection"``), both with a refractory time after every
selection and both calibrated by :meth:`fit` on decision streams of training data only
(:func:`bcicore.evaluation.selfpaced.nested_calibration`):

* :class:`DwellPolicy` (``"dwell"``) — the baseline: ``k`` confident decisions in a row
  with the same label select it.
* :class:`EvidencePolicy` (``"evidence"``) — Bayesian accumulation of the detector's class
  posteriors in a hidden Markov model of the user's attention (rest or one stimulus),
  with a switching ("leak") rate, a posterior threshold and a release rule.

``fit`` tries every setting of the policy's grid on the calibration streams, scores each
with :func:`bcicore.stream.records.score_selections`, and keeps the one with the best
``target_success - false_cost * false_per_min`` among those with at most
``max_false_per_min`` false selections per minute of rest.

Streaming use: ``update(decisions) -> list[Choice]``, ``reset()`` (a new stream) and
``void()`` (the options on screen changed: evidence void); batch use on a
:class:`~bcicore.stream.records.DecisionRecord`: ``run(record) -> (times, labels)``,
which gives exactly the choices ``update`` would.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Hashable, Sequence
from typing import Any

import numpy as np
from sklearn.base import BaseEstimator

from .._validation import as_array, check_int, check_number, check_numbers, check_positive
from ..errors import NotFittedError, ValidationError
from ..protocols import Choice, Decision
from .records import DecisionRecord, SelfPacedScore, TrialLayout, score_selections

__all__ = ["Choice", "BaseSelectionPolicy", "DwellPolicy", "EvidencePolicy"]

_EPS_T = 1e-9  # seconds: decision times are multiples of the hop up to rounding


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
        runs = [self._run_settings(settings, rec) for rec in records]
        grace = min(float(self.refractory), 1.0)
        scores = []
        for g in range(len(settings)):
            total = SelfPacedScore()
            for run, lay in zip(runs, layouts):
                times, labels = run[g]
                total = total + score_selections(times, labels, lay, grace)
            scores.append(total)
        best = self._best(scores)
        self._adopt(settings[best])
        s = scores[best]
        self.calibration_ = {"target_success": float(s.target_success),
                             "false_per_min": float(s.false_per_min),
                             "median_latency_s": float(s.median_latency),
                             "n_target": int(s.n_target), "rest_s": float(s.rest_seconds),
                             "n_settings": len(settings)}
        self._stream = None  # the next update starts a stream with the chosen setting
        return self

    def _best(self, scores: list[SelfPacedScore]) -> int:
        false = np.array([s.false_per_min for s in scores])
        success = np.array([s.target_success for s in scores])
        latency = np.array([s.median_latency if s.latencies else np.inf for s in scores])
        utility = success - float(self.false_cost) * false
        feasible = false <= float(self.max_false_per_min) + 1e-12
        if not feasible.any():  # nothing meets the cap: the quietest setting
            feasible = false == false.min()
        utility = np.where(feasible, utility, -np.inf)
        # ties: fewer false selections, then a faster median latency, then grid order
        order = np.lexsort((np.arange(len(scores)), latency, false, -utility))
        return int(order[0])

    def operating_point(self) -> dict:
        """The setting in use (chosen by ``fit``), as plain values."""
        return dict(self._chosen())

    # ---- running ------------------------------------------------------------------
    def _run_settings(self, settings: list[dict], record: DecisionRecord):
        """``(times, labels)`` of the selections of every setting over ``record``."""
        runner = self._runner(settings)
        classes = list(np.asarray(record.classes).tolist())
        out: list[tuple[list[float], list[Hashable]]] = [([], []) for _ in settings]
        times, scores, conf = record.times, record.scores, record.confident
        index = _label_indices(record.labels, classes)
        for i in range(len(record)):
            fire, chosen = runner.step(times[i], scores[i], index[i], conf[i])
            if fire.any():
                for g in np.flatnonzero(fire):
                    out[g][0].append(float(times[i]))
                    out[g][1].append(classes[int(chosen[g])])
        return [(np.asarray(t), np.asarray(lab)) for t, lab in out]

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
        self._of = {_key(c): i for i, c in enumerate(self.classes)}

    def index(self, label: Hashable | None) -> float:
        if label is None:
            return math.nan
        try:
            i = self._of.get(_key(label))
        except TypeError:
            raise ValidationError("decisions", "hashable labels", label) from None
        if i is None:
            if self.fixed:
                raise ValidationError("decisions", f"labels among the classes "
                                      f"{self.classes} seen in fit", label)
            i = self._of[_key(label)] = len(self.classes)
            self.classes.append(label)
        return float(i)

    def label(self, i: int) -> Hashable:
        return self.classes[i]


def _key(label: Hashable) -> Hashable:
    """Dictionary key of a class: NaN (a record's rest) and None are the same class."""
    if label is None or (isinstance(label, float | np.floating) and math.isnan(label)):
        return None
    return label


def _label_indices(labels: np.ndarray, classes: list) -> np.ndarray:
    """Position in ``classes`` of each of a record's labels (NaN = rest or bad window)."""
    positions = _Positions(classes)
    return np.array([positions.index(_key(lab)) for lab in np.asarray(labels).tolist()],
                    dtype=np.float64)


# ---------------------------------------------------------------------------------------
# dwell

class _DwellRunner:
    """k agreeing confident decisions in a row, for several k at once."""

    def __init__(self, ks: np.ndarray, refractory: float):
        self.k = ks
        self.refractory = refractory
        self.count = np.zeros(ks.size, dtype=np.int64)
        self.prev = np.full(ks.size, np.nan)
        self.last = np.full(ks.size, -np.inf)

    def step(self, t, scores, label, confident):
        # a decision whose scores are not finite comes from a bad window: never evidence
        valid = bool(confident) and not math.isnan(label) and bool(np.isfinite(scores).all())
        if valid:
            self.count = np.where(self.prev == label, self.count + 1, 1)
            self.prev[:] = label
        else:
            self.count[:] = 0
            self.prev[:] = np.nan
        fire = valid & (self.count >= self.k) & (t - self.last >= self.refractory - _EPS_T)
        if fire.any():  # a selection consumes its decisions: k new ones for the next
            self.last[fire] = t
            self.count[fire] = 0
            self.prev[fire] = np.nan
        return fire, np.full(self.k.size, 0 if math.isnan(label) else int(label))

    def evidence(self):
        return None

    def void(self):
        self.count[:] = 0
        self.prev[:] = np.nan


class DwellPolicy(BaseSelectionPolicy):
    """``k`` confident decisions in a row with the same label make a selection.

    The plain dwell (debounce) of self-paced BCIs: a label is selected when the last
    ``k`` decisions all carried it with ``confident=True`` (rest and bad windows break
    the run); then nothing is selected for ``refractory`` seconds and the next selection
    needs ``k`` new decisions.

    Parameters
    ----------
    k : int
        Decisions in a row when ``ks`` is None (no choice in fit).
    ks : sequence of int or None
        Candidates ``fit`` chooses ``k_`` from; None keeps ``k``.
    refractory : float
        Seconds after a selection without selections (also the scoring grace, <= 1 s).
    false_cost : float
        Success points one false selection per minute costs in fit's utility.
    max_false_per_min : float
        Settings above this calibration false rate are not chosen.

    Attributes
    ----------
    k_ : int
        The run length in use.
    calibration_ : dict
        Calibration score at the chosen setting.
    """

    curve_parameter = "k"

    def __init__(self, k=4, ks=(2, 3, 4, 5, 6, 8, 10, 12), refractory=1.0, false_cost=0.1,
                 max_false_per_min=2.0):
        self.k = k
        self.ks = ks
        self.refractory = refractory
        self.false_cost = false_cost
        self.max_false_per_min = max_false_per_min

    def _grid_checks(self) -> dict:
        return {"k": lambda v, a: check_int(v, a, 1, 100_000),
                "ks": lambda v, a: None if v is None else check_numbers(
                    v, a, 1, 100_000, integer=True)}

    def _settings(self) -> list[dict]:
        ks = [self.k] if self.ks is None else list(self.ks)
        if not ks:
            raise ValidationError("ks", "at least one run length", self.ks)
        return [{"k": check_int(k, "ks", 1)} for k in ks]

    def _adopt(self, setting: dict) -> None:
        self.k_ = int(setting["k"])

    def _chosen(self) -> dict:
        return {"k": int(getattr(self, "k_", check_int(self.k, "k", 1)))}

    def _runner(self, settings):
        ks = np.array([check_int(s["k"], "k", 1) for s in settings], dtype=np.int64)
        return _DwellRunner(ks, check_positive(self.refractory, "refractory"))


# ---------------------------------------------------------------------------------------
# evidence accumulation

class _EvidenceRunner:
    """Forward filtering of the attended state for several settings at once.

    ``log_b`` (G, C): log posterior of each state; prediction mixes it with the uniform
    distribution at rate ``hazard``; the update adds ``alpha * log p_t``.
    """

    def __init__(self, settings, rest_index, classes, refractory):
        g = len(settings)
        col = lambda name: np.array([float(s[name]) for s in settings])[:, None]  # noqa: E731
        self.alpha = col("alpha")
        hazard = col("hazard")
        self.log_keep = np.log1p(-hazard)
        self.log_jump = np.log(hazard) - math.log(len(classes))
        self.log_threshold = np.log(col("threshold"))[:, 0]
        release = np.array([np.inf if s["release"] is None else math.log(s["release"])
                            for s in settings])
        self.log_release = release[:, None]
        self.rest = rest_index
        self.classes = classes
        self.refractory = refractory
        self.rows = np.arange(g)
        n = len(classes)
        self.log_b = np.full((g, n), -math.log(n))
        self.armed = np.ones((g, n), dtype=bool)
        self.last = np.full(g, -np.inf)

    def step(self, t, scores, label, confident):
        if scores.shape != (self.log_b.shape[1],):
            raise ValidationError("decisions", f"scores of the {self.log_b.shape[1]} classes "
                                  f"{self.classes.tolist()} seen in fit", scores.shape)
        log_b = np.logaddexp(self.log_keep + self.log_b, self.log_jump)
        if np.isfinite(scores).all():  # a bad window brings no evidence
            log_b = log_b + self.alpha * np.log(np.clip(scores, 1e-12, 1.0))
            top = log_b.max(axis=1, keepdims=True)  # log-sum-exp, without scipy's overhead
            log_b -= top + np.log(np.exp(log_b - top).sum(axis=1, keepdims=True))
        self.log_b = log_b
        self.armed |= log_b < self.log_release
        masked = log_b.copy()
        masked[:, self.rest] = -np.inf
        chosen = np.argmax(masked, axis=1)
        fire = ((log_b[self.rows, chosen] >= self.log_threshold)
                & (t - self.last >= self.refractory - _EPS_T) & self.armed[self.rows, chosen])
        if fire.any():
            self.last[fire] = t
            self.armed[self.rows[fire], chosen[fire]] = False
        return fire, chosen

    def evidence(self):
        return np.exp(self.log_b[0])

    def void(self):
        # evidence back to uniform; a selected class stays disarmed until the evidence
        # after the reset shows it released
        self.log_b[:] = -math.log(self.log_b.shape[1])


class EvidencePolicy(BaseSelectionPolicy):
    """Bayesian accumulation of detector posteriors with a rest state and a threshold.

    The attended state :math:`s_t` (rest or one stimulus class) is a Markov chain that
    keeps its value with probability :math:`1-h` per decision and otherwise jumps to a
    uniformly drawn state (Rabiner, Proc. IEEE 1989, forward recursion). The detector's
    posterior :math:`p_t(s)` (trained on balanced classes, hence a scaled likelihood) is
    tempered by :math:`\\alpha \\le 1`, because windows of consecutive decisions overlap
    and their evidence is not independent:

    .. math::

        b_t(s) \\propto \\left[(1-h)\\, b_{t-1}(s) + \\tfrac{h}{|S|}\\right] p_t(s)^{\\alpha} .

    Between two states the log-odds thus accumulate :math:`\\alpha \\log p_t(i)/p_t(j)`
    per decision, as in Wald's sequential probability ratio test, while the jump term
    bounds them (a leak), so evidence for an old attention is overturned in bounded
    time. A class :math:`c \\ne` rest is selected when :math:`b_t(c) \\ge \\theta`, at
    least ``refractory`` seconds after the previous selection, and if :math:`c` is armed.
    A selection disarms its class: with ``release`` :math:`\\rho`, it is re-armed once
    :math:`b_t(c) < \\rho` (one selection per onset of attention — to select the same
    option twice the user looks away); with ``release=None`` it is re-armed at once
    (repeated selections while the user keeps attending, one per refractory time).
    Bad windows (NaN scores) only advance the prediction step.

    Parameters
    ----------
    alphas, hazards, thresholds : sequence of float
        Grids of the tempering :math:`\\alpha \\in (0, 1]`, the switching probability per
        decision :math:`h \\in (0, 1)` and the posterior threshold :math:`\\theta \\in
        (0, 1)`; ``fit`` chooses one value of each.
    releases : sequence of (float or None)
        Grid of the release level :math:`\\rho \\in (0, 1)` or None (no release needed).
    refractory : float
        Seconds after a selection without selections (also the scoring grace, <= 1 s).
    rest_label : hashable
        The rest class of a detector that does not encode rest as None in its
        ``classes_`` (older records: 0.0); a None class is rest in any case.
    false_cost, max_false_per_min : float
        Fit's utility and cap, as in :class:`DwellPolicy`.

    Attributes
    ----------
    alpha_, hazard_, threshold_, release_ : float (``release_`` may be None)
        The chosen setting.
    classes_ : ndarray
        The detector's classes (from the calibration records).
    rest_index_ : int
        Position of the rest class in ``classes_``.
    calibration_ : dict
        Calibration score at the chosen setting.
    """

    requires_fit = True
    curve_parameter = "threshold"

    def __init__(self, alphas=(0.35, 0.5, 0.7, 1.0), hazards=(0.01, 0.03, 0.1),
                 thresholds=(0.7, 0.8, 0.9, 0.95, 0.98, 0.99, 0.995), releases=(0.5, None),
                 refractory=1.0, rest_label=0.0, false_cost=0.1, max_false_per_min=2.0):
        self.alphas = alphas
        self.hazards = hazards
        self.thresholds = thresholds
        self.releases = releases
        self.refractory = refractory
        self.rest_label = rest_label
        self.false_cost = false_cost
        self.max_false_per_min = max_false_per_min

    def _prepare(self, records: list[DecisionRecord]) -> None:
        classes = list(np.asarray(records[0].classes).tolist())
        for r in records[1:]:
            if [_key(c) for c in np.asarray(r.classes).tolist()] != [_key(c) for c in classes]:
                raise ValidationError("records", f"one detector's classes {classes}",
                                      np.asarray(r.classes).tolist())
        keys = [_key(c) for c in classes]
        rest = keys.index(None) if None in keys else next(
            (i for i, c in enumerate(classes) if c == self.rest_label), None)
        if rest is None:
            raise ValidationError("records", f"decisions of a detector with a rest class "
                                  f"(None, or rest_label={self.rest_label}) and class "
                                  f"probabilities (e.g. ssvep-cca-lr)", f"classes {classes}")
        for r in records:
            ok = np.isfinite(r.scores).all(axis=1)
            s = r.scores[ok]
            if s.size and (s.min() < 0 or np.abs(s.sum(axis=1) - 1).max() > 1e-6):
                raise ValidationError("records", "decision scores that are class "
                                      "probabilities (non-negative, summing to 1)",
                                      f"rows summing to {s.sum(axis=1)[:3].round(3).tolist()}")
        self.classes_ = np.asarray(records[0].classes)
        self.rest_index_ = int(rest)

    def _grid_checks(self) -> dict:
        return {"alphas": lambda v, a: check_numbers(v, a, 0.0, 1.0, low_open=True),
                "hazards": lambda v, a: check_numbers(v, a, 0.0, 1.0, low_open=True),
                "thresholds": lambda v, a: check_numbers(v, a, 0.0, 1.0, low_open=True),
                "releases": lambda v, a: check_numbers(v, a, 0.0, 1.0, low_open=True,
                                                       allow_none_items=True),
                "rest_label": lambda v, a: check_number(v, a)}

    def _settings(self) -> list[dict]:
        grids = {"alpha": self.alphas, "hazard": self.hazards, "threshold": self.thresholds,
                 "release": self.releases}
        for name, grid in grids.items():
            if len(grid) == 0:
                raise ValidationError(f"{name}s", "at least one candidate value", grid)
        for a in self.alphas:
            if not (isinstance(a, int | float) and 0 < a <= 1):
                raise ValidationError("alphas", "values in (0, 1]", self.alphas)
        for name in ("hazards", "thresholds"):
            for v in getattr(self, name):
                if not (isinstance(v, int | float) and 0 < v < 1):
                    raise ValidationError(name, "values in (0, 1)", getattr(self, name))
        for v in self.releases:
            if v is not None and not (isinstance(v, int | float) and 0 < v < 1):
                raise ValidationError("releases", "values in (0, 1) or None", self.releases)
        return [dict(zip(grids, combo)) for combo in itertools.product(*grids.values())]

    def _adopt(self, setting: dict) -> None:
        self.alpha_ = float(setting["alpha"])
        self.hazard_ = float(setting["hazard"])
        self.threshold_ = float(setting["threshold"])
        self.release_ = None if setting["release"] is None else float(setting["release"])

    def _chosen(self) -> dict:
        return {"alpha": self.alpha_, "hazard": self.hazard_, "threshold": self.threshold_,
                "release": self.release_}

    def _runner(self, settings):
        return _EvidenceRunner(settings, self.rest_index_, self.classes_,
                               check_positive(self.refractory, "refractory"))
