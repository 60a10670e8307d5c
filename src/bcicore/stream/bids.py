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
import math
import os
import re
import shutil
from pathlib import Path
from typing import Any

from .. import __version__
from ..errors import MissingDependencyError, ValidationError
from .recording import GAP, SIDECAR, read_recording

__all__ = ["write_bids", "bids_task", "marker_columns"]

_LABEL = re.compile(r"[A-Za-z0-9]+")  # BIDS entity labels: letters and digits only
_CONTROL = re.compile("[\x00-\x1f\x7f\x85\u2028\u2029]")  # what could break a TSV line
#: Names a marker field cannot have as its column (a field of that name is
#: ``marker_NAME``): the columns BIDS defines for ``_events.tsv``, this module's
#: ``marker``, and the keys MNE keeps for itself in an annotation's extras.
_RESERVED = {"onset", "duration", "trial_type", "value", "sample", "response_time",
             "stim_file", "hed", "channel", "marker", "description", "ch_names",
             "hed_string", "orig_time"}


def _check_label(value: Any, argument: str, optional: bool = True,
                 index: bool = False) -> str | None:
    if value is None and optional:
        return None
    text = str(value) if isinstance(value, (str, int)) and not isinstance(value, bool) \
        else None
    if index:  # BIDS run: a non-negative integer
        if text is None or not (text.isascii() and text.isdigit()):
            raise ValidationError(argument, "a BIDS index (digits only)", value)
        return text
    if text is None or not _LABEL.fullmatch(text):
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
    kind = fields.get("kind")
    kind = str(_cell(kind)) if isinstance(kind, str) and kind.strip() else "marker"
    freq = fields.get("freq", False)  # False: no frequency field
    if freq is None or (_is_number(freq) and float(freq) == 0.0):
        return f"{kind}/rest"
    if _is_number(freq) and math.isfinite(float(freq)):
        return f"{kind}/{float(freq):g}Hz"
    return kind


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _column_name(key: str, taken: set[str]) -> str:
    """The column of marker field ``key``: escaped, out of the reserved names, unique."""
    name = str(_cell(key))
    if name.lower() in _RESERVED or not key.strip():
        name = f"marker_{name if key.strip() else ''}"
    base, k = name, 2
    while name.lower() in taken or name.lower() in _RESERVED:
        name, k = f"{base}_{k}", k + 1  # two fields that escape alike stay two columns
    taken.add(name.lower())
    return name


def marker_columns(texts: list[str]) -> tuple[list[str], dict[str, list[Any]]]:
    """``trial_type`` and the extra columns of ``_events.tsv`` for markers ``texts``.

    A marker that is a JSON object (what the page sends) gives one column per field
    (lists and objects as JSON text, missing fields ``n/a``; a field named like a BIDS
    column, or like another field once escaped, gets a name of its own: ``marker_value``,
    ``a_2``); any other marker (an amplifier's integer code) is its own ``trial_type``.
    ``marker`` keeps the text (``n/a`` on the recorder's ``BAD_gap`` rows, which no
    marker sent). Tabs, line breaks and other control characters are JSON-escaped
    (``\\t``) and an empty text is ``n/a``, so that no marker can break the TSV.
    """
    parsed, names = _parse(texts)
    types, columns, _ = _marker_table(texts, parsed, names)
    return types, columns


def _parse(texts: list[str]) -> tuple[list[dict[str, Any] | None], list[str]]:
    """Each marker's fields (None: not a JSON object), and every field name once."""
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
    return parsed, names


def _marker_table(texts: list[str], parsed: list[dict[str, Any] | None], names: list[str]
                  ) -> tuple[list[str], dict[str, list[Any]], dict[str, str]]:
    """:func:`marker_columns`, and the field each column came from."""
    columns: dict[str, list[Any]] = {"marker": [
        # a blank marker (spaces, tabs or line breaks only) says nothing: n/a
        "n/a" if t == GAP or not t.strip() else _cell(t) for t in texts]}
    origin: dict[str, str] = {}
    taken = set(_RESERVED)
    for key in names:
        values = []
        for fields in parsed:
            v = (fields or {}).get(key)
            values.append("n/a" if v is None or (isinstance(v, float) and math.isnan(v))
                          else json.dumps(v, separators=(",", ":"))
                          if isinstance(v, (list, dict)) else _cell(v))
        column = _column_name(key, taken)
        columns[column], origin[column] = values, key
    return [_trial_type(f, t) for f, t in zip(parsed, texts)], columns, origin


def _event_id(types: list[str]) -> dict[str, int]:
    """``value`` of each ``trial_type``: an integer marker (an amplifier's code) keeps its
    number; the other types are numbered from 1, skipping those codes."""
    out: dict[str, int] = {}
    for t in dict.fromkeys(types):
        if t.isascii() and t.isdigit() and 0 < int(t) < 2**31 and str(int(t)) == t:
            out[t] = int(t)
    k = 1
    for t in dict.fromkeys(types):
        if t not in out:
            while k in out.values():
                k += 1
            out[t] = k
            k += 1
    return out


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
        Replace this subject/session/task/run's files if they exist (every old file of
        it is removed first, so none is left beside the new export).

    Returns
    -------
    Path
        The written EEG file (``..._eeg.vhdr``).

    Raises
    ------
    ValidationError
        A label that is not a BIDS label, a bad ``line_freq``, a ``root`` inside the
        recording or that cannot be a folder, the export's own ``sourcedata`` copy as
        ``recording``, or files of this subject/session/task/run that exist (EEG,
        sidecars, the ``scans.tsv`` row, the ``sourcedata`` copy) without ``overwrite``:
        all checked before anything is written.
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
    root_path = Path(root)
    path = mne_bids.BIDSPath(subject=sub, session=ses, task=tsk, run=rn, datatype="eeg",
                             root=root_path)
    target = root_path / "sourcedata" / f"sub-{sub}"
    target = (target / f"ses-{ses}" if ses is not None else target) / "eeg" / path.basename
    here, dest = folder.resolve(), root_path.resolve()
    if dest == here or here in dest.parents:  # the copy would copy itself
        raise ValidationError("root", "a folder outside the recording", str(root))
    if sourcedata and (target.resolve() == here or target.resolve() in here.parents):
        raise ValidationError("recording", "a folder other than this export's own "
                              "sourcedata copy (it would be replaced)", str(recording))
    # everything this export would replace, found before anything is written
    eeg_dir = Path(path.directory)
    existing = sorted(eeg_dir.glob(f"{path.basename}_*")) if eeg_dir.is_dir() else []
    scans = mne_bids.BIDSPath(subject=sub, session=ses, suffix="scans", extension=".tsv",
                              root=root_path).fpath
    listed = scans.is_file() and f"{path.basename}_eeg" in scans.read_text(errors="replace")
    copied = sourcedata and os.path.lexists(target)
    if not overwrite and (existing or listed or copied):
        what = [p.name for p in existing] + (["a row of " + scans.name] if listed else []) \
            + ([str(target)] if copied else [])
        raise ValidationError("overwrite", f"True to replace {', '.join(what)}", overwrite)
    try:
        root_path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ValidationError("root", "a folder that can be written", f"{root} ({exc})") \
            from None
    for old in existing:  # with overwrite: no file of the old export stays beside the new
        old.unlink()

    ann = raw.annotations
    texts = [str(d) for d in ann.description]
    raw.info["line_freq"] = None if line_freq is None else float(line_freq)
    descriptions, event_id = None, None
    if texts:
        # one annotation a marker: its type the description, its fields the extras
        # (MNE-BIDS writes each extra as a column of _events.tsv)
        parsed, names = _parse(texts)
        types, columns, origin = _marker_table(texts, parsed, names)
        extras = [{k: v[i] for k, v in columns.items()} for i in range(len(texts))]
        raw.set_annotations(mne.Annotations(ann.onset, ann.duration, types,
                                            orig_time=ann.orig_time, extras=extras))
        descriptions = {c: ("the marker as the page sent it (JSON text; n/a on BAD_gap "
                            "rows, which mark a gap in the time stamps)" if c == "marker"
                            else f"field {origin[c]!r} of the marker")
                        for c in columns}
        event_id = _event_id(types)
    mne_bids.write_raw_bids(raw, path, event_id=event_id,
                            extra_columns_descriptions=descriptions,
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
        _remove(target)
        partial = target.with_name(target.name + ".partial")
        _remove(partial)
        shutil.copytree(folder, partial, symlinks=True)
        os.replace(partial, target)  # the copy appears whole or not at all
    return path.copy().update(suffix="eeg", extension=".vhdr").fpath


def _remove(path: Path) -> None:
    """Remove a file, a link (not what it points to) or a folder, if there."""
    if path.is_symlink() or path.is_file():
        path.unlink()
    elif path.is_dir():
        shutil.rmtree(path)
