"""A recording in the Brain Imaging Data Structure (BIDS), through MNE-BIDS.

:func:`write_bids` converts one folder written by :class:`~bcicore.stream.recorder.Recorder`
(a calibration or a session) into a BIDS dataset (Pernet et al. 2019, EEG-BIDS), the
layout data-sharing sites and pipelines read::

    ROOT/dataset_description.json, participants.tsv, README
    ROOT/sub-S[/ses-E]/eeg/sub-S[_ses-E]_task-T[_run-R]_eeg.vhdr (.vmrk, .eeg)
                                                    _eeg.json  _channels.tsv  _events.tsv
    ROOT/sourcedata/sub-S[/ses-E]/eeg/sub-S[_ses-E]_task-T[_run-R]/   the bcicore folder

The EEG goes to BrainVision (one of the formats BIDS allows for EEG; ``pybv`` writes it,
samples as 32-bit floats); the original folder is copied under ``sourcedata/`` unchanged,
because only its double-precision FIF segments replay through a saved decoder to the
decisions of the live run, to the hop. Every marker of the page becomes a row of
``_events.tsv``: ``trial_type`` is the marker's ``kind`` (with its frequency, ``13Hz`` or
``rest``, when it has one), every field of the marker is a column of its own and
``marker`` holds the marker as it was sent; gaps in the time stamps are rows
``BAD_gap`` (MNE's prefix for spans an analysis skips). ``_eeg.json`` gets the software
that recorded it and the protocol.

References
----------
Pernet, C. R. et al. (2019). EEG-BIDS, an extension to the brain imaging data structure
for electroencephalography. *Scientific Data*, 6, 103.
Appelhoff, S. et al. (2019). MNE-BIDS: Organizing electrophysiological data into the
BIDS format and facilitating their analysis. *Journal of Open Source Software*, 4, 1896.
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path
from typing import Any

from .. import __version__
from ..errors import MissingDependencyError, ValidationError
from .recording import SIDECAR, read_recording

__all__ = ["write_bids", "bids_task", "marker_columns"]

_LABEL = re.compile(r"^[A-Za-z0-9]+$")  # BIDS entity labels: letters and digits only
_CONTROL = re.compile("[\x00-\x1f\x7f\x85\u2028\u2029]")  # what could break a TSV line
#: Columns ``_events.tsv`` has already (a marker field of that name is ``marker_NAME``).
_RESERVED = {"onset", "duration", "trial_type", "value", "sample", "marker"}


def _check_label(value: Any, argument: str, optional: bool = True,
                 index: bool = False) -> str | None:
    if value is None and optional:
        return None
    text = str(value) if isinstance(value, (str, int)) and not isinstance(value, bool) \
        else None
    if index:  # BIDS run: a non-negative integer
        if text is None or not text.isdigit() or not text.isascii():
            raise ValidationError(argument, "a BIDS index (digits only)", value)
        return text
    if text is None or not _LABEL.match(text):
        raise ValidationError(argument, "a BIDS label (letters and digits only)", value)
    return text


def _cell(value: Any) -> Any:
    """A value a TSV cell can hold: text without tabs or line breaks (JSON-escaped, so
    the marker stays readable), never empty (BIDS writes ``n/a``)."""
    if not isinstance(value, str):
        return value
    value = _CONTROL.sub(lambda m: json.dumps(m.group())[1:-1], value)
    return value if value.strip() else "n/a"


def bids_task(protocol: dict[str, Any]) -> str:
    """The task label of a recording's protocol: paradigm + phase (``ssvepcalibration``,
    ``p300session``)."""
    paradigm = str(protocol.get("paradigm", "bci"))
    phase = "session" if protocol.get("kind") == "session" else "calibration"
    task = re.sub(r"[^A-Za-z0-9]", "", paradigm + phase)
    return task or "bci"


def _trial_type(fields: dict[str, Any] | None, text: str) -> str:
    if fields is None:
        return str(_cell(text))  # a marker that is not a JSON object: its text is its type
    kind = str(fields.get("kind", "marker"))
    if "freq" in fields:
        freq = fields["freq"]
        if freq is None or (isinstance(freq, (int, float)) and float(freq) == 0.0):
            return f"{kind}/rest"
        if isinstance(freq, (int, float)):
            return f"{kind}/{float(freq):g}Hz"
    return str(_cell(kind))


def marker_columns(texts: list[str]) -> tuple[list[str], dict[str, list[Any]]]:
    """``trial_type`` and the extra columns of ``_events.tsv`` for markers ``texts``.

    A marker that is a JSON object (what the page sends) gives one column per field
    (lists and objects as JSON text, missing fields ``n/a``); any other marker (an
    amplifier's integer code) is its own ``trial_type``. ``marker`` keeps the text.
    Tabs, line breaks and other control characters are JSON-escaped (``\\t``) and an
    empty text is ``n/a``, so that no marker can break the TSV.
    """
    parsed: list[dict[str, Any] | None] = []
    for text in texts:
        try:
            value = json.loads(text)
        except ValueError:
            value = None
        parsed.append(value if isinstance(value, dict) else None)
    names: list[str] = []
    for fields in parsed:
        for key in fields or ():
            if key not in names:
                names.append(key)
    columns: dict[str, list[Any]] = {"marker": [_cell(t) for t in texts]}
    for key in names:
        column = f"marker_{key}" if key in _RESERVED or not key.strip() else str(key)
        values = []
        for fields in parsed:
            v = (fields or {}).get(key)
            values.append("n/a" if v is None else
                          json.dumps(v, separators=(",", ":")) if isinstance(v, (list, dict))
                          else _cell(v))
        columns[_cell(column)] = values
    return [_trial_type(f, t) for f, t in zip(parsed, texts)], columns


def write_bids(recording, root, *, subject, session=None, task=None, run=None,
               line_freq: float | None = None, sourcedata: bool = True,
               overwrite: bool = False) -> Path:
    """Write a bcicore recording folder into the BIDS dataset at ``root``.

    Parameters
    ----------
    recording : path-like
        A folder written by :class:`~bcicore.stream.recorder.Recorder` (closed, or cut
        by a kill: what was flushed).
    root : path-like
        The BIDS dataset's root (created when missing; other subjects' files stay).
    subject : str
        The BIDS subject label (letters and digits: ``"01"``, ``"P3"``).
    session : str or int, optional
        The BIDS session label (``"1"`` for day 1).
    run : str or int, optional
        The BIDS run index (digits).
    task : str, optional
        The task label; default :func:`bids_task` of the recording's protocol.
    line_freq : float, optional
        The mains frequency (50 or 60 Hz) for ``PowerLineFrequency``; ``n/a`` when None.
    sourcedata : bool
        Also copy the bcicore folder under ``root/sourcedata/`` (the exact samples, the
        decisions and the other event streams).
    overwrite : bool
        Replace this subject/session/task/run's files if they exist.

    Returns
    -------
    Path
        The written EEG file (``..._eeg.vhdr``).

    Raises
    ------
    ValidationError
        A label that is not a BIDS label, a bad ``line_freq``, or files that exist
        without ``overwrite``.
    DataNotFoundError, DataFormatError
        ``recording`` is not a recording, or holds no EEG yet.
    MissingDependencyError
        ``mne-bids`` or ``pybv`` is not installed (``pip install 'bcicore[bids]'``).
    """
    try:
        import mne
        import mne_bids
        import pybv  # noqa: F401  (mne-bids writes BrainVision through it)
    except ImportError as exc:
        raise MissingDependencyError(f"write_bids needs mne-bids and pybv ({exc}): "
                                     "pip install 'bcicore[bids]'") from None
    sub = _check_label(subject, "subject", optional=False)
    ses, rn = _check_label(session, "session"), _check_label(run, "run", index=True)
    if line_freq is not None and not (isinstance(line_freq, (int, float))
                                      and not isinstance(line_freq, bool)
                                      and 0 < float(line_freq) < 1000):
        raise ValidationError("line_freq", "the mains frequency in Hz (50 or 60)", line_freq)
    folder = Path(recording)
    raw = read_recording(folder)  # refuses a folder that is not a recording
    doc = json.loads((folder / SIDECAR).read_text(encoding="utf-8"))
    protocol = doc.get("protocol") or {}
    tsk = _check_label(task if task is not None else bids_task(protocol), "task",
                       optional=False)
    path = mne_bids.BIDSPath(subject=sub, session=ses, task=tsk, run=rn, datatype="eeg",
                             root=Path(root))
    if not overwrite and path.copy().update(suffix="eeg", extension=".vhdr").fpath.exists():
        raise ValidationError("overwrite", f"True to replace {path.basename}'s files",
                              overwrite)
    try:
        Path(root).mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ValidationError("root", "a folder that can be written", f"{root} ({exc})") \
            from None

    ann = raw.annotations
    texts = [str(d) for d in ann.description]
    raw.info["line_freq"] = None if line_freq is None else float(line_freq)
    descriptions = None
    if texts:
        # one annotation a marker: its type the description, its fields the extras
        # (MNE-BIDS writes each extra as a column of _events.tsv)
        types, columns = marker_columns(texts)
        extras = [{k: v[i] for k, v in columns.items()} for i in range(len(texts))]
        raw.set_annotations(mne.Annotations(ann.onset, ann.duration, types,
                                            orig_time=ann.orig_time, extras=extras))
        descriptions = {c: ("the marker as the page sent it (JSON text)" if c == "marker"
                            else f"field {c.removeprefix('marker_')!r} of the marker")
                        for c in columns}
    mne_bids.write_raw_bids(raw, path, extra_columns_descriptions=descriptions,
                            format="BrainVision", allow_preload=True, overwrite=overwrite,
                            verbose=False)
    software = doc.get("software") or {}
    sidecar = path.copy().update(suffix="eeg", extension=".json")
    mne_bids.update_sidecar_json(sidecar, {
        "SoftwareVersions": f"bcicore {software.get('bcicore', __version__)}",
        "TaskDescription": json.dumps(protocol, separators=(",", ":"), default=str),
        "RecordingType": "continuous",
        "EEGReference": "n/a",
    }, verbose=False)
    if sourcedata:
        target = Path(root) / "sourcedata" / f"sub-{sub}"
        if ses is not None:
            target = target / f"ses-{ses}"
        target = target / "eeg" / path.basename
        if target.exists():
            if not overwrite:  # left from an earlier export whose EEG was removed
                raise ValidationError("overwrite", f"True to replace {target}", overwrite)
            shutil.rmtree(target)
        shutil.copytree(folder, target)
    return path.copy().update(suffix="eeg", extension=".vhdr").fpath
