"""Serve a recording as live LSL streams: EEG through ``mne_lsl``'s player, plus markers.

:class:`Replay` wraps :class:`mne_lsl.player.PlayerLSL` (the real library on loopback):
the recording's samples go out on an EEG outlet at their sampling rate, and its events
(P300 stimulus codes, SSVEP cues) on the player's marker outlet
``"{name}-annotations"`` as string markers, each time-stamped with the LSL time stamp
of the EEG sample at which it happened.

Time-stamp convention: ``PlayerLSL`` stamps the last sample of every pushed chunk with
the time the chunk is due and each earlier sample ``1 / sfreq`` before, but stamps an
annotation at ``onset`` seconds with the time stamp of the sample *before* the one at
``onset`` (measured with mne-lsl 1.14: every marker landed one sample early). The
annotations are therefore placed at ``(sample + 1) / sfreq``, which makes each marker's
time stamp equal that of its own sample; ``tests/test_lsl_p300.py`` checks the
placement, so a change of the player's convention fails there.

:func:`load_recording` reads what ``bcicore replay`` serves: a FIF file (events from
its annotations or from the ``-eve.fif`` file beside it, as ssvep-exo stores them), a
BCI2000 ``.dat`` run (stimulus codes at every flash onset, signal in volts) or a
synthetic session.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ._validation import check_int
from .errors import DataFormatError, DataNotFoundError, ValidationError
from .io.datasets import EXO_EVENT_FREQS, dataset_path, load_bci2000
from .simulate.p300 import p300_session
from .simulate.ssvep import ssvep_session
from .stream.recording import GAP, read_recording

__all__ = ["Recording", "load_recording", "Replay", "SYNTHETIC"]

#: Names :func:`load_recording` understands besides files.
SYNTHETIC = ("synthetic", "synthetic-ssvep", "synthetic-p300")


@dataclass
class Recording:
    """Continuous EEG and its events, ready to be served.

    Attributes
    ----------
    raw : mne.io.RawArray
        The signal (volts), first sample at time 0.
    samples : ndarray of int
        Sample index of every event.
    codes : list
        Code of every event (BCI2000: stimulus code 1..12; ssvep-exo: event code 1-4).
    kind : str
        ``"ssvep"``, ``"p300"`` or ``"eeg"`` (what the events mean).
    source : str
        Where it came from (path or synthetic name).
    targets : ndarray of bool or None
        P300: whether each flash held the attended target (for calibration).
    """

    raw: Any
    samples: np.ndarray
    codes: list
    kind: str
    source: str
    targets: np.ndarray | None = None

    @property
    def sfreq(self) -> float:
        return float(self.raw.info["sfreq"])

    def crop(self, tmin: float, tmax: float) -> Recording:
        """The part ``[tmin, tmax)`` seconds (events inside it kept, re-indexed)."""
        sf = self.sfreq
        data = self.raw.get_data()
        a, b = int(round(tmin * sf)), min(data.shape[1], int(round(tmax * sf)))
        if not 0 <= a < b:
            raise ValidationError("tmin/tmax", f"a window inside 0..{data.shape[1] / sf} s",
                                  (tmin, tmax))
        keep = (self.samples >= a) & (self.samples < b)
        return Recording(_raw_array(data[:, a:b], self.raw.info), self.samples[keep] - a,
                         [c for c, k in zip(self.codes, keep) if k], self.kind, self.source,
                         None if self.targets is None else self.targets[keep])


def _raw_array(data: np.ndarray, info):
    import mne

    info = mne.create_info(list(info["ch_names"]), float(info["sfreq"]),
                           info.get_channel_types())
    return mne.io.RawArray(np.ascontiguousarray(data, dtype=np.float64), info,
                           verbose="error")


def _recorded_folder(path: Path) -> Recording:
    """A folder bcicore recorded: the page's markers (JSON text) are its events."""
    raw = read_recording(path)  # refuses a folder that is not a recording
    ann = raw.annotations
    keep = [i for i, d in enumerate(ann.description) if d != GAP]
    samples = raw.time_as_index(ann.onset[keep], use_rounding=True, origin=ann.orig_time) \
        if keep else np.zeros(0, dtype=np.int64)
    # "eeg": markers are the page's, not the ssvep-exo codes 1-4 a calibration reads
    return Recording(_raw_array(raw.get_data(), raw.info), np.asarray(samples, np.int64),
                     [str(ann.description[i]) for i in keep], "eeg", str(path))


def _fif_events(path: Path, raw) -> tuple[np.ndarray, list]:
    import mne

    stem = path.name
    for suffix in ("_raw.fif", "-raw.fif", ".fif"):
        if stem.endswith(suffix):
            stem = stem[: -len(suffix)]
            break
    for candidate in (path.with_name(f"{stem}-eve.fif"), path.with_name(f"{stem}_eve.fif")):
        if candidate.is_file():
            events = mne.read_events(candidate, verbose="error")
            return (events[:, 0] - raw.first_samp).astype(np.int64), \
                events[:, 2].astype(int).tolist()
    ann = raw.annotations
    if len(ann):
        samples = raw.time_as_index(ann.onset, use_rounding=True) - 0
        return np.asarray(samples, dtype=np.int64), [str(d) for d in ann.description]
    return np.zeros(0, dtype=np.int64), []


def load_recording(recording: str | os.PathLike, random_state=0) -> Recording:
    """Read a recording to serve: FIF, BCI2000 ``.dat``, or one of :data:`SYNTHETIC`.

    Parameters
    ----------
    recording : path or str
        A ``.fif`` file, a ``.dat`` file (or a run name such as ``"eeg3_2"`` found in
        the p300-bci2000 folder), a folder written by
        :class:`~bcicore.stream.recorder.Recorder` (a calibration's or a session's
        ``recording/``: its segments joined, its markers served as they were sent, gaps
        not), ``"synthetic"``/``"synthetic-ssvep"`` (an ssvep-exo-like
        session) or ``"synthetic-p300"`` (a copy-spelling session).
    random_state : int
        Seed of the synthetic sessions.
    """
    name = os.fspath(recording)
    if name in SYNTHETIC:
        if name == "synthetic-p300":
            import mne

            sim = p300_session(random_state=random_state, sfreq=256.0)
            info = mne.create_info(list(sim.ch_names), sim.sfreq, "eeg")
            raw = mne.io.RawArray(sim.data * 1e-6, info, verbose="error")
            sim_codes = np.asarray(sim.codes, dtype=int)  # simulated sessions carry codes
            return Recording(raw, sim.onsets.astype(np.int64),
                             sim_codes.tolist(), "p300", name,
                             np.asarray(sim.is_target, dtype=bool))
        session = ssvep_session(random_state=random_state)
        code_of = {f: c for c, f in EXO_EVENT_FREQS.items()}
        codes = [code_of[float(f)] for f in session.freqs]
        return Recording(session.raw, session.onsets, codes, "ssvep", name)
    path = Path(name)
    if path.is_dir():
        return _recorded_folder(path)
    if path.suffix == "" and not path.exists():
        path = dataset_path("p300-bci2000") / f"{path.name}.dat"
    if not path.is_file():
        raise DataNotFoundError(f"recording: {str(path)!r} does not exist (give a .fif or "
                                f".dat file, a folder bcicore recorded, or one of "
                                f"{list(SYNTHETIC)})")
    if path.suffix.lower() == ".dat":
        s = load_bci2000(path)
        raw = s.recording.to_mne()  # type: ignore[attr-defined]
        codes = [] if s.codes is None else s.codes.astype(int).tolist()
        return Recording(raw, s.onsets.astype(np.int64), codes, "p300", str(path),
                         np.asarray(s.is_target, dtype=bool))
    if path.suffix.lower() in (".fif", ".gz"):
        import mne

        raw = mne.io.read_raw_fif(path, preload=True, verbose="error")
        samples, codes = _fif_events(path, raw)
        kind = "ssvep" if set(codes) <= {1, 2, 3, 4} and codes else "eeg"
        return Recording(_raw_array(raw.get_data(), raw.info), samples, codes, kind,
                         str(path))
    raise DataFormatError(f"recording: {path.name} is neither .fif nor .dat")


class Replay:
    """A recording served live on loopback: EEG stream + marker stream (PlayerLSL).

    Parameters
    ----------
    recording : Recording
        What to serve (see :func:`load_recording`).
    name : str
        Name of the EEG stream; the markers go out as ``"{name}-annotations"``.
    source_id : str, optional
        LSL source id (default: the name). Use unique names and ids per replay so that
        two replays never cross.
    chunk_size : int
        Samples per push (8 at 256 Hz = one push every 31 ms).
    n_repeat : int or inf
        Passes over the recording.

    Examples
    --------
    >>> with Replay(load_recording("synthetic"), name="demo") as replay:  # doctest: +SKIP
    ...     source = LSLSource(replay.name)
    """

    def __init__(self, recording: Recording, name: str = "bcicore-replay",
                 source_id: str | None = None, chunk_size: int = 8,
                 n_repeat: float = 1):
        if not isinstance(recording, Recording):
            raise ValidationError("recording", "a Recording (see load_recording)",
                                  type(recording).__name__)
        if not isinstance(name, str) or not name:
            raise ValidationError("name", "a non-empty stream name", name)
        self.recording = recording
        self.name = name
        self.source_id = source_id or name
        self.chunk_size = check_int(chunk_size, "chunk_size")
        if n_repeat != math.inf:
            n_repeat = check_int(n_repeat, "n_repeat")
        self.n_repeat = n_repeat
        self._raw = self._with_markers()
        self._player: Any = None

    @property
    def marker_name(self) -> str | None:
        """Name of the marker stream (None when the recording has no events)."""
        return f"{self.name}-annotations" if len(self.recording.codes) else None

    def _with_markers(self):
        import mne

        rec = self.recording
        raw = _raw_array(rec.raw.get_data(), rec.raw.info)
        n = raw.n_times
        keep = rec.samples < n - 1  # a marker on the last sample could not be pushed
        if keep.any():
            onset = (rec.samples[keep] + 1) / rec.sfreq  # see the module docstring
            codes = [str(c) for c, k in zip(rec.codes, keep) if k]
            raw.set_annotations(mne.Annotations(onset, np.zeros(onset.size), codes))
        return raw

    @property
    def running(self) -> bool:
        return self._player is not None

    def start(self) -> Replay:
        """Start streaming from the first sample (again, after :meth:`stop`)."""
        from mne_lsl.player import PlayerLSL

        if self._player is not None:
            return self
        has_markers = self.marker_name is not None
        player = PlayerLSL(self._raw, chunk_size=self.chunk_size, n_repeat=self.n_repeat,
                           name=self.name, source_id=self.source_id,
                           annotations=has_markers, annotations_encoding="string")
        self._player = player.start()
        return self

    def stop(self) -> None:
        """Stop streaming and destroy the outlets (what a crashed sender looks like)."""
        player, self._player = self._player, None
        if player is not None:
            try:
                player.stop()
            except RuntimeError:  # it reached the end of the recording by itself
                pass

    def __enter__(self) -> Replay:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def __repr__(self) -> str:
        state = "running" if self.running else "stopped"
        return (f"Replay({self.recording.source!r} as {self.name!r}, "
                f"{self.recording.sfreq:g} Hz, {state})")
