"""Selectors: what a session asks for selections (simulated or replayed users).

Both implement :class:`bcicore.protocols.Selector`: the session calls
``step(attended, n_options, dt)`` at a fixed period with the option the user attends (or
None while the user watches the robot) and gets a :class:`Selection` when one completes,
and ``reset()`` when the screen changes. ``select(intended, n_options)`` (one whole
selection at once) stays for callers without a clock, e.g. menu-only simulations.
"""

from __future__ import annotations

import numpy as np

from .._validation import is_real
from ..errors import ValidationError
from ..protocols import Decision, Selection

__all__ = ["Selection", "SimulatedSelector", "ReplaySelector"]


def _check_index(value, name: str, n: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or not 0 <= value < n:
        raise ValidationError(name, f"an option index in 0..{n - 1}", value)
    return int(value)


def _check_n_options(n_options, maximum: int | None = None) -> int:
    if isinstance(n_options, bool) or not isinstance(n_options, int | np.integer) or (
            n_options < 1 or (maximum is not None and n_options > maximum)):
        expected = "an integer >= 1" if maximum is None else (
            f"an integer in 1..{maximum} (options with a stimulus frequency)")
        raise ValidationError("n_options", expected, n_options)
    return int(n_options)


def _check_step(attended, n_options: int, dt) -> int | None:
    if not is_real(dt) or dt <= 0:
        raise ValidationError("dt", "a positive finite step (s)", dt)
    return None if attended is None else _check_index(attended, "attended", n_options)


class SimulatedSelector:
    """A user of an imperfect BCI: right with probability ``accuracy``.

    Stepped (:meth:`step`): every ``selection_time`` seconds of uninterrupted attention
    to one option give a selection, right with probability ``accuracy``; attention that
    moves to another option, or to nothing, starts again from zero (the evidence for the
    old stimulus is void), and nothing is ever selected while the user attends nothing
    (an accuracy model has no false selections at rest: a stream-driven selector does).

    Parameters
    ----------
    accuracy : float
        Probability that the intended option is selected; otherwise one of the other
        options, uniformly (the usual symmetric-channel model behind Wolpaw's ITR).
    selection_time : float
        Seconds every selection takes (the seed: 4 s of FFT averaging).
    random_state : int, Generator or None

    Attributes
    ----------
    elapsed : float
        Total seconds spent selecting.
    n_selections, n_errors : int
    """

    def __init__(self, accuracy: float = 0.9, selection_time: float = 4.0, random_state=None):
        if not isinstance(accuracy, int | float) or not 0.0 <= accuracy <= 1.0:
            raise ValidationError("accuracy", "a probability in [0, 1]", accuracy)
        if not isinstance(selection_time, int | float) or not (
            np.isfinite(selection_time) and selection_time >= 0
        ):
            raise ValidationError("selection_time", "non-negative seconds", selection_time)
        self.accuracy = float(accuracy)
        self.selection_time = float(selection_time)
        self.random_state = random_state
        self._rng = np.random.default_rng(random_state)
        self.elapsed = 0.0
        self.n_selections = 0
        self.n_errors = 0
        self.reset()

    def reset(self) -> None:
        """The screen changed: attention gathered so far is void."""
        self._attended: int | None = None
        self._progress = 0.0

    def _draw(self, intended: int, n_options: int) -> Selection:
        index = intended
        if n_options > 1 and self._rng.random() >= self.accuracy:
            wrong = int(self._rng.integers(0, n_options - 1))
            index = wrong + (wrong >= intended)  # uniformly one of the others
        self.n_selections += 1
        self.n_errors += index != intended
        return Selection(index, intended, self.selection_time)

    def select(self, intended: int, n_options: int) -> Selection:
        """Select among ``n_options`` while attending option ``intended`` (one whole selection)."""
        n_options = _check_n_options(n_options)
        intended = _check_index(intended, "intended", n_options)
        self.elapsed += self.selection_time
        return self._draw(intended, n_options)

    def step(self, attended: int | None, n_options: int, dt: float) -> Selection | None:
        """Advance ``dt`` seconds of attention on option ``attended`` (None = none).

        Returns a :class:`Selection` when ``selection_time`` seconds of attention to the
        same option are complete at the end of this step, else None.
        """
        n_options = _check_n_options(n_options)
        attended = _check_step(attended, n_options, dt)
        self.elapsed += float(dt)
        if attended is None or attended != self._attended:
            self._attended, self._progress = attended, 0.0
            if attended is None:
                return None
        self._progress += float(dt)
        if self._progress < self.selection_time - 1e-9:
            return None
        self._progress = 0.0
        return self._draw(attended, n_options)


class ReplaySelector:
    """A user whose every selection is a real EEG trial of the attended class.

    Each :meth:`select` draws a recorded trial whose label is the attended option's
    frequency, streams it chunk by chunk through a fitted streaming detector and hands the
    detector's decision to the caller (the menu); :meth:`watch` streams rest trials, as
    while the user watches the robot. Trials of a class are drawn without replacement
    and reshuffled when exhausted.

    Stepped (:meth:`step`), one recorded trial is one selection attempt: while the user
    attends an option, the trial of that option's class is streamed ``dt`` seconds per
    step, and the attempt completes at the trial's end (``decision="last"``) or at its
    first confident labelled decision (``"first"``); while the user attends nothing, rest
    trials are streamed, and one whose decision (same rule) names an option on screen is
    a false selection. A trial is a lookup table of recorded outcomes, not a continuous
    stream: :class:`bcicore.stream.selector.StreamSelector` is the continuous one.

    Parameters
    ----------
    detector : StreamDetector
        Fitted detector (``update(chunk) -> list[Decision]``, ``reset()``, ``sfreq``);
        decision labels are frequencies in Hz, None for rest.
    X : ndarray, shape (n_trials, n_channels, n_times)
        Recorded trials (e.g. ``SSVEPSession.epochs``), volts.
    labels : ndarray, shape (n_trials,)
        Frequency of each trial in Hz; ``rest_label`` (default 0.0) or NaN marks rest.
    option_freqs : sequence of float
        Frequency of menu option ``i`` (the stimulus that option flickers at).
    chunk : int
        Samples per ``update`` call (32 = 125 ms at 256 Hz, like an amplifier block).
    decision : {"last", "first"}
        ``"last"``: the last decision when the trial ends. ``"first"``: the first
        confident decision with a label (the trial stops there); None if none comes.
    reset_each_trial : bool
        Reset the detector before each selection (the menu appearing is a new start).
    rest_label : float
        Label value of rest trials.
    random_state : int, Generator or None
    """

    def __init__(self, detector, X, labels, option_freqs, chunk: int = 32,
                 decision: str = "last", reset_each_trial: bool = True, rest_label: float = 0.0,
                 random_state=None):
        if not (callable(getattr(detector, "update", None))
                and callable(getattr(detector, "reset", None))):
            raise ValidationError("detector", "a StreamDetector with update() and reset()",
                                  type(detector).__name__)
        X = np.asarray(X, dtype=np.float64)
        if X.ndim != 3 or X.shape[0] == 0 or X.shape[2] < 1:
            raise ValidationError("X", "trials of shape (n_trials, n_channels, n_times)",
                                  X.shape)
        if not np.isfinite(X).all():
            raise ValidationError("X", "finite values (no NaN or inf)",
                                  f"{int((~np.isfinite(X)).sum())} non-finite samples")
        labels = np.asarray(labels, dtype=np.float64)
        if labels.shape != (X.shape[0],):
            raise ValidationError("labels", f"shape ({X.shape[0]},) like X", labels.shape)
        if decision not in ("last", "first"):
            raise ValidationError("decision", "'last' or 'first'", decision)
        if isinstance(chunk, bool) or not isinstance(chunk, int | np.integer) or chunk < 1:
            raise ValidationError("chunk", "a positive number of samples", chunk)
        freqs = np.asarray(option_freqs, dtype=np.float64)
        if freqs.ndim != 1 or freqs.size == 0 or not np.isfinite(freqs).all():
            raise ValidationError("option_freqs", "a non-empty sequence of frequencies",
                                  option_freqs)
        rest = np.isnan(labels) | (labels == rest_label)
        missing = [float(f) for f in freqs if not np.any(~rest & np.isclose(labels, f))]
        if missing:
            raise ValidationError("option_freqs", f"frequencies with trials among "
                                  f"{sorted(set(labels[~rest].tolist()))}", missing)
        self.detector = detector
        self.X = X
        self.labels = labels
        self.option_freqs = freqs
        self.chunk = int(chunk)
        self.decision = decision
        self.reset_each_trial = reset_each_trial
        self.rest_label = rest_label
        self.sfreq = float(detector.sfreq)
        self._rng = np.random.default_rng(random_state)
        self._pools: dict[float | None, list[int]] = {}
        self._members = {float(f): np.flatnonzero(~rest & np.isclose(labels, f))
                         for f in freqs}
        self._members_rest = np.flatnonzero(rest)
        self.elapsed = 0.0
        self.n_selections = 0
        self.n_errors = 0
        self._owed = 0.0
        self.reset()

    def reset(self) -> None:
        """The screen changed: the trial in progress is dropped."""
        self._key: object = self  # no trial in progress (self is never an attended key)
        self._trial: np.ndarray | None = None
        self._pos = 0
        self._decisions: list[Decision] = []

    @classmethod
    def from_session(cls, detector, sessions, option_freqs, tmin: float = 0.0,
                     tmax: float = 5.0, **kwargs) -> ReplaySelector:
        """Build from one or more :class:`bcicore.io.datasets.SSVEPSession` recordings."""
        if not isinstance(sessions, list | tuple):
            sessions = [sessions]
        parts = [s.epochs(tmin, tmax) for s in sessions]
        X = np.concatenate([p[0] for p in parts])
        y = np.concatenate([p[1] for p in parts])
        return cls(detector, X, y, option_freqs, **kwargs)

    def _draw(self, key: float | None) -> int:
        pool = self._pools.get(key)
        if not pool:
            members = self._members_rest if key is None else self._members[key]
            pool = list(self._rng.permutation(members))
            self._pools[key] = pool
        return int(pool.pop())

    def _stream(self, trial: np.ndarray, stop_on_confident: bool):
        """Feed ``trial`` in chunks; returns (decisions, samples streamed)."""
        out: list[Decision] = []
        n = trial.shape[1]
        for start in range(0, n, self.chunk):
            stop = min(start + self.chunk, n)
            new = self.detector.update(trial[:, start:stop])
            out += new
            if stop_on_confident and any(d.confident and d.label is not None for d in new):
                return out, stop
        return out, n

    def _index_of(self, d: Decision | None) -> int | None:
        if d is None or d.label is None:
            return None
        hz = float(d.label)  # type: ignore[arg-type]  # SSVEP labels are frequencies in Hz
        hits = np.flatnonzero(np.isclose(self.option_freqs, hz, atol=1e-3))
        return int(hits[0]) if hits.size else None

    def select(self, intended: int, n_options: int | None = None) -> Selection:
        """Attend option ``intended`` for one recorded trial; returns the BCI's choice."""
        n = len(self.option_freqs)
        if n_options is not None:
            n = _check_n_options(n_options, n)
        intended = _check_index(intended, "intended", n)
        trial = self.X[self._draw(float(self.option_freqs[intended]))]
        if self.reset_each_trial:
            self.detector.reset()
        first = self.decision == "first"
        decisions, n_samples = self._stream(trial, stop_on_confident=first)
        if first:
            chosen = next((d for d in decisions if d.confident and d.label is not None), None)
        else:
            chosen = decisions[-1] if decisions else None
        index = self._index_of(chosen)
        if index is not None and index >= n:  # a stimulus not on this screen
            index = None
        duration = n_samples / self.sfreq
        self.elapsed += duration
        self.n_selections += 1
        self.n_errors += index != intended
        return Selection(index, intended, duration, chosen)

    def _complete(self, attended: int | None, n: int) -> Selection | None:
        first = self.decision == "first"
        if first:
            chosen = next((d for d in self._decisions if d.confident and d.label is not None),
                          None)
        else:
            chosen = self._decisions[-1] if self._decisions else None
        index = self._index_of(chosen)
        if index is not None and index >= n:  # a stimulus not on this screen
            index = None
        duration = self._pos / self.sfreq
        self.reset()
        if attended is None and index is None:
            return None  # a rest trial that selected nothing: no attempt was made
        self.n_selections += 1
        self.n_errors += index != attended
        return Selection(index, attended, duration, chosen)

    def step(self, attended: int | None, n_options: int, dt: float) -> Selection | None:
        """Stream ``dt`` seconds of the current trial (attended class, or rest).

        Returns the :class:`Selection` of the trial when it completes within this step
        (see the class docstring), else None.
        """
        n = _check_n_options(n_options, len(self.option_freqs))
        attended = _check_step(attended, n, dt)
        key = None if attended is None else float(self.option_freqs[attended])
        if key is None and self._members_rest.size == 0:
            raise ValidationError("labels", f"rest trials (label {self.rest_label} or NaN) "
                                  "to stream while the user attends nothing", "none")
        self.elapsed += float(dt)
        if key != self._key:
            self._key = key
            self._trial = self.X[self._draw(key)]
            self._pos = 0
            self._decisions = []
            if self.reset_each_trial:
                self.detector.reset()
        assert self._trial is not None
        self._owed += float(dt) * self.sfreq
        need = int(round(self._owed))
        self._owed -= need
        first = self.decision == "first"
        stop = min(self._pos + need, self._trial.shape[1])
        while self._pos < stop:
            end = min(self._pos + self.chunk, stop)
            new = self.detector.update(self._trial[:, self._pos:end])
            self._decisions += new
            self._pos = end
            if first and any(d.confident and d.label is not None for d in new):
                return self._complete(attended, n)
        if self._pos >= self._trial.shape[1]:
            return self._complete(attended, n)
        return None

    def watch(self, duration: float) -> list[Decision]:
        """Stream ``duration`` seconds of rest trials; returns every decision made."""
        if not np.isfinite(duration) or duration < 0:
            raise ValidationError("duration", "non-negative seconds", duration)
        if self._members_rest.size == 0:
            raise ValidationError("labels", f"rest trials (label {self.rest_label} or NaN) "
                                  "to stream while watching", "none")
        need = int(round(duration * self.sfreq))
        out: list[Decision] = []
        while need > 0:
            trial = self.X[self._draw(None)][:, :need]
            decisions, n_samples = self._stream(trial, stop_on_confident=False)
            out += decisions
            need -= n_samples
        self.elapsed += duration
        return out
