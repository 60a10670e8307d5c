"""Reading back a folder written by :class:`~bcicore.stream.recorder.Recorder`.

A recording is read the same way whether it was closed cleanly or its process was
killed: the FIF segments flushed until then are joined into one Raw, the time stamps
file is cut to whole samples, and a JSON line cut by the kill is skipped.
"""

from __future__ import annotations

import json
import logging
import re
from pathlib import Path

import numpy as np

from ..errors import DataFormatError, DataNotFoundError, ValidationError

__all__ = ["read_recording", "read_timestamps", "read_chunks", "read_markers", "read_events",
           "FORMAT", "SIDECAR"]

logger = logging.getLogger(__name__)

#: ``format`` field of the sidecar.
FORMAT = "bcicore.recording/1"
SIDECAR = "recording.json"
TIMES = "eeg_times.f8"
CHUNKS = "eeg_chunks.i8"
MARKERS = "markers.jsonl"
GAP = "BAD_gap"  # annotation at the first sample after a gap in the time stamps
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")


def segment_name(k: int) -> str:
    return f"eeg_{k:03d}_raw.fif"


def valid_name(name) -> bool:
    return isinstance(name, str) and bool(_NAME.match(name))


# --------------------------------------------------------------------------- reading
def _sidecar_of(folder) -> tuple[Path, dict]:
    path = Path(folder)
    side = path / SIDECAR
    if not side.is_file():
        raise DataNotFoundError(f"folder: {path} holds no {SIDECAR} (not a recording)")
    try:
        doc = json.loads(side.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise DataFormatError(f"{side}: not a JSON sidecar ({exc})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        got = doc.get("format") if isinstance(doc, dict) else type(doc).__name__
        raise DataFormatError(f"{side}: field format: expected {FORMAT!r}, got {got!r}")
    return path, doc


def read_recording(folder, *, verbose: bool | str = False):
    """The whole recording as one ``mne.io.RawArray`` (segments joined, annotations kept).

    Works on a closed recording and on one whose process was killed (the segments
    flushed until then). ``raw.info`` holds the channel names, sampling rate and start
    time (``meas_date``); markers are annotations ``str(code)``, gaps ``BAD_gap``. The
    sidecar itself is ``json.load(open(folder / "recording.json"))``.
    """
    import mne

    path, doc = _sidecar_of(folder)
    files = sorted(path.glob("eeg_[0-9][0-9][0-9]_raw.fif"))
    if not files:
        raise DataNotFoundError(f"folder: {path} holds no EEG segment yet")
    raws = [mne.io.read_raw_fif(f, preload=True, verbose=verbose) for f in files]
    expected = raws[0].first_samp
    for f, r in zip(files, raws):
        if r.first_samp != expected:
            raise DataFormatError(f"{f}: first sample {r.first_samp}, expected {expected} "
                                  "(a segment is missing)")
        expected = r.first_samp + r.n_times
    data = np.concatenate([r.get_data() for r in raws], axis=1)
    info = raws[0].info.copy()
    out = mne.io.RawArray(data, info, first_samp=raws[0].first_samp, verbose=verbose)
    onsets, durations, texts = [], [], []
    for r in raws:
        a = r.annotations
        onsets += list(a.onset)
        durations += list(a.duration)
        texts += list(a.description)
    if onsets:
        out.set_annotations(mne.Annotations(onsets, durations, texts,
                                            orig_time=info["meas_date"]))
    return out


def read_timestamps(folder) -> np.ndarray:
    """Source time stamp of every recorded sample (those in ``eeg_times.f8``)."""
    path, _ = _sidecar_of(folder)
    raw = (path / TIMES).read_bytes()
    return np.frombuffer(raw[: len(raw) // 8 * 8], dtype="<f8").astype(np.float64)


def read_chunks(folder) -> np.ndarray | None:
    """How the samples came: the number of samples recorded at the end of every chunk
    the live reader got (``eeg_chunks.i8``, increasing), cut to the samples in
    ``eeg_times.f8``; None for a recording made before it was kept."""
    path, _ = _sidecar_of(folder)
    if not (path / CHUNKS).is_file():
        return None
    raw = (path / CHUNKS).read_bytes()
    ends = np.frombuffer(raw[: len(raw) // 8 * 8], dtype="<i8").astype(np.int64)
    n = (path / TIMES).stat().st_size // 8 if (path / TIMES).is_file() else 0
    return ends[ends <= n]


def _read_jsonl(file: Path) -> list[dict]:
    out: list[dict] = []
    if not file.is_file():
        return out
    for line in file.read_text(encoding="utf-8").splitlines():
        try:
            out.append(json.loads(line))
        except ValueError:  # the last line of a killed writer may be cut
            logger.warning("read: %s: an incomplete line skipped", file)
    return out


def read_markers(folder) -> list[dict]:
    """Every marker as it arrived: ``{"timestamp", "code", "arrival"}``."""
    path, _ = _sidecar_of(folder)
    return _read_jsonl(path / MARKERS)


def read_events(folder, stream: str) -> list[dict]:
    """The events of one stream: ``{"time", "wall", "payload"}`` each."""
    path, _ = _sidecar_of(folder)
    if not valid_name(stream):
        raise ValidationError("stream", "an event stream name", stream)
    return _read_jsonl(path / "events" / f"{stream}.jsonl")
