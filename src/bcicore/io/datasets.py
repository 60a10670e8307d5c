"""Loaders for the real recordings that bcicore is evaluated on.

The recordings are not shipped with the package. They are looked up, in this order, in
the folder named by the environment variable ``BCICORE_DATA``, in ``../shared/data``
next to the current directory, and in ``../shared/data`` next to the source checkout.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .._validation import check_int
from ..errors import DataFormatError, DataNotFoundError, ValidationError
from .bci2000 import read_bci2000
from .epochs import character_groups, epochs_from_events

__all__ = [
    "data_root",
    "dataset_path",
    "SSVEPSession",
    "EXO_EVENT_FREQS",
    "EXO_SUBJECTS",
    "exo_subjects",
    "exo_sessions",
    "load_ssvep_exo",
    "load_ssvep_exo_subjects",
    "P300Session",
    "UNICORN_CHANNELS",
    "load_p300_unicorn",
    "load_bci2000",
]

_SOURCES = {
    "ssvep-exo": "Kalunga et al. 2016, public repository sylvchev/dataset-ssvep-exoskeleton "
    "(also MOABB's Kalunga2016 dataset)",
    "p300-unicorn": "the g.tec Unicorn BR41N.IO hackathon P300 speller recordings "
    "(e.g. repository tomarp/P300-Speller, folder data/)",
    "p300-bci2000": "the BCI2000 distribution's data/samplefiles/eeg3_1.dat and eeg3_2.dat",
    "robots": "the NAO v5 URDF (nao_v50.urdf) from the ROS nao_robot description",
}


def _candidate_roots() -> list[Path]:
    roots = []
    env = os.environ.get("BCICORE_DATA")
    if env:
        roots.append(Path(env))
    roots.append(Path.cwd().parent / "shared" / "data")
    # src/bcicore/datasets.py -> checkout root is parents[2]
    roots.append(Path(__file__).resolve().parents[2].parent / "shared" / "data")
    return roots


def data_root() -> Path | None:
    """The first existing data folder, or None when there is none."""
    for root in _candidate_roots():
        if root.is_dir():
            return root
    return None


def dataset_path(name: str, path: str | os.PathLike | None = None) -> Path:
    """Folder of dataset ``name``; raises :class:`DataNotFoundError` saying where to get it.

    Parameters
    ----------
    name : str
        One of ``"ssvep-exo"``, ``"p300-unicorn"``, ``"p300-bci2000"``, ``"robots"``.
    path : path-like, optional
        Explicit dataset folder (overrides the search).
    """
    if name not in _SOURCES:
        raise ValidationError("name", f"one of {sorted(_SOURCES)}", name)
    if path is not None:
        folder = Path(path)
    else:
        root = data_root()
        folder = (root / name) if root is not None else Path("../shared/data") / name
    if not folder.is_dir():
        raise DataNotFoundError(
            f"dataset folder {str(folder)!r} for {name!r} does not exist: set BCICORE_DATA "
            f"to the folder that holds {name}/ (get the recordings from {_SOURCES[name]})"
        )
    return folder


# ---------------------------------------------------------------------------------------
# ssvep-exo

#: Event code -> stimulation frequency in Hz (0.0 = rest). Code 3 is 21 Hz, 4 is 17 Hz.
EXO_EVENT_FREQS: dict[int, float] = {1: 0.0, 2: 13.0, 3: 21.0, 4: 17.0}
#: Subjects of the shared data folder (the public dataset has 12: every ``subjectNN``
#: folder present is accepted, see :func:`exo_subjects`).
EXO_SUBJECTS: tuple[int, ...] = tuple(range(1, 9))
EXO_FREQS: tuple[float, ...] = (13.0, 17.0, 21.0)
# The dataset's authors excluded this session for protocol issues (README of the data).
_EXO_EXCLUDED = {(8, 1)}


@dataclass
class SSVEPSession:
    """One recording session of the ssvep-exo dataset.

    Attributes
    ----------
    subject, session : int
        Subject number and session number as in the folder and file names.
    raw : mne.io.Raw
        The continuous recording, 8 channels at 256 Hz, volts, unfiltered.
    onsets : ndarray of int, shape (n_trials,)
        Cue onsets in samples from the start of ``raw``.
    freqs : ndarray of float, shape (n_trials,)
        Target frequency of each trial in Hz, 0.0 for rest.
    """

    subject: int
    session: int
    raw: Any
    onsets: np.ndarray
    freqs: np.ndarray

    @property
    def sfreq(self) -> float:
        return float(self.raw.info["sfreq"])

    @property
    def data(self) -> np.ndarray:
        """Continuous data ``(n_channels, n_samples)`` in volts."""
        return self.raw.get_data()

    def epochs(self, tmin: float = 0.0, tmax: float = 5.0) -> tuple[np.ndarray, np.ndarray]:
        """Cut trials ``[cue + tmin, cue + tmax)``; returns ``X (n, n_ch, n_t)``, ``y`` Hz."""
        start = int(round(tmin * self.sfreq))
        stop = int(round(tmax * self.sfreq))
        if stop <= start:
            raise ValidationError("tmax", f"greater than tmin={tmin}", tmax)
        data = self.data
        first, last = self.onsets.min() + start, self.onsets.max() + stop
        if first < 0 or last > data.shape[1]:
            raise ValidationError(
                "tmin/tmax", f"a window inside the recording (0..{data.shape[1]} samples)",
                (int(first), int(last)),
            )
        X = np.stack([data[:, o + start : o + stop] for o in self.onsets])
        return X, self.freqs.copy()


def _read_exo_session(folder: Path, subject: int, session: int) -> SSVEPSession:
    import mne

    raw_file = folder / f"session{session}_raw.fif"
    eve_file = folder / f"session{session}-eve.fif"
    if not raw_file.is_file() or not eve_file.is_file():
        raise DataNotFoundError(f"session {session} of subject {subject}: {raw_file} missing")
    raw = mne.io.read_raw_fif(raw_file, preload=True, verbose="error")
    events = mne.read_events(eve_file, verbose="error")
    codes = events[:, 2]
    unknown = sorted(set(codes.tolist()) - set(EXO_EVENT_FREQS))
    if unknown:
        raise DataFormatError(f"{eve_file}: event codes {unknown} are not in {EXO_EVENT_FREQS}")
    onsets = events[:, 0] - raw.first_samp
    freqs = np.array([EXO_EVENT_FREQS[int(c)] for c in codes])
    return SSVEPSession(subject, session, raw, onsets.astype(np.int64), freqs)


def exo_subjects(path: str | os.PathLike | None = None) -> list[int]:
    """Subject numbers with a ``subjectNN`` folder in the ssvep-exo folder, sorted."""
    folder = dataset_path("ssvep-exo", path)
    found = []
    for p in folder.glob("subject*"):
        digits = p.name[len("subject"):]
        if p.is_dir() and digits.isdigit():
            found.append(int(digits))
    return sorted(found)


def exo_sessions(subject: int, path: str | os.PathLike | None = None) -> list[int]:
    """Session numbers on disk for ``subject`` (all of them, excluded ones too)."""
    folder = dataset_path("ssvep-exo", path) / f"subject{subject:02d}"
    if not folder.is_dir():
        have = exo_subjects(path)
        raise DataNotFoundError(f"subject: no folder {folder} for subject {subject} "
                                f"(subjects present: {have})")
    sessions = []
    for p in folder.glob("session*_raw.fif"):
        digits = p.name[len("session"):-len("_raw.fif")]
        if digits.isdigit():
            sessions.append(int(digits))
    return sorted(sessions)


def load_ssvep_exo(
    subject: int,
    session: int | None = None,
    path: str | os.PathLike | None = None,
    include_excluded: bool = False,
) -> SSVEPSession | list[SSVEPSession]:
    """Load ssvep-exo recordings (Kalunga et al., Neurocomputing 2016).

    Parameters
    ----------
    subject : int
        Subject number: any ``subjectNN`` folder present (01-08 in the shared data
        folder, 01-12 in the public dataset).
    session : int, optional
        One session number; by default all sessions of the subject, as a list.
    path : path-like, optional
        The ``ssvep-exo`` folder (default: found as described in the module docstring).
    include_excluded : bool
        With ``session=None``, also return subject 8 session 1, which the dataset's
        authors excluded for protocol issues.

    Returns
    -------
    SSVEPSession or list of SSVEPSession
    """
    if isinstance(subject, bool) or not isinstance(subject, int | np.integer) or subject < 1:
        raise ValidationError("subject", "a positive integer (folder subjectNN)", subject)
    folder = dataset_path("ssvep-exo", path) / f"subject{subject:02d}"
    available = exo_sessions(int(subject), path)
    if session is not None:
        if session not in available:
            raise ValidationError("session", f"one of {available}", session)
        return _read_exo_session(folder, int(subject), int(session))
    chosen = [
        s for s in available if include_excluded or (int(subject), s) not in _EXO_EXCLUDED
    ]
    return [_read_exo_session(folder, int(subject), s) for s in chosen]


def load_ssvep_exo_subjects(
    subjects=None, path: str | os.PathLike | None = None, min_sessions: int = 2
) -> tuple[dict[int, list[SSVEPSession]], dict[int, str]]:
    """The sessions of every ssvep-exo subject that has at least ``min_sessions``.

    Leave-one-session-out evaluations need two sessions of a subject; a subject with
    fewer (a public subject with one recording, or one left with one after the authors'
    exclusion) is named in ``skipped`` with the reason instead of failing the whole run.

    Parameters
    ----------
    subjects : iterable of int, optional
        Subject numbers (default: every ``subjectNN`` folder, :func:`exo_subjects`).
    path : path-like, optional
        The ``ssvep-exo`` folder (default: found as :func:`load_ssvep_exo` finds it).
    min_sessions : int
        Fewest usable sessions (excluded ones not counted) a subject needs.

    Returns
    -------
    sessions : dict
        Subject number -> its sessions, in the order of ``subjects``.
    skipped : dict
        Subject number -> why it was left out.

    Raises
    ------
    ValidationError
        ``subjects``: none of them has ``min_sessions`` usable sessions.
    """
    need = check_int(min_sessions, "min_sessions", 1)
    numbers = exo_subjects(path) if subjects is None else list(subjects)
    if not numbers:
        raise ValidationError("subjects", "at least one ssvep-exo subject", numbers)
    kept: dict[int, list[SSVEPSession]] = {}
    skipped: dict[int, str] = {}
    for subject in numbers:
        loaded = load_ssvep_exo(subject, path=path)
        sessions = loaded if isinstance(loaded, list) else [loaded]
        if len(sessions) < need:
            skipped[int(subject)] = (f"{len(sessions)} usable session(s); leave one session "
                                     f"out needs {need}")
        else:
            kept[int(subject)] = sessions
    if not kept:
        raise ValidationError("subjects", f"at least one subject with {need} usable sessions",
                              skipped)
    return kept, skipped


# ---------------------------------------------------------------------------------------
# P300: p300-unicorn (MATLAB files) and BCI2000 .dat runs

#: Channel layout of the g.tec Unicorn Hybrid Black (not stored in the files).
UNICORN_CHANNELS: tuple[str, ...] = ("Fz", "C3", "Cz", "C4", "Pz", "PO7", "Oz", "PO8")


@dataclass
class P300Session:
    """A P300 speller recording: continuous EEG plus one entry per flash.

    Attributes
    ----------
    data : ndarray, shape (n_channels, n_samples)
        Continuous EEG in microvolts.
    sfreq : float
        Sampling rate in Hz.
    ch_names : list of str
    onsets : ndarray of int, shape (n_flashes,)
        Flash onsets in samples.
    is_target : ndarray of bool, shape (n_flashes,)
        True when the flashed item(s) held the attended target.
    groups : ndarray of int, shape (n_flashes,)
        Character (selection) index of each flash.
    codes : ndarray of int, shape (n_flashes,) or None
        Stimulus code (BCI2000: 1-6 rows, 7-12 columns); None when not recorded.
    target_text : list of str or None
        The label of every copy-spelled selection, in order (a BCI2000 run's
        ``TextToSpell`` one character per entry; a simulated session's grid labels),
        when known.
    grid : CommandGrid, list of str or None
        The speller matrix: a :class:`~bcicore.p300.speller.CommandGrid` for simulated
        sessions (:func:`bcicore.simulate.p300.p300_session`); for recordings the file's
        row-major labels (BCI2000 ``TargetDefinitions``, which need not be unique), to
        be laid out as ``n_rows x n_cols``; None when the file does not say.
    n_rows, n_cols : int or None
        Speller matrix size, when known.
    recording : BCI2000Recording or None
        The full reader output for BCI2000 runs.
    """

    data: np.ndarray
    sfreq: float
    ch_names: list
    onsets: np.ndarray
    is_target: np.ndarray
    groups: np.ndarray
    codes: np.ndarray | None = None
    target_text: list[str] | None = None
    grid: Any = None
    n_rows: int | None = None
    n_cols: int | None = None
    recording: object | None = None

    def epochs(self, tmin: float = 0.0, tmax: float = 0.6, data=None):
        """Flash-locked epochs ``(n_flashes, n_channels, n_times)`` and 0/1 labels.

        ``data`` replaces the continuous signal (e.g. a causally filtered copy).
        """
        X = epochs_from_events(self.data if data is None else data, self.sfreq, self.onsets,
                               tmin, tmax)
        return X, self.is_target.astype(np.int64)


def load_p300_unicorn(subject: int, path: str | os.PathLike | None = None) -> P300Session:
    """Load one subject of the p300-unicorn recordings (g.tec Unicorn, BR41N.IO).

    Parameters
    ----------
    subject : int
        Subject number (1-3 here; the files are ``S{subject}.mat``).
    path : path-like, optional
        The ``p300-unicorn`` folder.

    Returns
    -------
    P300Session
        8 channels at 250 Hz in microvolts; ``groups`` splits the flashes into
        characters at pauses longer than 1 s.
    """
    import scipy.io

    if isinstance(subject, bool) or not isinstance(subject, int | np.integer) or subject < 1:
        raise ValidationError("subject", "a positive integer (file S{subject}.mat)", subject)
    folder = dataset_path("p300-unicorn", path)
    file = folder / f"S{int(subject)}.mat"
    if not file.is_file():
        have = sorted(p.stem for p in folder.glob("S*.mat"))
        raise DataNotFoundError(f"subject: {file} does not exist (have {have})")
    try:
        mat = scipy.io.loadmat(file)
    except Exception as exc:  # scipy raises several types for corrupt files
        raise DataFormatError(f"{file}: not a readable MATLAB file ({exc})") from None
    for key in ("fs", "y", "trig"):
        if key not in mat:
            raise DataFormatError(f"{file}: field {key!r} missing (have {sorted(mat)})")
    sfreq = float(np.ravel(mat["fs"])[0])
    y = np.asarray(mat["y"], dtype=np.float64)
    trig = np.asarray(mat["trig"]).ravel()
    if y.ndim != 2 or y.shape[0] != trig.size:
        raise DataFormatError(f"{file}: field 'y' shape {y.shape} does not match 'trig' "
                              f"length {trig.size}")
    onsets = np.flatnonzero(trig != 0)
    if onsets.size == 0:
        raise DataFormatError(f"{file}: field 'trig' holds no flash onsets")
    names = list(UNICORN_CHANNELS) if y.shape[1] == 8 else [f"ch{i + 1}" for i in
                                                             range(y.shape[1])]
    return P300Session(
        data=np.ascontiguousarray(y.T), sfreq=sfreq, ch_names=names, onsets=onsets,
        is_target=trig[onsets] > 0, groups=character_groups(onsets, sfreq),
    )


def load_bci2000(path: str | os.PathLike) -> P300Session:
    """Load a BCI2000 P3Speller run (``.dat``) as a :class:`P300Session`.

    Parameters
    ----------
    path : path-like
        A ``.dat`` file, or a run name (``"eeg3_1"``) inside the ``p300-bci2000`` folder.

    Returns
    -------
    P300Session
        Signal in microvolts; one flash per rise of ``StimulusCode``; ``codes`` the
        stimulus codes (1..n_rows rows, then columns), ``is_target`` from
        ``StimulusType``, ``target_text`` from ``TextToSpell``, ``grid`` from
        ``TargetDefinitions``. The full reader output is in ``session.recording``.
    """
    file = Path(path)
    if not file.is_file() and file.suffix == "" and len(file.parts) == 1:
        file = dataset_path("p300-bci2000") / f"{file.name}.dat"
    rec = read_bci2000(file)
    for state in ("StimulusCode", "StimulusType"):
        if state not in rec.states:
            raise DataFormatError(f"{file.name}: state {state} missing (not a P3Speller run)")
    code = rec.states["StimulusCode"]
    prev = np.concatenate([[0], code[:-1]])
    onsets = np.flatnonzero((code != 0) & (prev == 0))
    if onsets.size == 0:
        raise DataFormatError(f"{file.name}: state StimulusCode never becomes non-zero")
    # StimulusType is set while the stimulus is on; read it at the onset sample
    is_target = rec.states["StimulusType"][onsets] > 0
    text = rec.parameters["TextToSpell"].value if "TextToSpell" in rec.parameters else None
    grid = n_rows = n_cols = None
    if "TargetDefinitions" in rec.parameters:
        grid = [row[0] for row in rec.parameters["TargetDefinitions"].value]
    if "NumMatrixRows" in rec.parameters and "NumMatrixColumns" in rec.parameters:
        n_rows = int(np.ravel(rec.parameters["NumMatrixRows"].as_float())[0])
        n_cols = int(np.ravel(rec.parameters["NumMatrixColumns"].as_float())[0])
    # a new character starts after a pause (PreSequenceDuration, seconds) between flashes
    session = P300Session(
        data=rec.signal, sfreq=rec.sfreq, ch_names=rec.ch_names, onsets=onsets,
        is_target=is_target, groups=character_groups(onsets, rec.sfreq),
        codes=code[onsets].astype(np.int64), target_text=list(text) if text else None,
        grid=grid,
        n_rows=n_rows, n_cols=n_cols, recording=rec,
    )
    return session
