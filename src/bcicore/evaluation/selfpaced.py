"""Self-paced evaluation: continuous recordings, selections scored against the cues.

A self-paced (asynchronous) BCI is never told when a trial starts: the detector runs on
the whole recording and a selection policy decides, from the decisions alone, when the
user means a selection. The scoring (layouts, decision records,
:func:`~bcicore.stream.records.score_selections`) lives with the policies in
:mod:`bcicore.stream.records`; this module holds the offline protocol:

* :func:`nested_calibration` — out-of-fold decision streams of the *training* sessions,
  which is what a policy's ``fit`` chooses its parameters on;
* :func:`evaluate_session` / :func:`evaluate_self_paced` — the protocol: every held-out
  session streamed from its first sample to its last through a detector fitted on the
  other sessions and a policy fitted on their nested streams
  (:func:`session_streams` computes the streams once, :func:`score_streams` scores any
  number of policies on them);
* :func:`choose_leave_one_subject_out` — a design choice (a policy's hyperparameters)
  for each subject made on the *other* subjects' results only: the figure a new user can
  expect.

Nothing here learns from time in session: policies only see decisions, and calibration
folds interleave the trials of every class.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.stats import beta, chi2

from .._validation import check_int, check_number
from ..errors import ValidationError
from ..protocols import Decision
from ..stream.records import (
    DecisionRecord,
    SelfPacedScore,
    TrialLayout,
    check_rest_trials,
    score_selections,
)
from ..stream.selector import check_evidence_counted_once
from .split import leave_one_session_out

__all__ = ["record_decisions", "nested_calibration", "SessionResult", "SessionStreams",
           "session_streams", "score_streams", "evaluate_session", "evaluate_self_paced",
           "summarize_subject", "choose_leave_one_subject_out", "rate_interval",
           "proportion_interval"]


def record_decisions(detector, data: np.ndarray, sfreq: float, chunk: int = 32,
                     start: float = 0.0) -> DecisionRecord:
    """Stream ``data (n_channels, n_samples)`` from a reset through ``detector``.

    Parameters
    ----------
    detector : StreamDetector
        A fitted streaming detector.
    data : ndarray
        Continuous EEG in volts.
    sfreq : float
        Sampling frequency of ``data`` in Hz.
    chunk : int
        Samples per ``update`` call, as an amplifier delivers them.
    start : float
        Stream time of the first sample in seconds (added to every decision time).
    """
    if chunk < 1:
        raise ValidationError("chunk", "at least 1 sample", chunk)
    detector.reset()
    out: list[Decision] = []
    for s in range(0, data.shape[1], chunk):
        out += detector.update(data[:, s : s + chunk])
    rec = DecisionRecord.from_decisions(out, detector.classes_)
    if start:
        rec = DecisionRecord(rec.times + start, rec.scores, rec.labels, rec.confident,
                             rec.classes)
    return rec


# ---------------------------------------------------------------------------------------
# nested calibration streams

def _stratified_folds(y: np.ndarray, n_folds: int) -> np.ndarray:
    """Fold of each trial: the trials of each class dealt round-robin in recorded order,
    so every fold holds every class and spans the whole session."""
    folds = np.empty(y.size, dtype=np.int64)
    for c in np.unique(y):
        idx = np.flatnonzero(y == c)
        folds[idx] = np.arange(idx.size) % n_folds
    return folds


def _trial_spans(session, data: np.ndarray, layout: TrialLayout) -> np.ndarray:
    """``[cue, end)`` of every trial in samples: up to the next cue (the user keeps the
    attention of the trial until then), the last one as long as the median period."""
    sf = float(session.sfreq)
    onsets = np.asarray(session.onsets, dtype=np.int64)
    n = data.shape[1]
    period = int(np.median(np.diff(onsets))) if onsets.size > 1 else int(layout.duration * sf)
    ends = np.append(onsets[1:], min(n, onsets[-1] + max(period, int(layout.duration * sf))))
    return np.stack([onsets, ends], axis=1)


def _warmup_seconds(detector) -> float:
    # the window of the detector plus a second for its causal filters to settle
    window = getattr(detector, "window", None)
    return float(window) + 1.0 if isinstance(window, int | float) else 5.0


def nested_calibration(make_detector: Callable[[], Any], sessions: Sequence,
                       n_folds: int = 8, chunk: int = 32, tmin: float = 0.0,
                       tmax: float = 5.0) -> list[tuple[DecisionRecord, TrialLayout]]:
    """Out-of-fold decision streams of training sessions, for a policy's ``fit``.

    The trials of ``sessions`` are split into ``n_folds`` folds (each class dealt
    round-robin); a detector is fitted on the epochs ``[cue + tmin, cue + tmax)`` of every
    fold but one, and streams the continuous recording of that fold's trials, each from
    a warm-up (its window + 1 s) before the cue to the next cue. Joined in time, every
    decision of the result comes from a detector that never saw that trial.

    Returns
    -------
    list of (DecisionRecord, TrialLayout)
        One per session, both in the session's stream time; decisions before the first
        cue are absent.
    """
    if isinstance(n_folds, bool) or not isinstance(n_folds, int) or n_folds < 2:
        raise ValidationError("n_folds", "an integer >= 2", n_folds)
    layouts = [TrialLayout.from_session(s, duration=tmax - tmin) for s in sessions]
    epochs = [s.epochs(tmin, tmax) for s in sessions]
    X = np.concatenate([e[0] for e in epochs])
    y = np.concatenate([e[1] for e in epochs])
    per_class = np.unique(y, return_counts=True)[1]
    if per_class.min() < n_folds:
        raise ValidationError("n_folds", f"at most {per_class.min()} (the fewest trials of "
                              "a class) for every fold to hold every class", n_folds)
    folds = _stratified_folds(y, n_folds)
    session_of = np.concatenate([np.full(len(e[1]), k) for k, e in enumerate(epochs)])
    trial_of = np.concatenate([np.arange(len(e[1])) for e in epochs])
    data = [s.data for s in sessions]  # read each recording once
    spans = [_trial_spans(s, d, lay) for s, d, lay in zip(sessions, data, layouts)]
    pieces: list[list[DecisionRecord]] = [[] for _ in sessions]
    for f in range(n_folds):
        detector = make_detector().fit(X[folds != f], y[folds != f])
        warm = _warmup_seconds(detector)
        for k in np.flatnonzero(folds == f):
            j = session_of[k]
            sf = float(sessions[j].sfreq)
            cue, end = spans[j][trial_of[k]]
            start = max(0, cue - int(round(warm * sf)))
            rec = record_decisions(detector, data[j][:, start:end], sf, chunk,
                                   start=start / sf)
            keep = rec.times >= cue / sf
            pieces[session_of[k]].append(DecisionRecord(
                rec.times[keep], rec.scores[keep], rec.labels[keep], rec.confident[keep],
                rec.classes))
    return [(DecisionRecord.concatenate(p), layout) for p, layout in zip(pieces, layouts)]


# ---------------------------------------------------------------------------------------
# the protocol

@dataclass
class SessionResult:
    """One held-out session: its score at fit's operating point and along the curve."""

    subject: int
    session: int
    score: SelfPacedScore
    operating_point: dict
    curve: list[tuple[Any, SelfPacedScore]] = field(default_factory=list)
    calibration: dict = field(default_factory=dict)


def _grace(policy) -> float:
    return min(float(policy.refractory), 1.0)


@dataclass
class SessionStreams:
    """The decision streams of one held-out session, computed once for every policy.

    Attributes
    ----------
    subject, session : int
    calibration : list of (DecisionRecord, TrialLayout)
        :func:`nested_calibration` streams of the training sessions.
    record : DecisionRecord
        The whole held-out session through the detector fitted on every training epoch.
    layout : TrialLayout
        The held-out session's trials (used for scoring only).
    accumulates_evidence : bool
        The detector's scores already hold the evidence of earlier hops: a policy that
        sums them (``evidence``) is refused by :func:`score_streams`.
    """

    subject: int
    session: int
    calibration: list
    record: DecisionRecord
    layout: TrialLayout
    accumulates_evidence: bool = False


def session_streams(make_detector: Callable[[], Any], train: Sequence, test,
                    n_folds: int = 8, chunk: int = 32,
                    subject: int | None = None) -> SessionStreams:
    """Steps 1-3 of :func:`evaluate_session`: the calibration streams of ``train`` and the
    decisions of a detector fitted on every 5 s epoch of ``train`` over all of ``test``."""
    layout = TrialLayout.from_session(test)
    check_rest_trials(layout, f"subject{int(test.subject):02d} session {test.session}")
    for s in train:
        check_rest_trials(TrialLayout.from_session(s),
                          f"subject{int(s.subject):02d} session {s.session}")
    calibration = nested_calibration(make_detector, train, n_folds, chunk)
    X, y = zip(*(s.epochs(0.0, 5.0) for s in train))
    detector = make_detector().fit(np.concatenate(X), np.concatenate(y))
    record = record_decisions(detector, test.data, test.sfreq, chunk)
    return SessionStreams(int(test.subject if subject is None else subject),
                          int(test.session), calibration, record, layout,
                          bool(getattr(detector, "accumulates_evidence", False)))


def _known_rest(streams: SessionStreams, n_trials: int):
    """The decisions of the first ``n_trials`` rest trials of the held-out session (its
    calibration part) and the layout without them (they are not scored)."""
    lay = streams.layout
    first = np.flatnonzero(lay.is_rest)[:n_trials]
    if first.size < n_trials or first.size == int(lay.is_rest.sum()):
        raise ValidationError("adapt_rest_trials", f"fewer than the {int(lay.is_rest.sum())} "
                              "rest trials of the held-out session (some must stay scored)",
                              n_trials)
    mask = np.zeros(len(streams.record), dtype=bool)
    for cue in lay.cues[first]:
        mask |= (streams.record.times >= cue) & (streams.record.times <= cue + lay.duration)
    r = streams.record
    known = DecisionRecord(r.times[mask], r.scores[mask], r.labels[mask], r.confident[mask],
                           r.classes)
    keep = np.ones(lay.cues.size, dtype=bool)
    keep[first] = False
    return known, TrialLayout(lay.cues[keep], lay.labels[keep], lay.duration, lay.rest_label)


def score_streams(streams: SessionStreams, make_policy: Callable[[], Any], curve=None,
                  adapt_rest_trials: int = 0) -> SessionResult:
    """Fit a fresh policy on ``streams.calibration``, run it over the held-out record and
    score it (step 4 of :func:`evaluate_session`).

    Parameters
    ----------
    adapt_rest_trials : int
        With ``k > 0``, the first ``k`` rest trials of the held-out session are its
        calibration part: their decisions go to the policy's ``adapt_rest`` (the rest
        model adapted to the new session) and they are left out of the score.
    """
    check_int(adapt_rest_trials, "adapt_rest_trials", 0)
    policy = make_policy()
    check_evidence_counted_once(streams, policy)
    policy.fit(*zip(*streams.calibration))
    layout = streams.layout
    if adapt_rest_trials:
        if not hasattr(policy, "adapt_rest"):
            raise ValidationError("adapt_rest_trials", "0 for a policy without adapt_rest",
                                  adapt_rest_trials)
        known, layout = _known_rest(streams, adapt_rest_trials)
        policy.adapt_rest(known)
    grace = _grace(policy)
    times, labels = policy.run(streams.record)
    result = SessionResult(streams.subject, streams.session,
                           score_selections(times, labels, layout, grace),
                           policy.operating_point(), calibration=dict(policy.calibration_))
    for value in curve or ():
        t, lab = policy.run(streams.record, **{policy.curve_parameter: value})
        result.curve.append((value, score_selections(t, lab, layout, grace)))
    return result


def evaluate_session(make_detector: Callable[[], Any], make_policy, train: Sequence, test,
                     n_folds: int = 8, chunk: int = 32, curve=None,
                     subject: int | None = None):
    """Fit on ``train`` sessions, stream ``test`` from its first sample to its last.

    1. each policy is fitted on the :func:`nested_calibration` streams of ``train``;
    2. a fresh detector is fitted on every 5 s epoch of ``train``;
    3. the whole ``test`` recording is streamed through detector and policy in chunks of
       ``chunk`` samples; selections are scored by :func:`score_selections` with grace =
       the policy's refractory time (at most 1 s);
    4. with ``curve``, the test stream is also run at each value of the policy's
       ``curve_parameter`` (the trade-off curve; fit's other choices kept).

    Parameters
    ----------
    make_detector : callable
        Returns a fresh, unfitted detector.
    make_policy : callable or mapping of name -> callable
        Returns a fresh selection policy; with a mapping, every policy is evaluated on the
        same detector streams and a dict of results is returned.
    train, test : SSVEPSession
        Training sessions and the held-out session.
    curve : sequence, or mapping of name -> sequence, optional
        Values of each policy's ``curve_parameter``.

    Returns
    -------
    SessionResult, or dict of name -> SessionResult
    """
    single = not isinstance(make_policy, Mapping)
    makers = {"policy": make_policy} if single else dict(make_policy)
    curves = {"policy": curve} if single else dict(curve or {})
    for make in makers.values():  # before the streams are computed, not after
        check_evidence_counted_once(make_detector(), make())
    streams = session_streams(make_detector, train, test, n_folds, chunk, subject)
    out = {name: score_streams(streams, make, curves.get(name))
           for name, make in makers.items()}
    return out["policy"] if single else out


def evaluate_self_paced(make_detector: Callable[[], Any], make_policy, sessions: Sequence,
                        **kwargs):
    """:func:`evaluate_session` for every session of one subject, trained on the others
    (:func:`~bcicore.evaluation.split.leave_one_session_out`).

    Returns a list of :class:`SessionResult` (a dict of such lists when ``make_policy``
    is a mapping of names to factories).
    """
    per_session = leave_one_session_out(
        sessions, lambda train, test: evaluate_session(make_detector, make_policy, train,
                                                       test, **kwargs))
    if not isinstance(make_policy, Mapping):
        return per_session
    return {name: [r[name] for r in per_session] for name in make_policy}


def rate_interval(n_events: int, seconds: float, level: float = 0.95) -> list[float]:
    """Exact two-sided (Garwood 1936) confidence interval of a Poisson rate, per minute."""
    n = check_int(n_events, "n_events", 0)
    t = check_number(seconds, "seconds", 0.0, low_open=True) / 60.0
    a = 1.0 - check_number(level, "level", 0.0, 1.0, low_open=True, high_open=True)
    lo = 0.0 if n == 0 else 0.5 * chi2.ppf(a / 2, 2 * n) / t
    return [float(lo), float(0.5 * chi2.ppf(1 - a / 2, 2 * n + 2) / t)]


def proportion_interval(k: int, n: int, level: float = 0.95) -> list[float]:
    """Exact two-sided (Clopper-Pearson 1934) confidence interval of a proportion."""
    n = check_int(n, "n", 1)
    k = check_int(k, "k", 0, n)
    a = 1.0 - check_number(level, "level", 0.0, 1.0, low_open=True, high_open=True)
    lo = 0.0 if k == 0 else float(beta.ppf(a / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(1 - a / 2, k + 1, n - k))
    return [lo, hi]


def summarize_subject(results: Sequence[SessionResult]) -> dict:
    """One subject's held-out sessions pooled: every trial counted once.

    Returns
    -------
    dict
        :meth:`SelfPacedScore.as_dict` of the pooled score, its exact 95 % intervals
        (``target_success_ci95``: Clopper-Pearson over the target trials;
        ``false_per_min_ci95``: Garwood over the rest seconds), ``operating_points``
        and ``calibration`` (one per held-out session) and, when curves were run,
        ``curve`` (``{"values", "target_success", "false_per_min"}`` pooled per value).
    """
    total = SelfPacedScore()
    for r in results:
        total = total + r.score
    out = total.as_dict()
    if total.n_target:
        out["target_success_ci95"] = proportion_interval(total.n_correct, total.n_target)
    if total.rest_seconds:
        out["false_per_min_ci95"] = rate_interval(total.n_false, total.rest_seconds)
    out["operating_points"] = [{"session": int(r.session), **r.operating_point}
                               for r in results]
    out["calibration"] = [{"session": r.session, **r.calibration} for r in results]
    if results and results[0].curve:
        values = [v for v, _ in results[0].curve]
        pooled = []
        for i in range(len(values)):
            c = SelfPacedScore()
            for r in results:
                c = c + r.curve[i][1]
            pooled.append(c)
        out["curve"] = {"values": [float(v) for v in values],
                        "target_success": [float(c.target_success) for c in pooled],
                        "false_per_min": [float(c.false_per_min) for c in pooled],
                        "median_latency_s": [float(c.median_latency) for c in pooled]}
    return out


def choose_leave_one_subject_out(summaries: Mapping[Any, Mapping[Any, dict]],
                                 max_false_per_min: float = 1.0,
                                 max_subject_false_per_min: float = 2.0,
                                 within_se: float = 1.0,
                                 conservative: Callable[[Any], Any] | None = None) -> dict:
    """For each subject, the candidate design chosen on the other subjects only.

    Among the candidates whose results on the other subjects average at most
    ``max_false_per_min`` false selections per minute of rest with none above
    ``max_subject_false_per_min``, the most conservative of those whose target success
    cannot be told from the best one's: the "one-standard-error rule" (Hastie,
    Tibshirani & Friedman, *The Elements of Statistical Learning*, 2nd ed., 2009,
    section 7.10: the most regularised model within one standard error of the best),
    with the standard error of the *paired* differences, since every candidate is
    measured on the same subjects. With :math:`d_s = p^*_s - p_s` the best candidate's
    minus this candidate's target success on other subject :math:`s` (:math:`n` of
    them), a candidate is as good as the best when

    .. math:: \\bar d \\le k \\, \\mathrm{sd}(d) / \\sqrt{n},

    and of those the most conservative by the a-priori order ``conservative`` (a
    design that selects less readily: a higher threshold, a wider rest margin), then the
    one with the fewest false selections per minute (mean, then worst subject), then the
    highest success, then candidate order, is chosen. The a-priori order decides before
    the measured false rates do because those are counts of a few selections (80 s of
    rest per subject: one selection is 0.75 / min): a tie broken by them is broken by
    noise. With ``within_se=0`` only candidates as good as the best one are considered.
    When no candidate qualifies, the one with the lowest worst-subject, then mean,
    false rate.

    Parameters
    ----------
    summaries : mapping of candidate -> (mapping of subject -> dict)
        :func:`summarize_subject` of every subject under every candidate (the same
        subjects for each candidate, at least two).
    max_false_per_min, max_subject_false_per_min : float
        The targets the choice must meet on the other subjects.
    within_se : float
        :math:`k`: standard errors of the paired success difference within which a
        more conservative candidate is preferred to the best one (>= 0).
    conservative : callable, optional
        ``conservative(candidate)`` -> a sortable value, larger for a design that selects
        less readily; default: no a-priori order (the measured false rate decides).

    Returns
    -------
    dict
        subject -> the chosen candidate.
    """
    check_number(max_false_per_min, "max_false_per_min", 0.0, low_open=True)
    check_number(max_subject_false_per_min, "max_subject_false_per_min", 0.0, low_open=True)
    check_number(within_se, "within_se", 0.0)
    if not isinstance(summaries, Mapping) or not summaries:
        raise ValidationError("summaries", "a non-empty mapping of candidate -> results "
                              "per subject", summaries)
    candidates = list(summaries)
    subjects = list(summaries[candidates[0]])
    for c in candidates:
        if not isinstance(summaries[c], Mapping) or list(summaries[c]) != subjects:
            raise ValidationError("summaries", f"results of the subjects {subjects} for "
                                  "every candidate", f"{c!r}: {list(summaries[c])}"
                                  if isinstance(summaries[c], Mapping) else summaries[c])
    if len(subjects) < 2:
        raise ValidationError("summaries", "results of at least two subjects", subjects)
    chosen = {}
    for left_out in subjects:
        others = [s for s in subjects if s != left_out]
        success = {c: np.array([summaries[c][s]["target_success"] for s in others],
                               dtype=np.float64) for c in candidates}
        false = {c: np.array([summaries[c][s]["false_per_min"] for s in others],
                             dtype=np.float64) for c in candidates}
        ok = [c for c in candidates if false[c].mean() <= max_false_per_min
              and false[c].max() <= max_subject_false_per_min]
        if not ok:
            chosen[left_out] = min(candidates, key=lambda c: (
                false[c].max(), false[c].mean(), candidates.index(c)))
            continue
        best = max(ok, key=lambda c: (success[c].mean(), -false[c].mean(),
                                      -candidates.index(c)))
        near = []
        for c in ok:
            d = success[best] - success[c]
            se = float(d.std(ddof=1)) / np.sqrt(d.size) if d.size > 1 else 0.0
            if d.mean() <= within_se * se + 1e-12:
                near.append(c)
        prior = (lambda c: 0) if conservative is None else conservative
        chosen[left_out] = max(near, key=lambda c: (
            prior(c), -false[c].mean(), -false[c].max(), success[c].mean(),
            -candidates.index(c)))
    return chosen
