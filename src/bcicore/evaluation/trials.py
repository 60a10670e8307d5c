"""Pseudo-online evaluation of streaming detectors on recorded sessions.

Protocol (leave one session out, within subject):

1. fit a fresh detector on the 5 s epochs (from cue onset) of every other session of the
   subject (training-free detectors use them only to calibrate their rest threshold);
2. cut every trial of the held-out session to ``[cue - 1.5 s, cue + 5 s]`` and
   concatenate them **in a shuffled order**, so that neither the position in the session
   nor the fixed class order of the recording can be learned;
3. stream the result in chunks of 32 samples, as an amplifier would deliver it;
4. score each trial by the last decision at or before ``cue + t`` for each scoring time
   ``t`` (4 s by default; ``label=None`` counts as rest) and record the delay of the first
   confident decision after the cue.

The 3-class variant streams the same data through an *unfitted* training-free detector
and scores the target trials only.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import ValidationError
from .split import leave_one_session_out

__all__ = ["TrialResult", "SubjectResult", "concatenate_trials", "stream_session",
           "evaluate_trials", "confusion_matrix", "seconds_per_decision"]


@dataclass(frozen=True)
class TrialResult:
    """Outcome of one streamed trial.

    ``predicted`` is the label scored at the first scoring time; ``predictions`` holds
    the label at each of the scoring times ``at`` (seconds after the cue).
    """

    subject: int
    session: int
    true: float
    predicted: float
    first_label: float | None  # label of the first confident decision after the cue
    first_delay: float | None  # seconds from cue to that decision
    at: tuple[float, ...] = (4.0,)
    predictions: tuple[float, ...] = ()

    def predicted_at(self, t: float) -> float:
        """The label scored at ``t`` seconds after the cue (one of ``at``)."""
        for a, p in zip(self.at, self.predictions or (self.predicted,)):
            if abs(a - t) < 1e-9:
                return p
        raise ValidationError("at", f"one of the scoring times {list(self.at)} s", t)


@dataclass
class SubjectResult:
    """All trials of one subject and the accuracy over them."""

    subject: int
    trials: list[TrialResult] = field(default_factory=list)

    def accuracy(self, targets_only: bool = False, at: float | None = None) -> float:
        """Share of trials decided right (at the scoring time ``at``, default the first)."""
        trials = [t for t in self.trials if t.true != 0.0 or not targets_only]
        if at is None:
            return float(np.mean([t.predicted == t.true for t in trials]))
        return float(np.mean([t.predicted_at(at) == t.true for t in trials]))

    def delays(self) -> np.ndarray:
        """Delays of first confident decisions that were correct, target trials only."""
        return np.array([t.first_delay for t in self.trials
                         if t.true != 0.0 and t.first_delay is not None
                         and t.first_label == t.true])


def concatenate_trials(data: np.ndarray, onsets: np.ndarray, labels: np.ndarray, sfreq: float,
                       tmin: float = -1.5, tmax: float = 5.0, rng=None):
    """Cut ``[cue + tmin, cue + tmax)`` around each onset and join them in shuffled order.

    Returns
    -------
    stream : ndarray (n_channels, n_trials * n_cut)
    cues : ndarray of float
        Stream time in seconds of each trial's cue, in stream order.
    labels : ndarray
        The trials' labels in stream order.
    order : ndarray of int
        Index of each streamed trial in the session.
    """
    a, b = int(round(tmin * sfreq)), int(round(tmax * sfreq))
    if b <= a:
        raise ValidationError("tmax", f"greater than tmin={tmin}", tmax)
    if onsets.min() + a < 0 or onsets.max() + b > data.shape[1]:
        raise ValidationError("onsets", f"trials inside the recording for [{tmin}, {tmax}] s",
                              (int(onsets.min() + a), int(onsets.max() + b)))
    rng = np.random.default_rng(rng)
    order = rng.permutation(len(onsets))
    stream = np.concatenate([data[:, onsets[i] + a : onsets[i] + b] for i in order], axis=1)
    cues = (np.arange(len(order)) * (b - a) - a) / sfreq
    return stream, cues, np.asarray(labels)[order], order


def _score_times(score_at) -> tuple[float, ...]:
    times = tuple(float(t) for t in np.atleast_1d(score_at))
    if not times or any(not np.isfinite(t) for t in times):
        raise ValidationError("score_at", "one or more finite times after the cue (s)",
                              score_at)
    return times


def stream_session(detector, session, chunk: int = 32, score_at: float | Sequence[float] = 4.0,
                   tmin: float = -1.5, tmax: float = 5.0, random_state=None,
                   subject: int | None = None) -> list[TrialResult]:
    """Stream one session's shuffled trials through ``detector`` and score every trial.

    ``score_at`` may list several times after the cue: each trial is then scored at each
    of them from the same stream (``TrialResult.predictions``).
    """
    if chunk < 1:
        raise ValidationError("chunk", "at least 1 sample", chunk)
    at = _score_times(score_at)
    stream, cues, labels, _ = concatenate_trials(session.data, session.onsets, session.freqs,
                                                 session.sfreq, tmin, tmax, random_state)
    detector.reset()
    decisions = []
    for start in range(0, stream.shape[1], chunk):
        decisions += detector.update(stream[:, start : start + chunk])
    times = np.array([d.time for d in decisions])
    results = []
    for cue, true in zip(cues, labels):
        predictions = []
        for t in at:
            # last decision at or before cue + t (a small tolerance absorbs rounding)
            i = np.searchsorted(times, cue + t + 1e-9, side="right") - 1
            in_trial = i >= 0 and times[i] >= cue + tmin
            label = decisions[i].label if in_trial else None
            predictions.append(0.0 if label is None else float(label))
        first_label, first_delay = None, None
        for j in range(np.searchsorted(times, cue, side="left"), len(decisions)):
            if times[j] > cue + tmax:
                break
            d = decisions[j]
            if d.confident and d.label is not None:
                first_label, first_delay = d.label, float(times[j] - cue)
                break
        results.append(TrialResult(
            subject if subject is not None else session.subject, session.session, float(true),
            predictions[0], first_label, first_delay, at, tuple(predictions)))
    return results


def _epochs(sessions, tmin=0.0, tmax=5.0):
    X, y = zip(*(s.epochs(tmin, tmax) for s in sessions))
    return np.concatenate(X), np.concatenate(y)


def evaluate_trials(make_detector: Callable[[], Any], sessions: Sequence,
                    fit: bool = True, chunk: int = 32,
                    score_at: float | Sequence[float] = 4.0,
                    random_state: int = 0) -> SubjectResult:
    """Pseudo-online evaluation of one subject's sessions, each held out in turn
    (:func:`~bcicore.evaluation.split.leave_one_session_out`).

    Parameters
    ----------
    make_detector : callable
        Returns a fresh, unfitted detector.
    sessions : sequence of SSVEPSession
        At least two sessions of one subject.
    fit : bool
        Fit on the other sessions (False: 3-class training-free use, no rest model).
    chunk : int
        Chunk size in samples.
    score_at : float or sequence of float
        Scoring time(s) after the cue in seconds (the first one is ``predicted``).
    random_state : int
        Seed of the trial shuffling (combined with subject and session numbers).
    """

    def held_out(train: list, test) -> list[TrialResult]:
        detector = make_detector()
        if fit:
            detector.fit(*_epochs(train))
        seed = np.random.SeedSequence([random_state, int(test.subject), int(test.session)])
        return stream_session(detector, test, chunk=chunk, score_at=score_at,
                              random_state=np.random.default_rng(seed))

    per_session = leave_one_session_out(sessions, held_out)
    result = SubjectResult(sessions[0].subject)
    for trials in per_session:
        result.trials += trials
    return result


def confusion_matrix(trials: Sequence[TrialResult], classes: Sequence[float],
                     at: float | None = None) -> np.ndarray:
    """Counts ``[true, predicted]`` over ``classes`` (rest = 0.0), the label scored at
    ``at`` seconds after the cue (one of each trial's scoring times; default the first,
    ``TrialResult.predicted``)."""
    index = {float(c): i for i, c in enumerate(classes)}
    out = np.zeros((len(classes), len(classes)), dtype=np.int64)
    for t in trials:
        predicted = t.predicted if at is None else t.predicted_at(at)
        for label, name in ((t.true, "trials (true)"), (predicted, "trials (predicted)")):
            if float(label) not in index:
                raise ValidationError("classes", f"every label of the {name}",
                                      f"{label} not in {list(classes)}")
        out[index[float(t.true)], index[float(predicted)]] += 1
    return out


def seconds_per_decision(detector, data: np.ndarray, repeat: int = 15,
                         number: int = 4) -> float:
    """Median wall time in seconds of one streamed decision of ``detector``.

    ``data (n_channels, n_samples)`` is streamed: first enough of it to fill every window
    (so each later hop decides), then one hop per ``update`` call, ``repeat`` rounds of
    ``number`` calls, wrapping around ``data``. The detector must be fitted if it needs it.
    """
    hop = int(round(float(detector.hop) * float(detector.sfreq)))
    n = data.shape[1]
    if n < 2 * hop:
        raise ValidationError("data", f"at least {2 * hop} samples (two hops)", n)
    detector.reset()
    detector.update(data)  # fills the windows (data must be longer than the longest one)
    starts = np.arange(0, n - hop + 1, hop)
    chunks = [np.ascontiguousarray(data[:, s : s + hop]) for s in starts]
    rounds, k = [], 0
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            if len(detector.update(chunks[k % len(chunks)])) != 1:
                raise ValidationError("data", "one decision per hop once the windows are "
                                      "full (longer data)", n)
            k += 1
        rounds.append((time.perf_counter() - t0) / number)
    return float(np.median(rounds))
