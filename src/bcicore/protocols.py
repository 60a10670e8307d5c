"""The small interfaces that connect sources, detectors, selectors, menus, learners and plants.

They are ``typing.Protocol`` classes: anything with the right methods fits, no
inheritance needed. Two value types flow along the signal path::

    Source.read() -> (chunk, timestamps) -> StreamDetector.update(chunk, events)
        -> Decision -> SelectionPolicy.update(decisions) -> Choice -> menu

Every field has one meaning for every implementation; the docstrings below are the
contract :mod:`bcicore.testing` holds every registered plugin to.

Rest is encoded once: ``None``. A decision at rest (or of a bad window) carries
``label=None``; a detector that scores rest as a class of its own lists ``None`` in its
``classes_`` at the position of that score. (Offline labels ``y`` keep the users'
convention: SSVEP ``fit(X, y)`` takes target frequencies in Hz and 0.0 for rest.)
Policies and menus key on the *position* of a label in ``classes_``, never on its value,
so a label may be any hashable (a frequency, a P300 command, ``"attending"``).
"""

from __future__ import annotations

from collections.abc import Collection, Hashable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple, Protocol, Self, runtime_checkable

import numpy as np

#: What ``Decision.scores`` mean, declared by a detector's ``scores_kind``:
#: ``"probability"`` (class posteriors: non-negative, summing to 1 over ``classes_``; what
#: :class:`~bcicore.stream.policies.EvidencePolicy` needs) or ``"score"`` (larger =
#: likelier, on the detector's own scale; the default).
SCORES_KINDS = ("probability", "score")

__all__ = [
    "SCORES_KINDS",
    "Decision",
    "Choice",
    "StreamEvent",
    "Selection",
    "StreamDetector",
    "Source",
    "ReconnectingSource",
    "SelectionPolicy",
    "Selector",
    "Regressor",
    "TrajectoryModel",
    "Plant",
    "Vocabulary",
    "CommandedPlant",
    "Persistent",
    "input_channels",
    "expected_channels",
]


@dataclass(frozen=True)
class Decision:
    """One decision of an online detector.

    Attributes
    ----------
    label : hashable or None
        One of the detector's ``classes_`` (SSVEP: the target frequency in Hz; P300: the
        command of the selected cell; rest detector: its own classes), or ``None`` when
        the detector decides "no command": the user is at rest (``None`` is then in
        ``classes_`` when the detector scores rest), or the window held bad samples (then
        ``confident`` is False and every score is NaN). Otherwise it is the class with
        the largest score.
    scores : ndarray
        One score per class, in ``classes_`` order (larger = likelier); their meaning is
        the detector's ``scores_kind`` (see :data:`SCORES_KINDS`).
    time : float
        Stream time in seconds of the newest sample used: sample ``n`` (counted from 0,
        the first sample after ``reset``) is at ``n / sfreq``.
    confident : bool
        True when the detector itself would act on ``label`` (e.g. its posterior reaches
        the detector's threshold). Selection policies may ask for more.
    """

    label: Hashable | None
    scores: np.ndarray = field(repr=False)
    time: float
    confident: bool


@dataclass(frozen=True)
class Choice:
    """A selection made by a :class:`SelectionPolicy` out of a stream of decisions.

    Attributes
    ----------
    label : hashable
        The selected class: one of the detector's ``classes_``, never rest (None).
    time : float
        Stream time of the decision that completed the selection, in seconds.
    decision : Decision
        That detector decision.
    evidence : ndarray or None
        The policy's evidence per class at that time (EvidencePolicy: the posterior).
    """

    label: Hashable
    time: float
    decision: Decision = field(repr=False)
    evidence: np.ndarray | None = field(default=None, repr=False)


class StreamEvent(NamedTuple):
    """A marker that travels with the stream: a flash, a cue, a trial start.

    Attributes
    ----------
    sample : int
        Index of the sample at which the event happened, counted from 0 at the first
        sample after the detector's ``reset`` (so markers that arrive after the samples
        they refer to are still placed exactly).
    code : hashable
        What happened, e.g. the P300 stimulus code of the flashed row/column.
    """

    sample: int
    code: Hashable


@dataclass(frozen=True)
class Selection:
    """What one selection attempt produced (out of a :class:`Selector`).

    Attributes
    ----------
    index : int or None
        The option the BCI selected (what the menu receives); None when the attempt gave
        no usable selection.
    intended : int or None
        The option the user attended; None when the user was not attending any option
        (resting, watching the robot): a selection then is a false selection.
    duration : float
        Seconds from the start of the attempt (or since the previous selection) to this
        selection.
    decision : Decision or None
        The detector decision that completed the selection, when a detector made it.
    """

    index: int | None
    intended: int | None
    duration: float
    decision: Decision | None = None

    @property
    def correct(self) -> bool:
        """The selected option is the attended one (False for a false selection)."""
        return self.intended is not None and self.index == self.intended


@runtime_checkable
class StreamDetector(Protocol):
    """Turns chunks of continuous EEG into decisions (SSVEP, rest state, P300 online).

    One signature for every online detector, so one runner drives any of them.
    """

    sfreq: float

    @property
    def classes_(self) -> Sequence[Any]:
        """The labels a decision can carry, in ``Decision.scores`` order (``None`` for
        the rest class of a detector that scores rest). Optional companion attribute:
        ``scores_kind`` (one of :data:`SCORES_KINDS`, default ``"score"``); the
        optional channel members are those of :func:`input_channels`, and ``quality``
        (its signal-quality settings, :func:`bcicore.stream.quality.quality_monitor`;
        the runner's check uses them)."""
        ...

    def update(self, chunk: np.ndarray,
               events: Sequence[StreamEvent] | None = None) -> list[Decision]:
        """Feed ``chunk`` ``(n_channels, n_samples)``; return the decisions it completes.

        ``events`` are the markers since the previous call (e.g. P300 flashes); their
        ``sample`` may point into this chunk or into samples already fed. Detectors that
        need no markers ignore them.
        """
        ...

    def reset(self) -> None:
        """Forget the stream (filter state, buffers, pending events); keep what was learned."""
        ...


def input_channels(detector: Any) -> list[int] | None:
    """Input channels ``detector`` reads (None: all of them), from its declared members.

    A :class:`StreamDetector` may declare, as optional companion members: ``channels``
    (indices of the input channels it reads), ``bipolar`` (pairs of indices it
    subtracts), ``n_channels_in_`` (the channel count it was fitted on) and
    ``detector_`` (the detector it wraps, whose channels these are). The runner checks a
    stream against them (:func:`bcicore.stream.runner.check_compatible`), and the saved
    decoders against the montage; nothing else of a detector is read.
    """
    inner = getattr(detector, "detector_", None)
    if inner is not None and inner is not detector:
        return input_channels(inner)
    used: set[int] = set()
    for idx in getattr(detector, "channels", None) or ():
        used.add(int(idx))
    for pair in getattr(detector, "bipolar", None) or ():
        used.update(int(i) for i in pair)
    return sorted(used) if used else None


def expected_channels(detector: Any) -> int | None:
    """The channel count ``detector`` was fitted on (``n_channels_in_``, else the
    ``n_channels`` parameter, else its wrapped ``detector_``'s), or None when any fits."""
    for attr in ("n_channels_in_", "n_channels"):
        value = getattr(detector, attr, None)
        if isinstance(value, int | np.integer) and not isinstance(value, bool):
            return int(value)
    inner = getattr(detector, "detector_", None)
    if inner is not None and inner is not detector:
        return expected_channels(inner)
    return None


@runtime_checkable
class Source(Protocol):
    """A stream of EEG: an amplifier over LSL, a recording replayed, a simulated user."""

    sfreq: float
    ch_names: list[str]

    def read(self, timeout: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The next chunk ``(n_channels, n)`` and its sample timestamps ``(n,)`` in seconds."""
        ...

    def close(self) -> None:
        """Release the stream (idempotent)."""
        ...


@runtime_checkable
class ReconnectingSource(Source, Protocol):
    """A :class:`Source` over a link that can drop (LSL): the runner calls
    :meth:`reconnect` when reads stall."""

    def reconnect(self, timeout: float = 0.5) -> bool:
        """Try to re-open the stream within ``timeout`` seconds; True when it is back."""
        ...


@runtime_checkable
class SelectionPolicy(Protocol):
    """When does a stream of decisions become a selection (dwell, evidence)?

    Policies key on the position of ``Decision.label`` in the detector's ``classes_``
    (never on its value), stay silent while the decisions say rest, and give the same
    choices however the decisions are grouped into ``update`` calls.
    """

    def update(self, decisions: Sequence[Decision]) -> list[Choice]:
        """Feed decisions in stream order; returns the selections they complete."""
        ...

    def reset(self) -> None:
        """A new stream: forget evidence and refractory state; keep what fit learned."""
        ...

    def void(self) -> None:
        """The options on screen changed: evidence gathered so far is void."""
        ...

    # Optional (not part of the runtime check): ``rearm()``, the wait for a selection
    # timed out: forget the refractory time and disarmed classes, keep the evidence.
    # ``StreamSelector(on_timeout="rearm")`` calls it and resets a policy without it.


@runtime_checkable
class Selector(Protocol):
    """What the session asks for selections: advances the user's attention in time.

    The session calls :meth:`step` at a fixed period while it simulates (or lives) the
    task; the selector returns a :class:`Selection` when one completes inside that step.
    ``attended`` is the option the user looks at, or None while the user rests or watches
    the robot — a selector driven by EEG may still produce (false) selections then.
    """

    def step(self, attended: int | None, n_options: int, dt: float) -> Selection | None:
        """Advance ``dt`` seconds of attention on option ``attended`` of ``n_options``."""
        ...

    def reset(self) -> None:
        """The screen changed: evidence gathered toward the old options is void."""
        ...


@runtime_checkable
class Regressor(Protocol):
    """Maps inputs to outputs, e.g. robot position to heading (GP, GRNN)."""

    def fit(self, X: np.ndarray, y: np.ndarray) -> Self:
        """Learn from ``X (n_samples, n_features)`` and ``y (n_samples[, n_outputs])``."""
        ...

    def predict(self, X: np.ndarray, return_std: bool = False) -> Any:
        """Mean prediction, and its standard deviation when ``return_std``."""
        ...


@runtime_checkable
class TrajectoryModel(Protocol):
    """Learns trajectories from demonstrations and reproduces mean and covariance."""

    def fit(self, demos: Sequence[np.ndarray]) -> Self:
        """Learn from demonstrations, each ``(n_times, n_dims)``, sampled evenly from
        phase 0 (start) to 1 (end)."""
        ...

    def reproduce(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Mean ``(n, n_dims)`` and covariance ``(n, n_dims, n_dims)`` at phases ``t``
        in [0, 1]."""
        ...


@runtime_checkable
class Plant(Protocol):
    """What commands drive: a simulated or real robot.

    The session only uses these members; plant-specific sessions (navigation, arm)
    document the extra members they need in their own protocol.
    """

    @property
    def time(self) -> float:
        """Seconds of plant time since ``reset``."""
        ...

    def apply(self, command: str) -> None:
        """Carry out a command name (e.g. ``"left"``, ``"stop"``)."""
        ...

    def step(self, dt: float) -> None:
        """Advance the plant by ``dt`` seconds."""
        ...


@runtime_checkable
class Vocabulary(Protocol):
    """What the commands of the menu and of the P300 grid mean to one kind of plant.

    The core's menus and pages speak in menu commands
    (:class:`~bcicore.interface.menu.Command` names such as ``"walk"``) and grid labels
    (``"@LEFT"``); a plant speaks in its own command names (:meth:`Plant.apply`). The
    translation belongs to the plant's package (``bcicore_robot.vocabulary``), which the
    core reaches only through a plant built by the plugin registry (kind ``"plant"``).
    """

    def menu_action(self, name: str, args: Mapping[str, Any],
                    lights: Collection[str] = ()) -> str | None:
        """The plant command of menu command ``name`` (with its ``args``), or None when
        the command is not the plant's (demonstrations, skills: a session's business).
        ``lights``: the names of the plant's lights (a light it lacks gives None)."""
        ...

    def grid_action(self, label: str) -> tuple[str | None, str]:
        """``(plant command or None, what the robot does)`` of a grid cell's label; an
        unknown label gives ``(None, label)``."""
        ...


@runtime_checkable
class CommandedPlant(Plant, Protocol):
    """A :class:`Plant` that carries its :class:`Vocabulary` (what the page drives)."""

    @property
    def vocabulary(self) -> Vocabulary:
        """How menu commands and grid labels become this plant's commands."""
        ...


@runtime_checkable
class Persistent(Protocol):
    """An object a user stores: plain JSON-ready data, never a pickle.

    ``to_dict()`` returns builtins and lists only (what ``json.dumps`` writes, arrays as
    nested lists); ``type(obj).from_dict(obj.to_dict())`` rebuilds an object that behaves
    the same (:func:`bcicore.testing.check_round_trip`). Files of earlier versions keep
    loading: ``from_dict`` accepts every format a release wrote.
    """

    def to_dict(self) -> dict[str, Any]:
        """The object's parameters and learned state as JSON-ready data."""
        ...

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Self:
        """The object :meth:`to_dict` described."""
        ...
