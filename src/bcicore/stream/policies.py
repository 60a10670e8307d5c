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
``target_success - false_cost * F`` among those with ``F <= max_false_per_min``, where
``F`` is the one-sided upper confidence bound (Garwood 1936, at ``false_confidence``) of
the Poisson rate of false selections per minute of calibration rest — not the point
estimate, which on 40 s of rest reads 0/min for a setting that makes 3/min on the next
session — and, with ``max_extra_per_trial``, at most that many extra selections per
target trial (one look selects once). :class:`EvidencePolicy` also keeps its threshold
``rest_margin`` log-odds above the highest evidence seen at calibration rest, and
:meth:`EvidencePolicy.adapt_rest` raises it on the new session's known rest.

Streaming use: ``update(decisions) -> list[Choice]``, ``reset()`` (a new stream) and
``void()`` (the options on screen changed: evidence void); batch use on a
:class:`~bcicore.stream.records.DecisionRecord`: ``run(record) -> (times, labels)``,
which gives exactly the choices ``update`` would.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import numpy as np

from .._validation import check_int, check_number, check_numbers, check_positive
from ..errors import ValidationError
from ..protocols import Choice, Decision
from .policy_base import (
    EPS_T,
    THRESHOLDS,
    BaseSelectionPolicy,
    label_indices,
    label_key,
    logit,
    poisson_rate_upper,
    sigmoid,
)
from .records import DecisionRecord

__all__ = ["Choice", "BaseSelectionPolicy", "DwellPolicy", "EvidencePolicy",
           "poisson_rate_upper", "THRESHOLDS"]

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
        fire = valid & (self.count >= self.k) & (t - self.last >= self.refractory - EPS_T)
        if fire.any():  # a selection consumes its decisions: k new ones for the next
            self.last[fire] = t
            self.count[fire] = 0
            self.prev[fire] = np.nan
        return fire, np.full(self.k.size, 0 if math.isnan(label) else int(label))

    def evidence(self):
        return None

    def peak(self):
        return None

    def void(self):
        self.count[:] = 0
        self.prev[:] = np.nan

    def rearm(self):
        # the run of agreeing decisions is the evidence: kept
        self.last[:] = -np.inf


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
    false_confidence : float or None
        One-sided confidence in (0, 1) of the Poisson upper bound
        (:func:`poisson_rate_upper`) fit weighs the false rate by; None: the point
        estimate (the dwell baseline's default).
    max_extra_per_trial : float or None
        Settings with more extra selections per target trial on the calibration streams
        are not chosen; None: no limit.

    Attributes
    ----------
    k_ : int
        The run length in use.
    calibration_ : dict
        Calibration score at the chosen setting.
    """

    curve_parameter = "k"

    def __init__(self, k=4, ks=(2, 3, 4, 5, 6, 8, 10, 12), refractory=1.0, false_cost=0.1,
                 max_false_per_min=2.0, false_confidence=None, max_extra_per_trial=None):
        self.k = k
        self.ks = ks
        self.refractory = refractory
        self.false_cost = false_cost
        self.max_false_per_min = max_false_per_min
        self.false_confidence = false_confidence
        self.max_extra_per_trial = max_extra_per_trial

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
                & (t - self.last >= self.refractory - EPS_T) & self.armed[self.rows, chosen])
        if fire.any():
            self.last[fire] = t
            self.armed[self.rows[fire], chosen[fire]] = False
        return fire, chosen

    def evidence(self):
        return np.exp(self.log_b[0])

    def peak(self):
        # log-odds log b/(1 - b) of the most probable non-rest state, per setting
        masked = self.log_b.copy()
        masked[:, self.rest] = -np.inf
        top = np.minimum(masked.max(axis=1), -1e-15)
        return top - np.log(-np.expm1(top))

    def void(self):
        # evidence back to uniform; a selected class stays disarmed until the evidence
        # after the reset shows it released
        self.log_b[:] = -math.log(self.log_b.shape[1])

    def rearm(self):
        # the posterior is kept (bounded by the hazard's leak, so it never outlasts the
        # user's attention by more than the time to overturn it)
        self.armed[:] = True
        self.last[:] = -np.inf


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
    false_confidence : float or None
        Confidence of the Poisson upper bound of the calibration false rate that the cap
        and the utility use (0.7: with 40 s of calibration rest, only settings without a
        false selection there pass a cap of 2/min); None: the point estimate.
    max_extra_per_trial : float or None
        Most extra selections per target trial allowed on the calibration streams (one
        look selects once); None: no limit.
    rest_margin : float or None
        Log-odds by which the threshold must exceed the highest non-rest evidence
        (:math:`\\log b/(1-b)`) seen during the calibration's rest trials, and, after
        :meth:`adapt_rest`, during the new session's known rest (when no threshold of
        the grid clears it, fit keeps the settings that clear it by the most); None: no
        such rule.
    min_threshold : float or None
        Lowest threshold fit may choose (a floor shared by every user, chosen leave one
        subject out on the development subjects: 40 s of one session's rest cannot vouch
        for a lower one); None: no floor.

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
    fit_threshold_ : float
        The threshold fit chose (``threshold_`` before :meth:`adapt_rest` raised it).
    rest_peak_ : float
        Highest non-rest evidence (log-odds) seen at known rest under the chosen setting:
        the calibration's rest trials, then every stretch given to :meth:`adapt_rest`.
    target_peak_ : float
        Median over the calibration's target trials of the highest evidence (log-odds)
        of the cued class in ``[cue + grace, cue + duration]``: the ceiling of
        :meth:`adapt_rest`.
    """

    requires_fit = True
    curve_parameter = "threshold"
    #: it sums the posteriors of successive decisions: a detector that already does
    #: (``accumulates_evidence``) would have its evidence counted twice
    accumulates_evidence = True

    def __init__(self, alphas=(0.35, 0.5, 0.7, 1.0), hazards=(0.01, 0.03, 0.1),
                 thresholds=THRESHOLDS, releases=(0.5,), refractory=1.0, rest_label=0.0,
                 false_cost=0.1, max_false_per_min=2.0, false_confidence=0.7,
                 max_extra_per_trial=0.25, rest_margin=0.0, min_threshold=0.98):
        self.alphas = alphas
        self.hazards = hazards
        self.thresholds = thresholds
        self.releases = releases
        self.refractory = refractory
        self.rest_label = rest_label
        self.false_cost = false_cost
        self.max_false_per_min = max_false_per_min
        self.false_confidence = false_confidence
        self.max_extra_per_trial = max_extra_per_trial
        self.rest_margin = rest_margin
        self.min_threshold = min_threshold

    def _prepare(self, records: list[DecisionRecord]) -> None:
        classes = list(np.asarray(records[0].classes).tolist())
        for r in records[1:]:
            keys = [label_key(c) for c in np.asarray(r.classes).tolist()]
            if keys != [label_key(c) for c in classes]:
                raise ValidationError("records", f"one detector's classes {classes}",
                                      np.asarray(r.classes).tolist())
        keys = [label_key(c) for c in classes]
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
                "rest_label": lambda v, a: check_number(v, a),
                "rest_margin": lambda v, a: check_number(v, a, 0.0, allow_none=True),
                "min_threshold": self._check_min_threshold}

    def _check_min_threshold(self, value, name) -> None:
        floor = check_number(value, name, 0.0, 1.0, high_open=True, allow_none=True)
        top = max(float(v) for v in check_numbers(self.thresholds, "thresholds", 0.0, 1.0,
                                                  low_open=True))
        if floor is not None and floor > top:
            raise ValidationError(name, f"at most the largest of thresholds ({top})", value)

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

    def _feasible(self, settings: list[dict]) -> np.ndarray:
        # the threshold clears the highest evidence seen at calibration rest by the margin,
        # and is not below the floor (a population prior: one calibration session's 40 s
        # of rest cannot vouch for a lower threshold)
        theta = np.array([float(s["threshold"]) for s in settings])
        floor = theta >= (0.0 if self.min_threshold is None else float(self.min_threshold))
        if self.rest_margin is None:
            return floor
        slack = np.array([logit(t) for t in theta]) - self._rest_peaks
        clears = floor & (slack >= float(self.rest_margin) - 1e-12)
        # no threshold clears it: the settings that clear the rest evidence by the most
        return clears if clears.any() else floor & (slack == slack[floor].max())

    def _adopt(self, setting: dict) -> None:
        self.alpha_ = float(setting["alpha"])
        self.hazard_ = float(setting["hazard"])
        self.threshold_ = self.fit_threshold_ = float(setting["threshold"])
        self.release_ = None if setting["release"] is None else float(setting["release"])
        if hasattr(self, "_rest_peaks"):  # in fit; a loaded policy has its rest_peak_
            settings = self._settings()
            self.rest_peak_ = float(self._rest_peaks[settings.index(setting)])

    def _after_fit(self, records, layouts, grace: float) -> None:
        # the evidence the attended class reaches in calibration target trials: what
        # adapt_rest may not raise the threshold beyond (a user must still select)
        peaks = []
        keys = [label_key(c) for c in np.asarray(self.classes_).tolist()]
        for rec, lay in zip(records, layouts):
            runner = self._runner([self._chosen()])
            index = label_indices(rec.labels, list(np.asarray(rec.classes).tolist()))
            log_b = np.empty((len(rec), len(keys)))
            for i in range(len(rec)):
                runner.step(rec.times[i], rec.scores[i], index[i], rec.confident[i])
                log_b[i] = runner.log_b[0]
            for cue, label in zip(lay.cues, lay.labels):
                if label == lay.rest_label or label not in keys:
                    continue
                inside = (rec.times >= cue + grace) & (rec.times <= cue + lay.duration)
                if inside.any():
                    top = min(float(log_b[inside, keys.index(label)].max()), -1e-15)
                    peaks.append(top - math.log(-math.expm1(top)))
        self.target_peak_ = float(np.median(peaks)) if peaks else math.inf
        self.calibration_["target_peak_log_odds"] = self.target_peak_

    def adapt_rest(self, decisions) -> float:
        """Adapt the rest model to the new session from a stretch known to be rest.

        The decisions of a stretch in which the user is known not to select (the new
        session's rest trials, the robot walking autonomously, the pause after a
        selection) are filtered with the chosen setting from a fresh state; the highest
        non-rest evidence among them joins :attr:`rest_peak_`, and the threshold is
        raised (never lowered) to ``rest_margin`` log-odds above it, at most to the
        largest of ``thresholds`` and to :attr:`target_peak_` (so that a look still
        selects: a loop must not stall). Calls accumulate; a running stream keeps its
        state and uses the new threshold from its next decision.

        Parameters
        ----------
        decisions : DecisionRecord or sequence of Decision
            Decisions of the known rest, in stream order (at least one).

        Returns
        -------
        float
            The threshold now in use.
        """
        self._check_ready()
        if isinstance(decisions, DecisionRecord):
            record = decisions
        else:
            items = list(decisions) if isinstance(decisions, Sequence) else None
            if not items or not all(isinstance(d, Decision) for d in items):
                raise ValidationError("decisions", "a DecisionRecord or a non-empty "
                                      "sequence of Decision objects", decisions)
            try:
                record = DecisionRecord.from_decisions(items, self.classes_)
            except ValidationError as exc:  # scores of another detector's classes
                raise ValidationError("decisions", f"decisions with scores of the "
                                      f"{len(self.classes_)} classes seen in fit",
                                      exc.actual) from None
        if len(record) == 0:
            raise ValidationError("decisions", "at least one decision of known rest", 0)
        if [label_key(c) for c in np.asarray(record.classes).tolist()] != [
                label_key(c) for c in np.asarray(self.classes_).tolist()]:
            raise ValidationError("decisions", f"decisions over the classes "
                                  f"{np.asarray(self.classes_).tolist()} seen in fit",
                                  np.asarray(record.classes).tolist())
        _, peak = self._run_settings([self._chosen()], record,
                                     rest=np.ones(len(record), dtype=bool), peaks=True)
        self.rest_peak_ = max(self.rest_peak_, float(peak[0]))
        margin = 0.0 if self.rest_margin is None else float(self.rest_margin)
        # never above the grid, nor above the evidence the attended class reached in half
        # of the calibration's target trials (a threshold no look reaches stalls the user)
        top = min(max(float(v) for v in self.thresholds), sigmoid(self.target_peak_))
        needed = min(sigmoid(self.rest_peak_ + margin), top)
        self.threshold_ = max(self.threshold_, needed)
        stream = getattr(self, "_stream", None)
        if stream is not None:
            stream.log_threshold[:] = math.log(self.threshold_)
        return self.threshold_

    def _chosen(self) -> dict:
        return {"alpha": self.alpha_, "hazard": self.hazard_, "threshold": self.threshold_,
                "release": self.release_}

    def _runner(self, settings):
        return _EvidenceRunner(settings, self.rest_index_, self.classes_,
                               check_positive(self.refractory, "refractory"))
