"""Conformance suites: check that a plugin keeps the promises of :mod:`bcicore.protocols`.

As scikit-learn's ``check_estimator``, each ``check_*`` function runs one plugin through
every promise its protocol makes and raises :class:`AssertionError` naming the first
promise it breaks (``"promise 'reset semantics' broken by WelchSSVEP: ..."``). A
third-party plugin author runs them in their own tests::

    from bcicore.testing import check_stream_detector
    check_stream_detector(MyDetector(sfreq=256.0, freqs=(13., 17., 21.)), X, y)

bcicore's own suite (``tests/test_contract.py``) runs them over every registered plugin.
This module needs neither pytest nor ``bcicore_robot``.
"""

from __future__ import annotations

import contextlib
import copy
import json
import math
from collections.abc import Callable, Hashable, Iterator, Sequence
from typing import Any

import numpy as np

from .errors import BcicoreError, NotFittedError
from .protocols import (
    SCORES_KINDS,
    Decision,
    Persistent,
    Plant,
    ReconnectingSource,
    Regressor,
    SelectionPolicy,
    Source,
    StreamDetector,
    StreamEvent,
    TrajectoryModel,
)

__all__ = ["check_stream_detector", "check_selection_policy", "check_source", "check_plant",
           "check_regressor", "check_trajectory_model", "check_round_trip"]

#: Chunk lengths (samples, cycled) the same stream is cut into: every cut must decide
#: the same as the first.
CHUNKINGS: tuple[tuple[int, ...], ...] = ((32,), (7, 61, 1, 250), (1_000_000,))


class _Checker:
    """Names the object and the promise in every failure."""

    def __init__(self, obj: Any):
        self.name = type(obj).__name__

    def fail(self, promise: str, detail: str) -> AssertionError:
        return AssertionError(f"promise {promise!r} broken by {self.name}: {detail}")

    def expect(self, ok: bool, promise: str, detail: str) -> None:
        if not ok:
            raise self.fail(promise, detail)

    @contextlib.contextmanager
    def keeping(self, promise: str) -> Iterator[None]:
        """Any unexpected exception inside is reported as the promise broken."""
        try:
            yield
        except AssertionError:
            raise
        except Exception as exc:
            raise self.fail(promise, f"raised {type(exc).__name__}: {exc}") from exc

    def raises_clear_error(self, promise: str, call: Callable[[], Any],
                           kind: type[BaseException] = BcicoreError) -> None:
        """``call`` must raise ``kind`` (a bcicore error), never a raw one or nothing."""
        try:
            call()
        except kind:
            return
        except Exception as exc:
            raise self.fail(promise, f"raised {type(exc).__name__}: {exc} (expected "
                            f"{kind.__name__} from bcicore.errors)") from exc
        raise self.fail(promise, f"accepted the bad input (expected {kind.__name__})")


def _fresh(obj: Any) -> Any:
    """An unfitted copy (scikit-learn ``clone``) or, for objects without parameters, a
    deep copy of the object as it is."""
    if hasattr(obj, "get_params"):
        from sklearn.base import clone

        return clone(obj)
    return copy.deepcopy(obj)


def _same_arrays(a, b, rtol=1e-7, atol=1e-9) -> bool:
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    return a.shape == b.shape and bool(np.allclose(a, b, rtol=rtol, atol=atol, equal_nan=True))


def _index_of(classes: Sequence[Any], label: Hashable) -> int | None:
    for i, c in enumerate(classes):
        if (c is None and label is None) or (c is not None and label is not None
                                             and c == label):
            return i
    return None


# ---------------------------------------------------------------------------------------
# stream detectors

def _feed(det: Any, stream: np.ndarray, events: Sequence[StreamEvent],
          cuts: Sequence[int]) -> list[Decision]:
    """``stream`` in chunks of the lengths ``cuts`` (cycled), each chunk with the events
    whose sample it holds (markers arrive with their samples)."""
    out: list[Decision] = []
    pending = sorted(events, key=lambda e: e[0])
    pos, k, n = 0, 0, stream.shape[1]
    while pos < n:
        stop = min(n, pos + int(cuts[k % len(cuts)]))
        now = [StreamEvent(int(s), c) for s, c in pending if pos <= s < stop]
        out += det.update(stream[:, pos:stop], now)
        pos, k = stop, k + 1
    return out


def _same_decisions(a: list[Decision], b: list[Decision]) -> str | None:
    if len(a) != len(b):
        return f"{len(a)} vs {len(b)} decisions"
    for i, (x, y) in enumerate(zip(a, b)):
        if x.label != y.label or x.confident != y.confident or abs(x.time - y.time) > 1e-9:
            return f"decision {i}: {x} vs {y}"
        if not _same_arrays(x.scores, y.scores, rtol=1e-6, atol=1e-9):
            return f"decision {i} scores {np.asarray(x.scores)} vs {np.asarray(y.scores)}"
    return None


def check_stream_detector(detector: Any, X: np.ndarray | None = None,
                          y: np.ndarray | None = None, stream: np.ndarray | None = None,
                          events: Sequence[StreamEvent] = (),
                          chunkings: Sequence[Sequence[int]] = CHUNKINGS) -> None:
    """Check the :class:`~bcicore.protocols.StreamDetector` promises.

    Parameters
    ----------
    detector : StreamDetector
        Fitted, or fittable with ``fit(X, y)`` (it is fitted on a copy when it has
        ``fit`` and ``X`` is given).
    X, y : ndarray, optional
        Calibration epochs ``(n_trials, n_channels, n_times)`` and their labels.
    stream : ndarray, optional
        Continuous EEG ``(n_channels, n_samples)`` to decide on; default: the epochs of
        ``X`` one after the other.
    events : sequence of StreamEvent
        Markers of ``stream`` (sample counted from its first sample), e.g. P300 flashes.
    chunkings : sequence of sequence of int
        Cuts of the stream that must all decide alike (default :data:`CHUNKINGS`); a
        detector documenting a longest chunk (P300: shorter than the pause between
        selections) is checked with cuts below it.

    Raises
    ------
    AssertionError
        Naming the broken promise: protocol members, ``classes_`` and labels, scores
        meaning, rest, decision times, chunk-size invariance, reset semantics,
        deterministic calibration, bad input errors, not-fitted error.
    """
    c = _Checker(detector)
    if stream is None:
        c.expect(X is not None, "test data", "give X (epochs) or stream")
        stream = np.concatenate(list(np.asarray(X, dtype=np.float64)), axis=1)
    stream = np.asarray(stream, dtype=np.float64)
    fittable = X is not None and y is not None and hasattr(detector, "fit")

    def fitted() -> Any:
        det = _fresh(detector) if fittable else copy.deepcopy(detector)
        with c.keeping("fit(X, y) on calibration data"):
            if fittable:
                det.fit(X, y)
            det.reset()
        return det

    det = fitted()
    c.expect(isinstance(det, StreamDetector), "protocol members",
             "needs sfreq, classes_, update(chunk, events) and reset()")
    with c.keeping("classes_ and labels"):
        classes = list(det.classes_)
    c.expect(len(classes) >= 1, "classes_ and labels", "classes_ is empty")
    c.expect(all(isinstance(k, Hashable) for k in classes), "classes_ and labels",
             f"unhashable classes {classes}")
    c.expect(len({repr(k) for k in classes}) == len(classes), "classes_ and labels",
             f"repeated classes {classes}")
    kind = getattr(det, "scores_kind", "score")
    c.expect(kind in SCORES_KINDS, "scores meaning",
             f"scores_kind {kind!r} not one of {SCORES_KINDS}")
    with c.keeping("update(chunk, events) returns decisions"):
        first = _feed(det, stream, events, chunkings[0])
    c.expect(isinstance(first, list) and all(isinstance(d, Decision) for d in first),
             "update(chunk, events) returns decisions", "update must return a list of Decision")
    c.expect(len(first) > 0, "test data", "the stream gave no decision; give a longer one")
    sfreq = float(det.sfreq)
    last_time = -math.inf
    for d in first:
        c.expect(d.label is None or _index_of(classes, d.label) is not None,
                 "classes_ and labels", f"label {d.label!r} is not one of classes_ {classes}")
        scores = np.asarray(d.scores, dtype=np.float64)
        c.expect(scores.shape == (len(classes),), "scores meaning",
                 f"scores of shape {scores.shape}, expected one per class ({len(classes)})")
        c.expect(isinstance(d.confident, bool | np.bool_), "decision fields",
                 f"confident {d.confident!r} is not a bool")
        n = d.time * sfreq
        c.expect(abs(n - round(n)) < 1e-6 and 0 <= round(n) < stream.shape[1]
                 and d.time >= last_time, "decision times",
                 f"time {d.time} is not sample n/sfreq of the samples fed, in order")
        last_time = d.time
        if not np.isfinite(scores).all():
            c.expect(d.label is None and not d.confident and bool(np.isnan(scores).all()),
                     "rest",
                     f"a decision with non-finite scores must be label None, not confident "
                     f"and all-NaN scores: {d}")
            continue
        if kind == "probability":
            c.expect(bool((scores >= -1e-12).all()) and abs(scores.sum() - 1) < 1e-6,
                     "scores meaning", f"scores_kind 'probability' but scores {scores}")
        top = classes[int(np.argmax(scores))]
        c.expect(d.label == top or (d.label is None and None not in classes)
                 or (d.label is None and top is None), "scores meaning",
                 f"label {d.label!r} is not the top-scoring class {top!r} (larger = "
                 f"likelier), nor None for no command")
    for cuts in chunkings[1:]:
        other = fitted()
        with c.keeping("chunk-size invariance"):
            diff = _same_decisions(first, _feed(other, stream, events, cuts))
        c.expect(diff is None, "chunk-size invariance",
                 f"the same samples cut into chunks of {cuts} decide differently: {diff}")
    with c.keeping("reset semantics"):
        det.reset()
        diff = _same_decisions(first, _feed(det, stream, events, chunkings[-1]))
    c.expect(diff is None, "reset semantics",
             f"after reset() the same stream decides differently: {diff}")
    if fittable:
        again = fitted()
        with c.keeping("deterministic calibration"):
            diff = _same_decisions(first, _feed(again, stream, events, chunkings[0]))
        c.expect(diff is None, "deterministic calibration",
                 f"two fits on the same data decide differently: {diff}")
    held = stream[:, : min(stream.shape[1], 64)].copy()
    probe = fitted()
    with c.keeping("input left unchanged"):
        probe.update(held, [])
    c.expect(np.array_equal(held, stream[:, : held.shape[1]]), "input left unchanged",
             "update modified the caller's chunk")
    _check_detector_bad_input(c, fitted, stream)
    if fittable and getattr(detector, "requires_fit", False):
        c.raises_clear_error("not fitted error",
                             lambda: _fresh(detector).update(stream[:, :32], []),
                             NotFittedError)
        c.raises_clear_error("bad input errors", lambda: _fresh(detector).fit(
            X, np.asarray(y)[: max(1, np.asarray(y).shape[0] - 1)]))


def _check_detector_bad_input(c: _Checker, fitted: Callable[[], Any],
                              stream: np.ndarray) -> None:
    n_ch = stream.shape[0]
    c.raises_clear_error("bad input errors", lambda: fitted().update(np.zeros((n_ch, 4, 2))))
    c.raises_clear_error("bad input errors",
                         lambda: fitted().update(np.zeros((n_ch, 0))))

    def other_channels():
        det = fitted()
        det.update(stream[:, :16], [])
        det.update(np.zeros((n_ch + 1, 16)), [])

    c.raises_clear_error("bad input errors", other_channels)
    det = fitted()
    if getattr(det, "on_bad", None) == "raise":
        bad = stream[:, :32].copy()
        bad[0, 5] = np.nan
        c.raises_clear_error("bad input errors", lambda: fitted().update(bad, []))


# ---------------------------------------------------------------------------------------
# selection policies

def _relabel(decisions: Sequence[Decision], mapping: dict) -> list[Decision]:
    return [Decision(None if d.label is None else mapping[d.label], d.scores, d.time,
                     d.confident) for d in decisions]


def check_selection_policy(policy: Any, decisions: Sequence[Decision],
                           classes: Sequence[Any], records: Sequence[Any] | None = None,
                           layouts: Sequence[Any] | None = None) -> None:
    """Check the :class:`~bcicore.protocols.SelectionPolicy` promises.

    Parameters
    ----------
    policy : SelectionPolicy
        Fitted on ``records``/``layouts`` (on a copy) when given.
    decisions : sequence of Decision
        A detector's decision stream over which the policy selects at least once.
    classes : sequence
        That detector's ``classes_`` (``None`` = its rest class).
    records, layouts : optional
        Calibration streams for ``fit``.

    Raises
    ------
    AssertionError
        Naming the broken promise: choices among ``classes_`` (never rest), choice fields,
        grouping invariance, reset semantics, keyed on the class index (not on the label's
        value), rest is silent, bad input errors, not-fitted error.
    """
    c = _Checker(policy)
    c.expect(isinstance(policy, SelectionPolicy), "protocol members",
             "needs update(decisions), reset() and void()")
    classes = list(classes)
    fittable = records is not None and layouts is not None

    def ready() -> Any:
        p = _fresh(policy)
        with c.keeping("fit(records, layouts)"):
            if fittable:
                p.fit(records, layouts)
        return p

    p = ready()
    with c.keeping("update(decisions) returns choices"):
        first = p.update(list(decisions))
    c.expect(len(first) > 0, "test data", "no selection over the decisions given")
    for ch in first:
        c.expect(_index_of(classes, ch.label) is not None and ch.label is not None,
                 "choices among classes_", f"chose {ch.label!r}, not a class of {classes} "
                 f"other than rest")
        c.expect(any(ch.decision is d for d in decisions) and ch.time == ch.decision.time,
                 "choice fields", "a choice must carry the decision that completed it and "
                 "its time")

    def key(chs):
        return [(ch.label, ch.time) for ch in chs]

    with c.keeping("grouping invariance"):
        one_by_one = ready()
        split = [ch for d in decisions for ch in one_by_one.update([d])]
    c.expect(key(split) == key(first), "grouping invariance",
             "decisions fed one at a time select differently than all at once")
    with c.keeping("reset semantics"):
        p.reset()
        again = p.update(list(decisions))
    c.expect(key(again) == key(first), "reset semantics",
             "after reset() the same decisions select differently")
    mapping = {k: f"class-{i}" for i, k in enumerate(classes) if k is not None}
    named = [None if k is None else mapping[k] for k in classes]
    with c.keeping("keyed on the class index"):
        q = ready()
        if hasattr(q, "classes_"):  # what fit learned, renamed alike
            q.classes_ = np.asarray(named, dtype=object)
        chosen = q.update(_relabel(decisions, mapping))
    where = [(_index_of(classes, ch.label) if _index_of(named, ch.label) is None
              else _index_of(named, ch.label), ch.time) for ch in chosen]
    c.expect(where == [(_index_of(classes, ch.label), ch.time) for ch in first],
             "keyed on the class index", "renaming the classes (strings instead of "
             "numbers) changed the selections")
    rest = _rest_stream(decisions, classes)
    with c.keeping("rest is silent"):
        silent = ready().update(rest)
    c.expect(not silent, "rest is silent",
             f"{len(silent)} selections from decisions that all say rest")
    c.raises_clear_error("bad input errors", lambda: ready().update([(13.0, 0.5)]))
    if hasattr(ready(), "classes_"):  # a policy that learned the classes checks scores
        c.raises_clear_error("bad input errors", lambda: ready().update(
            [Decision(first[0].label, np.ones(len(classes) + 1) / (len(classes) + 1),
                      first[0].time, True)]))
    if getattr(policy, "requires_fit", False):
        c.raises_clear_error("not fitted error",
                             lambda: _fresh(policy).update(list(decisions)), NotFittedError)


def _rest_stream(decisions: Sequence[Decision], classes: list) -> list[Decision]:
    """The same times with every decision saying rest (label None, not confident, the
    rest class's score 1 when the detector has one, flat scores otherwise)."""
    n = len(classes)
    rest = _index_of(classes, None)
    scores = np.full(n, 1.0 / n) if rest is None else np.eye(n)[rest]
    return [Decision(None, scores.copy(), d.time, rest is not None) for d in decisions]


# ---------------------------------------------------------------------------------------
# sources

def check_source(make_source: Callable[[], Any], n_reads: int = 20) -> None:
    """Check the :class:`~bcicore.protocols.Source` promises.

    Parameters
    ----------
    make_source : callable
        Returns a new, connected source each call.
    n_reads : int
        Reads to make.

    Raises
    ------
    AssertionError
        Naming the broken promise: protocol members, chunk shape and dtype, time stamps,
        close idempotent, reconnect answer.
    """
    src = make_source()
    c = _Checker(src)
    c.expect(isinstance(src, Source), "protocol members",
             "needs sfreq, ch_names, read(timeout) and close()")
    c.expect(float(src.sfreq) > 0, "protocol members", f"sfreq {src.sfreq!r}")
    n_ch = len(src.ch_names)
    c.expect(n_ch >= 1 and all(isinstance(n, str) for n in src.ch_names), "protocol members",
             f"ch_names {src.ch_names!r}")
    last, total = -math.inf, 0
    for _ in range(n_reads):
        with c.keeping("read returns (chunk, timestamps)"):
            chunk, stamps = src.read(timeout=0.5)
        chunk, stamps = np.asarray(chunk), np.asarray(stamps)
        c.expect(chunk.ndim == 2 and chunk.shape[0] == n_ch
                 and stamps.shape == (chunk.shape[1],), "chunk shape",
                 f"chunk {chunk.shape} and stamps {stamps.shape} for {n_ch} channels")
        c.expect(np.issubdtype(chunk.dtype, np.number), "chunk shape",
                 f"dtype {chunk.dtype}")
        if stamps.size:
            c.expect(bool(np.all(np.diff(stamps) > 0)) and stamps[0] > last, "time stamps",
                     "time stamps must increase strictly, within and across reads")
            last = float(stamps[-1])
        total += stamps.size
    c.expect(total > 0, "test data", "the source gave no sample")
    if isinstance(src, ReconnectingSource):
        with c.keeping("reconnect answer"):
            ok = src.reconnect(timeout=0.5)
        c.expect(isinstance(ok, bool), "reconnect answer", f"reconnect returned {ok!r}")
    with c.keeping("close idempotent"):
        src.close()
        src.close()


# ---------------------------------------------------------------------------------------
# plants

def _plant_state(plant: Any) -> list:
    state: list[Any] = [float(plant.time)]
    for name in ("position", "heading", "q", "joint_positions"):
        value = getattr(plant, name, None)
        if value is not None and not callable(value):
            state.append(np.asarray(value, dtype=np.float64).copy())
    return state


def _same_state(a: list, b: list) -> bool:
    return len(a) == len(b) and all(_same_arrays(x, y, rtol=0, atol=1e-9)
                                    for x, y in zip(a, b))


def check_plant(make_plant: Callable[[], Any], commands: Sequence[str] | None = None,
                seconds: float = 2.0) -> None:
    """Check the :class:`~bcicore.protocols.Plant` promises.

    Parameters
    ----------
    make_plant : callable
        Returns a new plant each call (same parameters, same seed).
    commands : sequence of str, optional
        Commands the plant understands (default: its ``commands`` attribute).
    seconds : float
        Plant time to simulate per command.

    Raises
    ------
    AssertionError
        Naming the broken promise: protocol members, time starts at 0, time advances by
        dt, step-size invariance, determinism, unknown command error, bad input errors.
    """
    plant = make_plant()
    c = _Checker(plant)
    c.expect(isinstance(plant, Plant), "protocol members", "needs time, apply(), step()")
    commands = list(commands if commands is not None else getattr(plant, "commands", ()))
    c.expect(len(commands) > 0, "test data", "give the commands the plant understands")
    c.expect(abs(float(plant.time)) < 1e-12, "time starts at 0", f"time {plant.time}")

    def drive(p: Any, steps: Sequence[float]) -> list:
        for command in commands:
            p.apply(command)
            for dt in steps:
                p.step(dt)
        return _plant_state(p)

    with c.keeping("commands are carried out"):
        whole = drive(plant, [seconds])
    c.expect(abs(float(plant.time) - seconds * len(commands)) < 1e-9, "time advances by dt",
             f"time {plant.time} after {len(commands)} x step({seconds})")
    with c.keeping("step-size invariance"):
        pieces = drive(make_plant(), [seconds / 8] * 8)
    c.expect(_same_state(whole, pieces), "step-size invariance",
             "step(T) and 8 x step(T/8) end in different states")
    with c.keeping("determinism"):
        again = drive(make_plant(), [seconds])
    c.expect(_same_state(whole, again), "determinism",
             "the same commands from a new plant end in another state")
    c.raises_clear_error("unknown command error",
                         lambda: make_plant().apply("no-such-command-xyz"))
    c.raises_clear_error("bad input errors", lambda: make_plant().step(-1.0))
    c.raises_clear_error("bad input errors", lambda: make_plant().step(float("nan")))


# ---------------------------------------------------------------------------------------
# regressors and trajectory models

def _round_trip(c: _Checker, model: Any) -> Any:
    """``from_dict(to_dict())`` through JSON (nothing a user stores is pickled)."""
    c.expect(isinstance(model, Persistent), "persistence protocol",
             "needs to_dict() and the classmethod from_dict(data)")
    with c.keeping("persistence round trip"):
        data = json.loads(json.dumps(model.to_dict()))
        return type(model).from_dict(data)


def check_round_trip(obj: Any, same: Callable[[Any, Any], bool] | None = None) -> Any:
    """Check the :class:`~bcicore.protocols.Persistent` promises of a storable object.

    ``to_dict()`` must be plain JSON (``json.dumps`` without pickling, NaN or custom
    encoders), ``type(obj).from_dict`` of it must rebuild an object of the same type
    whose ``to_dict()`` is the same data, and ``same(obj, rebuilt)`` (when given) must
    hold: e.g. equal predictions.

    Returns
    -------
    rebuilt : object
        The object rebuilt from its JSON.

    Raises
    ------
    AssertionError
        Naming the broken promise: persistence protocol, persistence round trip.
    """
    c = _Checker(obj)
    back = _round_trip(c, obj)
    c.expect(type(back) is type(obj), "persistence round trip",
             f"from_dict built a {type(back).__name__}")
    with c.keeping("persistence round trip"):
        again = json.loads(json.dumps(back.to_dict()))
        first = json.loads(json.dumps(obj.to_dict()))
    c.expect(again == first, "persistence round trip",
             "to_dict() of the rebuilt object differs from the original's")
    if same is not None:
        with c.keeping("persistence round trip"):
            ok = bool(same(obj, back))
        c.expect(ok, "persistence round trip", "the rebuilt object behaves differently")
    return back


def check_regressor(regressor: Any, X: np.ndarray, y: np.ndarray) -> None:
    """Check the :class:`~bcicore.protocols.Regressor` promises on data ``X``, ``y``.

    Raises
    ------
    AssertionError
        Naming the broken promise: protocol members, prediction shape, standard deviation,
        batch invariance, determinism, persistence round trip, bad input errors,
        not-fitted error.
    """
    c = _Checker(regressor)
    c.expect(isinstance(regressor, Regressor), "protocol members",
             "needs fit(X, y) and predict(X, return_std)")
    X, y = np.asarray(X, dtype=np.float64), np.asarray(y, dtype=np.float64)
    with c.keeping("fit(X, y)"):
        model = _fresh(regressor).fit(X, y)
    c.expect(model is not None and hasattr(model, "predict"), "fit returns self",
             f"fit returned {model!r}")
    with c.keeping("prediction shape"):
        mean = np.asarray(model.predict(X))
        mean2, std = model.predict(X, return_std=True)
    c.expect(mean.shape == y.shape, "prediction shape", f"{mean.shape} for y {y.shape}")
    c.expect(_same_arrays(mean, mean2, rtol=1e-12, atol=1e-12), "prediction shape",
             "the mean differs with return_std=True")
    std = np.asarray(std)
    c.expect(std.shape[0] == X.shape[0] and bool(np.all(np.isfinite(std)))
             and bool(np.all(std >= 0)), "standard deviation",
             "return_std must give finite, non-negative standard deviations, one per row")
    with c.keeping("batch invariance"):
        rows = np.stack([np.asarray(model.predict(X[i:i + 1]))[0] for i in range(len(X))])
    c.expect(_same_arrays(rows, mean, rtol=1e-9, atol=1e-12), "batch invariance",
             "predicting row by row differs from predicting the batch")
    with c.keeping("determinism"):
        again = np.asarray(_fresh(regressor).fit(X, y).predict(X))
    c.expect(_same_arrays(again, mean, rtol=1e-9, atol=1e-12), "determinism",
             "two fits on the same data predict differently")
    if hasattr(model, "to_dict"):
        back = _round_trip(c, model)
        m, s = back.predict(X, return_std=True)
        c.expect(_same_arrays(m, mean, rtol=1e-9, atol=1e-12)
                 and _same_arrays(s, std, rtol=1e-7, atol=1e-12), "persistence round trip",
                 "from_dict(to_dict()) predicts differently")
    bad = X.copy()
    bad[0, 0] = np.nan
    c.raises_clear_error("bad input errors", lambda: _fresh(regressor).fit(bad, y))
    c.raises_clear_error("bad input errors", lambda: _fresh(regressor).fit(X, y[:-1]))
    c.raises_clear_error("bad input errors",
                         lambda: model.predict(np.zeros((2, X.shape[1] + 1))))
    c.raises_clear_error("not fitted error", lambda: _fresh(regressor).predict(X),
                         NotFittedError)


def check_trajectory_model(model: Any, demos: Sequence[np.ndarray]) -> None:
    """Check the :class:`~bcicore.protocols.TrajectoryModel` promises on ``demos``.

    Raises
    ------
    AssertionError
        Naming the broken promise: protocol members, reproduction shape, covariance,
        batch invariance, determinism, persistence round trip, bad input errors,
        not-fitted error.
    """
    c = _Checker(model)
    c.expect(isinstance(model, TrajectoryModel), "protocol members",
             "needs fit(demos) and reproduce(t)")
    demos = [np.asarray(d, dtype=np.float64) for d in demos]
    n_dims = demos[0].shape[1]
    with c.keeping("fit(demos)"):
        fitted = _fresh(model).fit(demos)
    t = np.linspace(0.0, 1.0, 25)
    with c.keeping("reproduction shape"):
        mean, cov = fitted.reproduce(t)
    mean, cov = np.asarray(mean), np.asarray(cov)
    c.expect(mean.shape == (t.size, n_dims) and cov.shape == (t.size, n_dims, n_dims),
             "reproduction shape", f"mean {mean.shape}, covariance {cov.shape} for "
             f"{t.size} times of {n_dims} dimensions")
    c.expect(bool(np.isfinite(mean).all() and np.isfinite(cov).all()), "reproduction shape",
             "non-finite mean or covariance")
    c.expect(_same_arrays(cov, np.swapaxes(cov, 1, 2), rtol=0, atol=1e-10)
             and bool((np.linalg.eigvalsh(cov).min(axis=1) >= -1e-10).all()), "covariance",
             "covariances must be symmetric positive semi-definite")
    with c.keeping("batch invariance"):
        parts = [fitted.reproduce(t[i:i + 7]) for i in range(0, t.size, 7)]
    c.expect(_same_arrays(np.concatenate([p[0] for p in parts]), mean, 1e-9, 1e-12)
             and _same_arrays(np.concatenate([p[1] for p in parts]), cov, 1e-9, 1e-12),
             "batch invariance", "reproducing the times in pieces differs from all at once")
    with c.keeping("determinism"):
        again = _fresh(model).fit(demos).reproduce(t)
    c.expect(_same_arrays(again[0], mean, 1e-9, 1e-12), "determinism",
             "two fits on the same demonstrations reproduce differently")
    if hasattr(fitted, "to_dict"):
        m, s = _round_trip(c, fitted).reproduce(t)
        c.expect(_same_arrays(m, mean, 1e-9, 1e-12) and _same_arrays(s, cov, 1e-9, 1e-12),
                 "persistence round trip", "from_dict(to_dict()) reproduces differently")
    bad = [d.copy() for d in demos]
    bad[0][1, 1] = np.nan
    c.raises_clear_error("bad input errors", lambda: _fresh(model).fit(bad))
    c.raises_clear_error("bad input errors", lambda: _fresh(model).fit([]))
    c.raises_clear_error("not fitted error", lambda: _fresh(model).reproduce(t),
                         NotFittedError)
