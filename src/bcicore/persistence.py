"""Save and load fitted online decoders (SSVEP and P300) as JSON + npz, never pickle.

A calibration fits a detector on a recording; the live session loads it. The file pair
``NAME.json`` + ``NAME.npz`` holds everything the session needs and checks::

    save_decoder(detector, "s01/decoder", ch_names=raw.ch_names,
                 meta={"calibration": "s01/calibration", "accuracy": 0.91})
    saved = load_decoder("s01/decoder", source=source)   # refuses another rate/montage
    runner = OnlineRunner(source, saved.detector)

``NAME.json``: ``format`` (:data:`FORMAT`), the plugin the detector is rebuilt by
(``"detector:ssvep-cca-lr"``), its parameters, the montage (``ch_names``), ``sfreq``
and ``classes``, the learned state (scalars inline, arrays by their key in the npz),
the SHA-256 of the npz, the software versions and the user's ``meta``.
``NAME.npz``: the learned arrays, read with ``allow_pickle=False``.

Loading rebuilds the detector only through :mod:`bcicore.plugins` (the class path in
the file is never imported; a wrapped P300 classifier is rebuilt by the classifier
plugin it names, or by :class:`~bcicore.p300.calibration.CalibratedP300`), then runs a
copy of it on a second of noise: a file that is foreign, corrupt, truncated, paired
with another npz, or whose arrays do not fit the detector raises
:class:`~bcicore.errors.DataFormatError` before anything is returned. Checked against a
stream, a different sampling rate or montage raises
:class:`~bcicore.errors.ValidationError` naming both.

Detectors of third-party plugins are stored when they follow the one persistence
protocol, :class:`bcicore.protocols.Persistent` (``to_dict()`` -> plain JSON, classmethod
``from_dict(data)``); the built-in SSVEP detectors are stored from their scikit-learn
parameters and learned (trailing-underscore) attributes, the P300 stream detector from
its parameters and its classifier's description
(:meth:`bcicore.p300.storage.StoredModel.to_state`, arrays in the npz). A parameter
added to a detector after decoders were stored without it takes, for those decoders,
the value that reproduces their decisions (:data:`ADDED_PARAMS`), not a later default.
"""

from __future__ import annotations

import copy
import datetime as _dt
import hashlib
import io
import json
import math
import os
import platform
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__, plugins
from .errors import BcicoreError, DataFormatError, DataNotFoundError, PluginError, ValidationError
from .p300.calibration import CalibratedP300
from .p300.speller import CommandGrid
from .protocols import expected_channels
from .ssvep.rest import RestThreshold
from .stream.base import StreamingDetector

__all__ = ["ADDED_PARAMS", "FORMAT", "POLICY_FORMAT", "SavedDecoder", "save_decoder",
           "load_decoder", "check_stream", "save_policy", "load_policy"]

#: ``format`` field of a saved decoder's JSON.
FORMAT = "bcicore.decoder/1"
#: ``format`` field of a saved selection policy's JSON.
POLICY_FORMAT = "bcicore.policy/1"

_ATTR = re.compile(r"^[A-Za-z][A-Za-z0-9_]*_$")  # a learned attribute, never a dunder
_P300 = "p300-stream"
#: Parameters added to a detector after decoders were stored without them, with the value
#: that reproduces those decoders' behaviour (the default may have changed since): a
#: stored decoder makes the decisions it made when it was saved.
ADDED_PARAMS: dict[str, dict[str, Any]] = {
    "ssvep-cca-lr": {"rest_factor": 1.0},  # Dec 25; the default became 2.0
}


@dataclass(frozen=True)
class SavedDecoder:
    """A loaded decoder and what it was saved with.

    Attributes
    ----------
    detector : StreamDetector
        Ready for :class:`~bcicore.stream.runner.OnlineRunner` (stream state reset).
    plugin : str
        ``"detector:NAME"`` it was rebuilt by.
    sfreq : float
        Sampling rate in Hz it was fitted at.
    ch_names : list of str
        The montage it was fitted on, in the order of the stream's channels.
    classes : list
        ``detector.classes_`` (SSVEP: Hz, 0.0 = rest; P300: commands).
    meta : dict
        What the caller stored (calibration folder, accuracy, operating point, ...).
    created : str
        ISO time of saving (UTC).
    software : dict
        Versions of bcicore, numpy, scikit-learn, Python at saving.
    """

    detector: Any
    plugin: str
    sfreq: float
    ch_names: list[str]
    classes: list
    meta: dict = field(default_factory=dict)
    created: str = ""
    software: dict = field(default_factory=dict)

    def check_stream(self, source=None, *, sfreq: float | None = None,
                     ch_names: Sequence[str] | None = None) -> None:
        """Raise unless the stream has this decoder's sampling rate and montage."""
        check_stream(self, source, sfreq=sfreq, ch_names=ch_names)


# --------------------------------------------------------------------------- JSON values
def _plain(value: Any, where: str) -> Any:
    """``value`` as JSON (tuples become lists: :func:`_tuples` turns them back)."""
    if isinstance(value, dict):
        if not all(isinstance(k, str) for k in value):
            raise ValidationError(where, "a mapping with string keys", list(value))
        return {k: _plain(v, f"{where}.{k}") for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v, where) for v in value]
    if isinstance(value, np.ndarray) and value.dtype.kind in "biuf" and value.ndim <= 1:
        return _plain(value.tolist(), where)
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        raise ValidationError(where, "finite numbers", value)
    if value is None or isinstance(value, bool | int | float | str):
        return value
    raise ValidationError(where, "plain numbers, strings, lists and mappings (JSON)",
                          type(value).__name__)


def _tuples(value: Any) -> Any:
    """JSON lists back to the tuples scikit-learn parameters were given as."""
    if isinstance(value, list):
        return tuple(_tuples(v) for v in value)
    if isinstance(value, dict):
        return {k: _tuples(v) for k, v in value.items()}
    return value


def _array(value: Any, key: str, arrays: dict) -> dict:
    arr = np.asarray(value)
    if arr.dtype.kind == "O":
        raise ValidationError(key, "a numeric or string array", "an object array")
    arrays[key] = arr
    return {"array": key}


# --------------------------------------------------------------------------- state out
def _plugin_name(detector) -> str:
    found = plugins.name_of(detector, ("detector",))
    if found is None:
        raise ValidationError("detector", "an instance of a class registered in "
                              "bcicore.plugins under kind 'detector'",
                              type(detector).__name__)
    return found[1]


def _learned_state(obj, prefix: str, arrays: dict) -> dict:
    """Learned attributes (trailing ``_``) of a scikit-learn style detector."""

    out: dict[str, dict] = {}
    items = dict(vars(obj))
    if "_classes" in items:
        items["classes_"] = items.pop("_classes")
    for key, value in sorted(items.items()):
        if key.startswith("_") or not key.endswith("_"):
            continue
        where = f"{type(obj).__name__}.{key}"
        if isinstance(value, np.ndarray) and value.dtype.kind == "O" and value.ndim == 1:
            # labels with rest as None (bcicore.protocols): plain JSON values, not npz
            out[key] = {"objects": _plain(value.tolist(), where)}
        elif isinstance(value, np.ndarray):
            out[key] = _array(value, prefix + key, arrays)
        elif isinstance(value, RestThreshold):
            out[key] = {"rest": _plain(value.to_dict(), where)}
        elif isinstance(value, StreamingDetector):
            out[key] = {"detector": _detector_state(value, f"{prefix}{key}.", arrays)}
        else:
            out[key] = {"value": _plain(value, where)}
    return out


def _detector_state(detector, prefix: str, arrays: dict) -> dict:
    name = _plugin_name(detector)
    if name != _P300 and callable(getattr(detector, "to_dict", None)) \
            and callable(getattr(type(detector), "from_dict", None)):
        return {"plugin": name, "dict": _plain(detector.to_dict(), "to_dict()")}
    if name == _P300:
        return {"plugin": name, "params": _p300_params(detector),
                "classifier": _classifier_state(detector.classifier, prefix + "c.", arrays)}
    if not hasattr(detector, "get_params"):
        raise ValidationError("detector", "a scikit-learn style detector (get_params) or "
                              "one with to_dict()/from_dict()", type(detector).__name__)
    return {"plugin": name,
            "params": _plain(detector.get_params(deep=False), "detector parameters"),
            "learned": _learned_state(detector, prefix, arrays)}


def _p300_params(detector) -> dict:
    return _plain({"grid": [list(row) for row in detector.grid.labels],
                   "sfreq": detector.sfreq, "tmin": detector.tmin, "tmax": detector.tmax,
                   "n_repetitions": detector.n_repetitions,
                   "threshold": detector.threshold, "on_bad": detector.on_bad,
                   "carry": int(getattr(detector, "carry", 0))},
                  "P300StreamDetector")


def _classifier_state(clf, prefix: str, arrays: dict) -> dict:
    if isinstance(clf, CalibratedP300):
        return {"wrapper": "calibrated", "state": clf.to_state(prefix, arrays)}
    found = plugins.name_of(clf, ("classifier",))
    if found is None or not callable(getattr(clf, "to_state", None)):
        raise ValidationError("detector.classifier", "a fitted classifier registered in "
                              "bcicore.plugins (kind 'classifier') or a CalibratedP300",
                              type(clf).__name__)
    return {"plugin": f"classifier:{found[1]}", "state": clf.to_state(prefix, arrays)}


def _classes_of(detector) -> list:
    try:
        classes = detector.classes_
    except AttributeError:
        raise ValidationError("detector", "a fitted detector (classes_)",
                              type(detector).__name__) from None
    return _plain(list(np.asarray(classes).tolist() if isinstance(classes, np.ndarray)
                       else classes), "classes_")


def _n_channels(detector) -> int | None:
    return expected_channels(detector)


def save_decoder(detector, path, *, ch_names: Sequence[str], meta: dict | None = None
                 ) -> tuple[Path, Path]:
    """Store a fitted detector as ``path.json`` + ``path.npz`` (see the module docstring).

    Parameters
    ----------
    detector : StreamDetector
        A fitted detector of a registered plugin (``ssvep-welch``, ``ssvep-tdcca``,
        ``ssvep-cca-lr``, ``ssvep-rest``, ``p300-stream`` or a third-party one with
        ``to_dict``/``from_dict``, :class:`bcicore.protocols.Persistent`).
    path : str or Path
        Base name; ``.json`` and ``.npz`` are put in its place (written atomically).
    ch_names : sequence of str
        The montage the detector was fitted on, in stream order.
    meta : dict, optional
        JSON-ready information kept with the decoder (calibration, accuracy, ...).

    Returns
    -------
    json_path, npz_path : Path
    """
    import sklearn


    if isinstance(ch_names, str) or not ch_names \
            or not all(isinstance(n, str) and n for n in ch_names) \
            or len(set(ch_names)) != len(ch_names):
        raise ValidationError("ch_names", "the distinct channel names of the montage",
                              ch_names)
    names = list(ch_names)
    n = _n_channels(detector)
    if n is not None and n != len(names):
        raise ValidationError("ch_names", f"{n} names (the detector was fitted on {n} "
                              "channels)", len(names))
    sfreq = float(detector.sfreq)
    classes = _classes_of(detector)
    arrays: dict[str, np.ndarray] = {}
    state = _detector_state(detector, "", arrays)
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)  # type: ignore[arg-type]
    blob = buffer.getvalue()
    doc = {
        "format": FORMAT,
        "plugin": f"detector:{state['plugin']}",
        "sfreq": sfreq, "ch_names": names, "classes": classes,
        "state": state,
        "npz_sha256": hashlib.sha256(blob).hexdigest(),
        "created": _dt.datetime.now(_dt.UTC).isoformat(),
        "software": {"bcicore": __version__, "numpy": np.__version__,
                     "scikit-learn": sklearn.__version__,
                     "python": platform.python_version()},
        "meta": _plain(dict(meta or {}), "meta"),
    }
    base = Path(path)
    json_path, npz_path = base.with_suffix(".json"), base.with_suffix(".npz")
    for target, data in ((npz_path, blob), (json_path,
                                             json.dumps(doc, indent=1).encode("utf-8"))):
        tmp = target.with_name(f".{target.name}.tmp")
        try:
            with open(tmp, "wb") as fh:
                fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, target)
        except OSError as exc:
            raise ValidationError("path", "a writable location",
                                  f"{target} ({type(exc).__name__}: {exc})") from None
    return json_path, npz_path


# --------------------------------------------------------------------------- state in
def _factory(kind: str, name: str, where: str):
    try:
        return plugins.get_factory(kind, name)
    except PluginError as exc:
        raise DataFormatError(f"{where}: plugin {kind}:{name} is not registered "
                              f"({exc})") from None


def _get(doc: dict, key: str, kind, where: str):
    value = doc.get(key) if isinstance(doc, dict) else None
    if not isinstance(value, kind) or isinstance(value, bool) and kind is not bool:
        raise DataFormatError(f"{where}: field {key}: expected {getattr(kind, '__name__', kind)}"
                              f", got {type(value).__name__}")
    return value


def _restore_learned(obj, learned: dict, arrays: dict, where: str) -> None:
    for key, entry in learned.items():
        if not _ATTR.match(key) or not isinstance(entry, dict) or len(entry) != 1:
            raise DataFormatError(f"{where}: learned attribute {key!r} is not a stored "
                                  "learned state")
        kind, value = next(iter(entry.items()))
        if kind == "array":
            if value not in arrays:
                raise DataFormatError(f"{where}: array {value!r} missing from the .npz")
            value = arrays[value]
        elif kind == "rest":
            value = RestThreshold.from_dict(value)
        elif kind == "detector":
            value = _build(value, arrays, f"{where}.{key}")
        elif kind == "value":
            value = _tuples(value) if key == "classes_" else value
        elif kind == "objects":
            if not isinstance(value, list):
                raise DataFormatError(f"{where}: learned attribute {key!r}: expected a list")
            value = np.array(_tuples(value), dtype=object)
        else:
            raise DataFormatError(f"{where}: learned attribute {key!r} of unknown kind "
                                  f"{kind!r}")
        setattr(obj, key, value)


def _build(state: dict, arrays: dict, where: str):
    name = _get(state, "plugin", str, where)
    factory = _factory("detector", name, where)
    if "dict" in state:
        from_dict = getattr(factory, "from_dict", None)
        if not callable(from_dict):
            raise DataFormatError(f"{where}: plugin detector:{name} has no from_dict()")
        return from_dict(_get(state, "dict", dict, where))
    if "custom" in state:  # get_state()/from_state(): a development format, never released
        raise DataFormatError(f"{where}: written by a development version (get_state); "
                              "save the detector again (to_dict/from_dict)")
    params = _get(state, "params", dict, where)
    if name == _P300:

        clf = _build_classifier(_get(state, "classifier", dict, where), arrays, where)
        p = dict(params)
        grid = CommandGrid(p.pop("grid"))
        return factory(classifier=clf, grid=grid, **p)
    det = factory(**{**ADDED_PARAMS.get(name, {}), **_tuples(params)})
    _restore_learned(det, _get(state, "learned", dict, where), arrays, where)
    if hasattr(det, "reset"):
        det.reset()
    return det


def _build_classifier(state: dict, arrays: dict, where: str):
    inner = _get(state, "state", dict, where)
    if state.get("wrapper") == "calibrated":
        return CalibratedP300.from_state(inner, arrays, where)
    plugin = _get(state, "plugin", str, where)
    kind, _, name = plugin.partition(":")
    if kind != "classifier" or not name:
        raise DataFormatError(f"{where}: field classifier.plugin: expected "
                              f"'classifier:NAME', got {plugin!r}")
    from_state = getattr(_factory(kind, name, where), "from_state", None)
    if not callable(from_state):
        raise DataFormatError(f"{where}: classifier plugin {name!r} cannot be rebuilt")
    return from_state(inner, arrays, where)


def _probe(detector, n_channels: int, classes: list, where: str) -> None:
    """Run a copy on noise: a rebuilt detector that cannot decide is refused now."""
    trial = copy.deepcopy(detector)
    clf = getattr(trial, "classifier", None)
    if clf is not None and hasattr(trial, "n_times"):  # P300: score two noise epochs
        x = np.random.default_rng(0).standard_normal((2, n_channels, trial.n_times)) * 1e-5
        scores = np.asarray(trial.score_epochs(x), dtype=np.float64)
        if scores.shape != (2,) or not np.all(np.isfinite(scores)):
            raise DataFormatError(f"{where}: the classifier scores noise epochs as "
                                  f"{scores.shape} values, not one finite score each")
        return
    rng = np.random.default_rng(0)
    sfreq = float(trial.sfreq)
    step = max(1, int(sfreq / 4))
    decisions: list = []
    for _ in range(int(60 * sfreq / step)):  # up to a minute of noise
        decisions += trial.update(rng.standard_normal((n_channels, step)) * 1e-5)
        if decisions:
            break
    if not decisions:
        raise DataFormatError(f"{where}: the detector made no decision from 60 s of signal")
    scores = np.asarray(decisions[0].scores)
    if scores.shape != (len(classes),):
        raise DataFormatError(f"{where}: decisions carry {scores.shape} scores, expected "
                              f"one per class ({len(classes)})")


def load_decoder(path, source=None, *, sfreq: float | None = None,
                 ch_names: Sequence[str] | None = None) -> SavedDecoder:
    """Load a decoder saved by :func:`save_decoder`, checked and ready to run.

    Parameters
    ----------
    path : str or Path
        Base name (``.json`` / ``.npz`` beside it; either suffix may be given).
    source : Source, optional
        The live stream: its ``sfreq`` and ``ch_names`` must be the decoder's.
    sfreq, ch_names : optional
        Check against these instead of (or besides) a source.

    Raises
    ------
    DataNotFoundError
        A file of the pair is missing.
    DataFormatError
        Not a saved decoder, a corrupt or mismatched pair, or state that does not run.
    ValidationError
        The stream's sampling rate or montage is not the decoder's.
    """
    base = Path(path)
    if base.suffix in (".json", ".npz"):
        base = base.with_suffix("")
    json_path, npz_path = base.with_suffix(".json"), base.with_suffix(".npz")
    where = str(json_path)
    try:
        text = json_path.read_bytes()
        blob = npz_path.read_bytes()
    except FileNotFoundError as exc:
        raise DataNotFoundError(f"path: {exc.filename} does not exist") from None
    except OSError as exc:
        raise DataFormatError(f"{base}: cannot be read ({exc})") from None
    try:
        doc = json.loads(text.decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise DataFormatError(f"{where}: not a saved bcicore decoder (not JSON: {exc})") \
            from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        got = doc.get("format") if isinstance(doc, dict) else type(doc).__name__
        raise DataFormatError(f"{where}: field format: expected {FORMAT!r}, got {got!r}")
    digest = _get(doc, "npz_sha256", str, where)
    if hashlib.sha256(blob).hexdigest() != digest:
        raise DataFormatError(f"{npz_path}: its checksum is not the one saved in {where} "
                              "(a corrupt or another decoder's .npz)")
    try:
        with np.load(io.BytesIO(blob), allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
    except (ValueError, OSError, EOFError) as exc:
        raise DataFormatError(f"{npz_path}: not a plain-array .npz ({exc})") from None
    plugin = _get(doc, "plugin", str, where)
    kind, _, name = plugin.partition(":")
    state = _get(doc, "state", dict, where)
    if kind != "detector" or state.get("plugin") != name:
        raise DataFormatError(f"{where}: field plugin: expected 'detector:NAME' matching "
                              f"the state, got {plugin!r}")
    saved_sfreq = _get(doc, "sfreq", float | int, where)
    names = _get(doc, "ch_names", list, where)
    classes = _get(doc, "classes", list, where)
    if not names or not all(isinstance(n, str) for n in names):
        raise DataFormatError(f"{where}: field ch_names: expected channel names, got "
                              f"{names!r}")
    try:
        detector = _build(state, arrays, where)
    except BcicoreError as exc:
        if isinstance(exc, DataFormatError):
            raise
        raise DataFormatError(f"{where}: the stored state does not rebuild ({exc})") \
            from None
    except (TypeError, ValueError, KeyError, IndexError, AttributeError) as exc:
        raise DataFormatError(f"{where}: the stored state does not rebuild "
                              f"({type(exc).__name__}: {exc})") from None
    if not math.isclose(float(detector.sfreq), float(saved_sfreq)):
        raise DataFormatError(f"{where}: field sfreq {saved_sfreq} is not the detector's "
                              f"{detector.sfreq}")
    if _classes_of(detector) != classes:
        raise DataFormatError(f"{where}: field classes {classes} is not the detector's "
                              f"{_classes_of(detector)}")
    n = _n_channels(detector)
    if n is not None and n != len(names):
        raise DataFormatError(f"{where}: {len(names)} channel names for a detector of "
                              f"{n} channels")
    try:
        _probe(detector, len(names), classes, where)
    except DataFormatError:
        raise
    except Exception as exc:  # any failure of the rebuilt model is the file's fault
        raise DataFormatError(f"{where}: the rebuilt detector does not run "
                              f"({type(exc).__name__}: {exc})") from None
    meta, software = doc.get("meta"), doc.get("software")
    saved = SavedDecoder(detector=detector, plugin=plugin, sfreq=float(saved_sfreq),
                         ch_names=list(names), classes=classes,
                         meta=meta if isinstance(meta, dict) else {},
                         created=str(doc.get("created", "")),
                         software=software if isinstance(software, dict) else {})
    if source is not None or sfreq is not None or ch_names is not None:
        check_stream(saved, source, sfreq=sfreq, ch_names=ch_names)
    return saved


def check_stream(saved: SavedDecoder, source=None, *, sfreq: float | None = None,
                 ch_names: Sequence[str] | None = None) -> None:
    """Raise :class:`~bcicore.errors.ValidationError` unless the stream (``source``, or
    ``sfreq`` / ``ch_names``) has the decoder's sampling rate and montage, in order."""
    desc = ""
    if source is not None:
        sfreq = float(source.sfreq) if sfreq is None else sfreq
        ch_names = list(source.ch_names) if ch_names is None else ch_names
        desc = f" from stream {getattr(source, 'description', None) or source!r}"
    if sfreq is not None and not math.isclose(float(sfreq), saved.sfreq, rel_tol=1e-9):
        raise ValidationError("source", f"a stream at {saved.sfreq:g} Hz, the rate decoder "
                              f"{saved.plugin} was fitted at", f"{float(sfreq):g} Hz{desc}")
    if ch_names is not None:
        got = list(ch_names)
        if got != saved.ch_names:
            if sorted(got) == sorted(saved.ch_names):
                actual = f"the same channels in another order {got}{desc}"
            else:
                missing = [c for c in saved.ch_names if c not in got]
                extra = [c for c in got if c not in saved.ch_names]
                actual = f"{got}{desc} (missing {missing}, not in the montage {extra})"
            raise ValidationError("source", f"the montage decoder {saved.plugin} was "
                                  f"fitted on, in this order: {saved.ch_names}", actual)


# --------------------------------------------------------------------------- policies
_POLICY_LEARNED = ("classes_", "rest_index_", "calibration_", "rest_peak_", "target_peak_")


def save_policy(policy, path, *, meta: dict | None = None) -> Path:
    """Store a fitted selection policy (plugin kind ``"selection"``) as one JSON file.

    The file holds the plugin name, its parameters, the operating point ``fit`` chose
    (:meth:`~bcicore.stream.policies.BaseSelectionPolicy.operating_point`), the classes
    it keys on and its calibration score; :func:`load_policy` rebuilds it through the
    plugin registry.
    """
    found = plugins.name_of(policy, ("selection",))
    if found is None or not callable(getattr(policy, "operating_point", None)):
        raise ValidationError("policy", "a selection policy registered in bcicore.plugins",
                              type(policy).__name__)
    learned: dict[str, Any] = {}
    for name in _POLICY_LEARNED:
        if hasattr(policy, name):
            value = getattr(policy, name)
            learned[name] = (np.asarray(value, dtype=object).tolist()
                             if isinstance(value, np.ndarray) else value)
    doc = {"format": POLICY_FORMAT, "plugin": f"selection:{found[1]}",
           "params": _plain(policy.get_params(), "policy"),
           "operating_point": _plain(policy.operating_point(), "operating_point"),
           "learned": _plain(learned, "learned"),
           "created": _dt.datetime.now(_dt.UTC).isoformat(),
           "software": {"bcicore": __version__}, "meta": _plain(dict(meta or {}), "meta")}
    target = Path(path).with_suffix(".json")
    tmp = target.with_name(f".{target.name}.tmp")
    try:
        tmp.write_text(json.dumps(doc, indent=1), encoding="utf-8")
        os.replace(tmp, target)
    except OSError as exc:
        raise ValidationError("path", "a writable location",
                              f"{target} ({type(exc).__name__}: {exc})") from None
    return target


def load_policy(path):
    """A selection policy saved by :func:`save_policy`, at its chosen operating point.

    Raises
    ------
    DataNotFoundError
        No such file.
    DataFormatError
        Not a saved policy, or one whose plugin or values do not build a policy.
    """
    target = Path(path).with_suffix(".json")
    where = str(target)
    if not target.is_file():
        raise DataNotFoundError(f"{where}: no saved selection policy there")
    try:
        doc = json.loads(target.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DataFormatError(f"{where}: not a saved policy ({exc})") from None
    if not isinstance(doc, dict) or doc.get("format") != POLICY_FORMAT:
        raise DataFormatError(f"{where}: not a saved policy (format "
                              f"{doc.get('format') if isinstance(doc, dict) else None!r}, "
                              f"expected {POLICY_FORMAT!r})")
    kind, _, name = str(doc.get("plugin", "")).partition(":")
    params, point, learned = doc.get("params"), doc.get("operating_point"), doc.get("learned")
    if kind != "selection" or not all(isinstance(v, dict) for v in (params, point, learned)):
        raise DataFormatError(f"{where}: a saved policy needs plugin 'selection:NAME', "
                              "params, operating_point and learned objects")
    try:
        policy = plugins.create("selection", name, **_tuples(params))
        policy.set_operating_point(point)
        for key, value in learned.items():
            if key not in _POLICY_LEARNED:
                raise DataFormatError(f"{where}: unknown learned value {key!r}")
            if key == "classes_":
                value = np.asarray(value, dtype=object if None in value else None)
            setattr(policy, key, value)
        policy.reset()
    except (PluginError, ValidationError, KeyError, TypeError, ValueError) as exc:
        raise DataFormatError(f"{where}: the saved policy does not build "
                              f"({type(exc).__name__}: {exc})") from None
    return policy
