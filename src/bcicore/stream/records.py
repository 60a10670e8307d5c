"""What a selection policy calibrates on: decision streams, trial layouts, the score.

* :class:`TrialLayout` — where the cued trials lie in a recording (cue times, labels);
* :class:`DecisionRecord` — a stream of detector decisions as plain arrays, the input of
  policy calibration and of the batch runs of a policy;
* :func:`score_selections` — the self-paced score of selections against the layout:
  a target trial succeeds when the **first** selection in ``[cue + grace, cue + duration]``
  is its class (its latency is recorded); every selection during a rest trial
  ``[cue, cue + duration]`` is a false selection, counted per minute of rest.

The offline protocols that produce and score these streams (nested calibration, leave one
session out) are in :mod:`bcicore.evaluation.selfpaced`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import ValidationError
from ..protocols import Decision

__all__ = ["TrialLayout", "DecisionRecord", "SelfPacedScore", "score_selections",
           "check_rest_trials"]


# ---------------------------------------------------------------------------------------
# layout of a recording and records of decisions

@dataclass(frozen=True)
class TrialLayout:
    """The cued trials of a continuous recording.

    Attributes
    ----------
    cues : ndarray of float, shape (n_trials,)
        Stream time of each cue in seconds (increasing).
    labels : ndarray of float, shape (n_trials,)
        The class the user was cued to attend (SSVEP: Hz), ``rest_label`` for rest.
    duration : float
        Seconds of each trial after its cue (5 s in ssvep-exo).
    rest_label : float
        Label of rest trials.
    """

    cues: np.ndarray
    labels: np.ndarray
    duration: float = 5.0
    rest_label: float = 0.0

    def __post_init__(self):
        cues = np.asarray(self.cues, dtype=np.float64).ravel()
        labels = np.asarray(self.labels, dtype=np.float64).ravel()
        if cues.shape != labels.shape:
            raise ValidationError("labels", f"{cues.size} labels, one per cue", labels.size)
        if not (np.isfinite(cues).all() and np.isfinite(labels).all()):
            raise ValidationError("cues", "finite cue times and labels", "NaN or inf")
        if cues.size and np.any(np.diff(cues) <= 0):
            raise ValidationError("cues", "strictly increasing cue times", cues.tolist()[:8])
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise ValidationError("duration", "a positive trial length in seconds",
                                  self.duration)
        object.__setattr__(self, "cues", cues)
        object.__setattr__(self, "labels", labels)

    @classmethod
    def from_session(cls, session, duration: float = 5.0,
                     rest_label: float = 0.0) -> TrialLayout:
        """The layout of an :class:`bcicore.io.datasets.SSVEPSession` (cue onsets in s)."""
        return cls(np.asarray(session.onsets) / float(session.sfreq),
                   np.asarray(session.freqs, dtype=np.float64), duration, rest_label)

    @property
    def is_rest(self) -> np.ndarray:
        return self.labels == self.rest_label


def check_rest_trials(layout: TrialLayout, where: str) -> None:
    """Raise when a recording has no rest trial (false selections could not be counted)."""
    if not layout.is_rest.any():
        raise ValidationError(
            where, f"a recording with rest trials (label {layout.rest_label}) to count "
            "false selections at rest", f"labels {sorted(set(layout.labels.tolist()))}")


@dataclass(frozen=True)
class DecisionRecord:
    """Detector decisions of one continuous stream, as arrays.

    Attributes
    ----------
    times : ndarray, shape (n,)
        Stream time of each decision in seconds (increasing).
    scores : ndarray, shape (n, n_classes)
        ``Decision.scores`` in ``classes`` order (NaN rows for bad windows).
    labels : ndarray of float, shape (n,)
        ``Decision.label``, NaN where it was None.
    confident : ndarray of bool, shape (n,)
    classes : ndarray, shape (n_classes,)
        The detector's ``classes_``.
    """

    times: np.ndarray
    scores: np.ndarray
    labels: np.ndarray
    confident: np.ndarray
    classes: np.ndarray

    def __post_init__(self):
        n = np.asarray(self.times).shape[0]
        scores = np.asarray(self.scores, dtype=np.float64).reshape(n, -1)
        if scores.shape[1] != len(self.classes):
            raise ValidationError("scores", f"{len(self.classes)} columns, one per class",
                                  scores.shape)
        object.__setattr__(self, "scores", scores)

    @classmethod
    def from_decisions(cls, decisions: Sequence[Decision], classes) -> DecisionRecord:
        classes = np.asarray(classes)
        n = len(decisions)
        scores = (np.stack([np.asarray(d.scores, dtype=np.float64) for d in decisions])
                  if n else np.empty((0, len(classes))))
        return cls(np.array([d.time for d in decisions], dtype=np.float64), scores,
                   np.array([np.nan if d.label is None else float(d.label)  # type: ignore[arg-type]
                             for d in decisions], dtype=np.float64),
                   np.array([d.confident for d in decisions], dtype=bool), classes)

    @classmethod
    def concatenate(cls, records: Sequence[DecisionRecord]) -> DecisionRecord:
        """Join records of one stream (e.g. out-of-fold segments) in time order."""
        if not records:
            raise ValidationError("records", "at least one record", 0)
        times = np.concatenate([r.times for r in records])
        order = np.argsort(times, kind="stable")
        return cls(times[order], np.concatenate([r.scores for r in records])[order],
                   np.concatenate([r.labels for r in records])[order],
                   np.concatenate([r.confident for r in records])[order], records[0].classes)

    def __len__(self) -> int:
        return int(self.times.shape[0])

    def decision(self, i: int) -> Decision:
        """Decision ``i`` as a :class:`bcicore.protocols.Decision`."""
        label = None if np.isnan(self.labels[i]) else float(self.labels[i])
        return Decision(label, self.scores[i], float(self.times[i]), bool(self.confident[i]))

    def decisions(self) -> list[Decision]:
        return [self.decision(i) for i in range(len(self))]


# ---------------------------------------------------------------------------------------
# the self-paced score

@dataclass(frozen=True)
class SelfPacedScore:
    """Selections scored against the cued trials (sums: scores of several streams add).

    Attributes
    ----------
    n_target, n_correct, n_wrong, n_missed : int
        Target trials; those whose first selection in ``[cue + grace, cue + duration]``
        was right, wrong, or that had none.
    latencies : tuple of float
        Seconds from cue to the first selection of each correct target trial.
    n_false : int
        Selections inside rest trials ``[cue, cue + duration]``.
    rest_seconds : float
        Seconds of rest trials scored.
    n_extra : int
        Further selections inside target trials after the first (repeats).
    n_unscored : int
        Selections outside every scored window (before the first cue, in pauses, after
        the end): reported, not scored, since the user's state there is unknown.
    n_wrong_previous : int
        Wrong first selections that picked the previous trial's stimulus (the attention
        before the cue, still in the detector's window).
    """

    n_target: int = 0
    n_correct: int = 0
    n_wrong: int = 0
    n_missed: int = 0
    latencies: tuple = ()
    n_false: int = 0
    rest_seconds: float = 0.0
    n_extra: int = 0
    n_unscored: int = 0
    n_wrong_previous: int = 0

    def __add__(self, other: SelfPacedScore) -> SelfPacedScore:
        return SelfPacedScore(
            self.n_target + other.n_target, self.n_correct + other.n_correct,
            self.n_wrong + other.n_wrong, self.n_missed + other.n_missed,
            self.latencies + other.latencies, self.n_false + other.n_false,
            self.rest_seconds + other.rest_seconds, self.n_extra + other.n_extra,
            self.n_unscored + other.n_unscored,
            self.n_wrong_previous + other.n_wrong_previous)

    @property
    def target_success(self) -> float:
        """Fraction of target trials whose first selection was right (NaN without any)."""
        return self.n_correct / self.n_target if self.n_target else float("nan")

    @property
    def false_per_min(self) -> float:
        """False selections per minute of rest (NaN without rest)."""
        return 60.0 * self.n_false / self.rest_seconds if self.rest_seconds else float("nan")

    @property
    def median_latency(self) -> float:
        """Median latency of correct first selections in seconds (NaN without any)."""
        return float(np.median(self.latencies)) if self.latencies else float("nan")

    def as_dict(self) -> dict:
        return {"n_target": int(self.n_target), "n_correct": int(self.n_correct),
                "n_wrong": int(self.n_wrong), "n_missed": int(self.n_missed),
                "n_false": int(self.n_false), "rest_s": float(self.rest_seconds),
                "n_extra": int(self.n_extra), "n_unscored": int(self.n_unscored),
                "n_wrong_previous": int(self.n_wrong_previous),
                "target_success": float(self.target_success),
                "false_per_min": float(self.false_per_min),
                "median_latency_s": float(self.median_latency)}


def score_selections(times, labels, layout: TrialLayout, grace: float) -> SelfPacedScore:
    """Score selections (stream times ``times``, selected ``labels``) against ``layout``.

    Parameters
    ----------
    times : array of float
        Stream time of each selection in seconds.
    labels : array of float
        The selected class of each selection.
    layout : TrialLayout
    grace : float
        Seconds after a target cue in which selections are not scored (the previous
        attention still fills the detector's window); the policy's refractory time.

    Returns
    -------
    SelfPacedScore
    """
    t = np.asarray(times, dtype=np.float64).ravel()
    lab = np.asarray(labels, dtype=np.float64).ravel()
    if t.shape != lab.shape:
        raise ValidationError("labels", f"{t.size} labels, one per selection time", lab.size)
    if not (0.0 <= grace < layout.duration):
        raise ValidationError("grace", f"seconds in [0, duration={layout.duration})", grace)
    order = np.argsort(t, kind="stable")
    t, lab = t[order], lab[order]
    scored = np.zeros(t.size, dtype=bool)
    n_correct = n_wrong = n_missed = n_false = n_extra = n_previous = 0
    latencies: list[float] = []
    n_rest = 0
    previous = np.nan
    for cue, label in zip(layout.cues, layout.labels):
        before, previous = previous, label
        if label == layout.rest_label:
            n_rest += 1
            lo = np.searchsorted(t, cue, side="left")
            hi = np.searchsorted(t, cue + layout.duration, side="right")
            n_false += int(hi - lo)
            scored[lo:hi] = True
            continue
        lo = np.searchsorted(t, cue + grace, side="left")
        hi = np.searchsorted(t, cue + layout.duration, side="right")
        scored[np.searchsorted(t, cue, side="left"):hi] = True
        if hi <= lo:
            n_missed += 1
            continue
        n_extra += int(hi - lo - 1)
        if lab[lo] == label:
            n_correct += 1
            latencies.append(float(t[lo] - cue))
        else:
            n_wrong += 1
            n_previous += int(lab[lo] == before)
    n_target = int((layout.labels != layout.rest_label).sum())
    return SelfPacedScore(n_target, n_correct, n_wrong, n_missed, tuple(latencies), n_false,
                          n_rest * layout.duration, n_extra, int((~scored).sum()),
                          n_previous)
