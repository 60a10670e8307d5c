"""Assembling a grid session: the task's room and robot, gestures, and the BCI side.

* :func:`task_plant` and :func:`task_robot`: the navigation plant in the task's room
  and the :class:`~bcicore_robot.grid_robot.GridRobot` on it;
* :func:`learn_gestures`: a :class:`~bcicore_robot.gestures.GestureLibrary` with the
  grid's gestures taught from generated demonstrations;
* :func:`synthetic_bci`: a synthetic user (a :class:`SyntheticP300Stream` at a given SNR,
  or at the SNR that gives a wanted selection accuracy), calibrated as the seed
  calibrates (5 selections x 3 repetitions on a separate calibration stream);
* :func:`replay_bci`: a p300-unicorn recording replayed after its first character(s),
  on which the classifier is trained (or, cross-fitted, the whole recording with one
  classifier per character trained on the others): no replayed flash was seen in
  training;
* :func:`build_session`: all of it for a task (:class:`ConfidentOnly`: the live
  session's rule for unconfident decisions).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from bcicore.errors import ValidationError
from bcicore.io.datasets import P300Session
from bcicore.p300.online import P300StreamDetector
from bcicore.p300.speller import CommandGrid
from bcicore.simulate.p300_stream import (
    CALIBRATION_SETTINGS,
    ReplayP300Stream,
    SyntheticP300Stream,
    record_calibration,
    snr_for_selection_accuracy,
    train_detector,
)
from bcicore.skills import SkillStore

from .gestures import GestureLibrary
from .grid_session import GridRobot, GridSession, reference_poses
from .grid_user import FIG4_TASK, GRID_COMMANDS, SESSION_GRID, GridTask, GridUser
from .plants.navigation import HomePlant, Room
from .speech import Speaker

__all__ = ["task_plant", "task_robot", "learn_gestures", "synthetic_bci", "replay_bci",
           "build_session", "ConfidentOnly", "GESTURE_COMMANDS"]

#: Gestures a grid session can play: the grid's ``*`` cells and the #HELLO gesture.
GESTURE_COMMANDS = ("*WAVE", "*CLAP", "*SHAKE", "*KNOCK", "#HELLO")


def task_plant(task: GridTask = FIG4_TASK, speed: float = 0.15,
               turn_rate: float = math.pi / 4, lookahead: float = 0.6) -> HomePlant:
    """The navigation plant in ``task``'s room at its start ``"S"`` (45-degree turns).

    ``speed`` (m/s) and ``turn_rate`` (rad/s) are a NAO's order of magnitude (its
    walk tops out near 0.1-0.2 m/s); ``lookahead`` (m) is the obstacle avoidance's
    range (below about 0.52 m its side rays see a wall everywhere).
    """
    return HomePlant(Room.from_dict(task.room), start="S", speed=speed,
                     turn_angle=math.pi / 4, turn_rate=turn_rate, lookahead=lookahead)


def task_robot(task: GridTask = FIG4_TASK, gestures: Any = None,
               speaker: Speaker | None = None, speed: float = 0.15,
               turn_rate: float = math.pi / 4, lookahead: float = 0.6) -> GridRobot:
    """A :class:`GridRobot` on :func:`task_plant` (the plugin ``plant:grid``)."""
    if not isinstance(task, GridTask):
        raise ValidationError("task", "a GridTask (e.g. FIG4_TASK)", task)
    return GridRobot(task_plant(task, speed=speed, turn_rate=turn_rate,
                                lookahead=lookahead), gestures=gestures, speaker=speaker)


def learn_gestures(store: SkillStore | str | Path, names: Sequence[str] = GESTURE_COMMANDS,
                   n_demos: int = 6, random_state: int = 0) -> GestureLibrary:
    """A library with ``names`` taught from ``n_demos`` generated demonstrations each."""
    store = store if isinstance(store, SkillStore) else SkillStore(store)
    library = GestureLibrary(store, random_state=random_state)
    for k, name in enumerate(names):
        if name not in library.gestures():
            library.add_generated(name, n=n_demos, random_state=random_state * 100 + k)
            library.learn(name)
    return library


def synthetic_bci(grid: CommandGrid, snr: float | None = None, accuracy: float | None = None,
                  random_state: int = 0, **settings: Any
                  ) -> tuple[SyntheticP300Stream, P300StreamDetector, float]:
    """A synthetic user's stream and a detector calibrated on them; returns the SNR used.

    Give ``snr`` or ``accuracy`` (then
    :func:`~bcicore.simulate.p300_stream.snr_for_selection_accuracy` picks the SNR whose
    measured selection accuracy it is). ``settings`` override
    :data:`~bcicore.simulate.p300_stream.CALIBRATION_SETTINGS` (the accuracy map holds
    for the defaults only).
    """
    if (snr is None) == (accuracy is None):
        raise ValidationError("snr/accuracy", "exactly one of them", (snr, accuracy))
    cfg = {**CALIBRATION_SETTINGS, **settings}
    value = float(snr) if snr is not None else snr_for_selection_accuracy(
        float(accuracy or 0.0))
    seeds = np.random.SeedSequence(random_state).spawn(3)
    calibration = SyntheticP300Stream(value, grid, random_state=np.random.default_rng(seeds[0]))
    X, y = record_calibration(calibration, cfg["n_calibration"],
                              cfg["calibration_repetitions"], pause=cfg["pause"],
                              random_state=np.random.default_rng(seeds[2]))
    stream = SyntheticP300Stream(value, grid, random_state=np.random.default_rng(seeds[1]))
    return stream, train_detector(X, y, grid, stream.sfreq, **cfg), value


def replay_bci(recording: P300Session, grid: CommandGrid, train_characters: int | None = 1,
               random_state: int = 0, scale: float = 1e-6, **settings: Any
               ) -> tuple[ReplayP300Stream, list[P300StreamDetector]]:
    """Replay ``recording`` through detectors that never saw the replayed flashes.

    The recording's characters are its pause-separated flash groups (p300-unicorn: 5 of
    240 flashes, 30 of them targets).

    * ``train_characters=n`` (split): the classifier is trained on the epochs (0-600 ms)
      of the first ``n`` characters, and the replay starts in the middle of the pause
      after them (so no training flash, nor its epoch, is replayed). ``n = 1`` is the
      seed's calibration size (30 target flashes).
    * ``train_characters=None`` (cross-fitting): the whole recording is replayed; segment
      ``k`` (from the middle of the pause before character ``k`` to the middle of the
      pause after it) is decoded by a classifier trained on every *other* character.

    ``scale`` converts the recording's units to volts (p300-unicorn: microvolts).
    Detectors are built by :func:`~bcicore.simulate.p300_stream.train_detector` with
    :data:`~bcicore.simulate.p300_stream.CALIBRATION_SETTINGS` updated by ``settings``,
    except that the ITR-optimal threshold assumes the replay's own flash spacing (twice
    the recording's median onset spacing: about half its flashes go unmarked).
    """
    cfg = {**CALIBRATION_SETTINGS, **settings}
    data = np.asarray(recording.data, dtype=np.float64) * scale
    sfreq = float(recording.sfreq)
    groups = np.asarray(recording.groups)
    onsets = np.asarray(recording.onsets)
    X, y = recording.epochs(0.0, 0.6, data=data)
    chars = np.unique(groups)
    bounds = [int((onsets[groups == a].max() + onsets[groups == b].min()) // 2)
              for a, b in zip(chars[:-1], chars[1:], strict=True)]

    spacing = float(np.median(np.diff(onsets)[np.diff(groups) == 0])) / sfreq
    if "seconds_per_flash" not in settings:
        cfg["seconds_per_flash"] = 2.0 * spacing

    def fit(train: np.ndarray) -> P300StreamDetector:
        return train_detector(X[train], y[train], grid, sfreq, **cfg)

    if train_characters is None:
        if chars.size < 2:
            raise ValidationError("recording", "at least 2 characters (pause-separated "
                                  "flash groups) for cross-fitting", int(chars.size))
        detectors = [fit(groups != ch) for ch in chars]
        start, segments = 0, bounds
    else:
        n = int(train_characters)
        if not 1 <= n < chars.size:
            raise ValidationError("train_characters", f"an integer in [1, {chars.size - 1}]"
                                  " (characters of the recording) or None", train_characters)
        detectors = [fit(np.isin(groups, chars[:n]))]
        start, segments = bounds[n - 1], []
    stream = ReplayP300Stream(data, sfreq, onsets, recording.is_target, grid, start=start,
                              segments=segments, ch_names=recording.ch_names,
                              random_state=random_state)
    return stream, detectors


class ConfidentOnly:
    """A P300 detector whose unconfident decisions are withheld: as the live session
    (:class:`~bcicore.live.session_p300.LiveP300Session`), the grid flashes again instead
    of selecting a cell the posterior does not back. In a :class:`GridSession` the
    withheld decision ends its trial as lost (counted in ``aborted_trials``) about a
    second after the epoch of its last flash, as the live page's 2 s decision timeout.

    Parameters
    ----------
    detector : P300StreamDetector
        Everything but :meth:`update` is the detector's.
    """

    def __init__(self, detector: P300StreamDetector):
        if not isinstance(detector, P300StreamDetector):
            raise ValidationError("detector", "a P300StreamDetector", type(detector).__name__)
        self.detector = detector
        self.n_withheld = 0

    def reset(self) -> None:
        """A new trial: the evidence an unconfident decision carried stays (``carry``)."""
        self.detector.reset(keep_carried=True)

    def update(self, chunk: Any, events: Any = ()) -> list:
        decisions = self.detector.update(chunk, events)
        kept = [d for d in decisions if d.confident and d.label is not None]
        self.n_withheld += len(decisions) - len(kept)
        return kept

    def __getattr__(self, name: str) -> Any:
        return getattr(self.detector, name)


def build_session(task: GridTask = FIG4_TASK, eeg: str = "synthetic",
                  accuracy: float | None = 0.78, snr: float | None = None,
                  recording: P300Session | None = None, gestures: GestureLibrary | None = None,
                  layout: Sequence[Sequence[str]] = SESSION_GRID, random_state: int = 0,
                  speaker: Speaker | None = None, max_time: float = 1200.0,
                  classifier: str | None = None, train_characters: int | None = 1,
                  settings: dict[str, Any] | None = None, unconfident: str = "select"
                  ) -> tuple[GridSession, dict]:
    """A ready-to-run :class:`GridSession` for ``task``; returns it and its settings.

    Parameters
    ----------
    eeg : {"synthetic", "real"}
        Synthetic ERPs at ``snr`` (or at the SNR of ``accuracy``), or ``recording``
        replayed (:func:`replay_bci`, ``train_characters`` there).
    gestures : GestureLibrary
        Needed when the task or the grid has gestures.
    settings : dict, optional
        Synthetic EEG only: override
        :data:`~bcicore.simulate.p300_stream.CALIBRATION_SETTINGS` (e.g. the live
        calibration's ``n_calibration``, ``calibration_repetitions`` and
        ``n_repetitions``, so that a simulated user runs what a live one ran).
    unconfident : {"select", "repeat"}
        A decision the posterior does not back (not ``confident``): selected (the
        seed's rule: the cell of largest posterior after the last repetition), or
        withheld and the cell flashed again (:class:`ConfidentOnly`: the live rule).
    """
    if unconfident not in ("select", "repeat"):
        raise ValidationError("unconfident", "'select' or 'repeat'", unconfident)
    if eeg not in ("synthetic", "real"):
        raise ValidationError("eeg", "'synthetic' or 'real'", eeg)
    if settings and eeg != "synthetic":  # a replay is decoded as replay_bci trains it
        raise ValidationError("settings", "None with eeg='real' (calibration settings are "
                              "for synthetic users)", sorted(settings))
    grid = CommandGrid(layout)
    info: dict[str, Any] = {"eeg": eeg, "seed": int(random_state)}
    cls = str(classifier or (settings or {}).get("classifier")
              or CALIBRATION_SETTINGS["classifier"])
    stream: Any
    detectors: Any
    if eeg == "synthetic":
        stream, detectors, used = synthetic_bci(
            grid, snr=snr, accuracy=None if snr is not None else accuracy,
            random_state=random_state, **{**(settings or {}), "classifier": cls})
        info.update(snr=used, accuracy_target=None if snr is not None else accuracy)
    else:
        if recording is None:
            raise ValidationError("recording", "a P300Session to replay for eeg='real'", None)
        stream, detectors = replay_bci(recording, grid, train_characters,
                                       random_state=random_state, classifier=cls)
        info.update(train_characters=train_characters, n_segments=len(detectors),
                    replay_start_s=stream.start / stream.sfreq,
                    replay_s=stream.n_total / stream.sfreq)
    info["classifier"] = cls
    if unconfident == "repeat":
        detectors = ([ConfidentOnly(d) for d in detectors] if isinstance(detectors, list)
                     else ConfidentOnly(detectors))
    info["unconfident"] = unconfident
    info["thresholds"] = [d.threshold for d in (detectors if isinstance(detectors, list)
                                                 else [detectors])]
    user = GridUser(task.commands)
    robot = task_robot(task, gestures=gestures, speaker=speaker)
    reference = reference_poses(lambda: task_robot(task), task.commands)
    wanted = [c for c in task.commands if GRID_COMMANDS[c].kind == "gesture"]
    if wanted and gestures is None:
        raise ValidationError("gestures", f"a GestureLibrary with {wanted}", None)
    session = GridSession(stream, detectors, robot, user, task=task, layout=layout,
                          max_time=max_time, random_state=random_state, reference=reference)
    return session, info
