"""Storage of fitted P300 models as JSON + npz (never pickle), shared by every model.

A model describes itself with :meth:`StoredModel.to_state` (JSON-ready values; its
arrays go to a dict under keys starting with a prefix, so a model can be stored inside
another one: an ensemble's members, a calibrated wrapper's classifier, a saved decoder)
and is rebuilt by :meth:`StoredModel.from_state`. On that one description sit
:meth:`~StoredModel.save`/:meth:`~StoredModel.load` (a ``.json`` + ``.npz`` pair) and
:meth:`~StoredModel.to_dict`/:meth:`~StoredModel.from_dict` (plain JSON, arrays inline:
the :class:`bcicore.protocols.Persistent` protocol every stored object follows).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .._validation import check_fitted
from ..errors import DataFormatError, DataNotFoundError, ValidationError

__all__ = ["StoredModel", "BinaryEpochTags", "to_jsonable", "learned_attributes",
           "restore_attributes", "write_model", "read_model"]


def to_jsonable(value, where: str):
    if isinstance(value, dict):
        return {k: to_jsonable(v, f"{where}.{k}") for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [to_jsonable(v, where) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    if value is None or isinstance(value, bool | int | float | str):
        return value
    raise ValidationError(where, "plain numbers, strings, lists (JSON)", type(value).__name__)


def learned_attributes(obj, prefix: str, arrays: dict) -> dict:
    """Learned attributes (trailing ``_``) as JSON entries; arrays go to ``arrays``."""
    out = {}
    for key, value in vars(obj).items():
        if not key.endswith("_") or key.startswith("_") or key == "steps_":
            continue
        if isinstance(value, np.ndarray):
            if value.dtype.kind == "O":
                value = value.astype(str) if all(isinstance(v, str) for v in value.flat) \
                    else value
            if value.dtype.kind == "O":
                raise ValidationError(key, "numeric or string arrays", "object array")
            arrays[prefix + key] = value
            out[key] = {"array": prefix + key}
        else:
            out[key] = {"value": to_jsonable(value, key)}
    return out


def restore_attributes(obj, attrs: dict, arrays: dict, where) -> None:
    for key, entry in attrs.items():
        if "array" in entry:
            if entry["array"] not in arrays:
                raise DataFormatError(f"{where}: array {entry['array']!r} missing from .npz")
            setattr(obj, key, arrays[entry["array"]])
        else:
            setattr(obj, key, entry["value"])


def write_model(path, meta: dict, arrays: dict) -> tuple[Path, Path]:
    base = Path(path)
    json_path, npz_path = base.with_suffix(".json"), base.with_suffix(".npz")
    json_path.write_text(json.dumps(meta, indent=1))
    np.savez(npz_path, **arrays)  # type: ignore[arg-type]
    return json_path, npz_path


def read_model(path, fmt: str) -> tuple[dict, dict, Path]:
    """(meta, arrays, json path) of a stored model of format ``fmt``; never unpickles."""
    base = Path(path)
    json_path, npz_path = base.with_suffix(".json"), base.with_suffix(".npz")
    try:
        meta = json.loads(json_path.read_text())
        arrays = dict(np.load(npz_path, allow_pickle=False))
    except FileNotFoundError as exc:
        raise DataNotFoundError(f"path: {exc.filename} does not exist") from None
    except (ValueError, OSError) as exc:
        raise DataFormatError(f"{base}: not a stored bcicore model ({exc})") from None
    if not isinstance(meta, dict) or meta.get("format") != fmt:
        got = meta.get("format") if isinstance(meta, dict) else meta
        raise DataFormatError(f"{json_path}: field format: expected {fmt!r}, got {got!r}")
    return meta, arrays, json_path


class BinaryEpochTags:
    """Tags of every P300 classifier: 3-D epochs only, target vs non-target."""

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()  # type: ignore[misc]
        tags.input_tags.three_d_array = True
        tags.input_tags.two_d_array = False
        tags.classifier_tags.multi_class = False
        return tags


class StoredModel(BinaryEpochTags):
    """``save``/``load`` as JSON + npz (no pickle) around ``to_state``/``from_state``."""

    _FORMAT = ""
    _FITTED = ""

    def to_state(self, prefix: str, arrays: dict) -> dict:
        """JSON-ready description of the fitted model; its arrays go to ``arrays`` under
        keys starting with ``prefix`` (so it can be stored inside another model's file)."""
        raise NotImplementedError

    @classmethod
    def from_state(cls, meta: dict, arrays: dict, where):
        """The model :meth:`to_state` described (``where`` names the file in errors)."""
        raise NotImplementedError

    def save(self, path) -> tuple[Path, Path]:
        """Store the fitted model as ``path.json`` (parameters, scalars) + ``path.npz``.

        Only plain arrays and JSON are written; :meth:`load` reads them back with
        ``allow_pickle=False``.
        """
        check_fitted(self, self._FITTED)
        arrays: dict[str, np.ndarray] = {}
        meta = {"format": self._FORMAT, **self.to_state("", arrays)}
        return write_model(path, meta, arrays)

    @classmethod
    def load(cls, path):
        """Rebuild a model written by :meth:`save` (same class)."""
        meta, arrays, json_path = read_model(path, cls._FORMAT)
        return cls.from_state(meta, arrays, json_path)

    def to_dict(self) -> dict:
        """The fitted model as plain JSON (:class:`bcicore.protocols.Persistent`): what
        :meth:`save` writes, its arrays inline (``inline_arrays``: dtype, shape, values)."""
        check_fitted(self, self._FITTED)
        arrays: dict[str, np.ndarray] = {}
        meta = {"format": self._FORMAT, **self.to_state("", arrays)}
        meta["inline_arrays"] = {k: {"dtype": np.asarray(a).dtype.str,
                                     "shape": list(np.shape(a)),
                                     "values": np.asarray(a).ravel().tolist()}
                                 for k, a in arrays.items()}
        return meta

    @classmethod
    def from_dict(cls, data: dict):
        """Rebuild a model from :meth:`to_dict` (same class)."""
        where = f"{cls.__name__}.from_dict"
        if not isinstance(data, dict) or data.get("format") != cls._FORMAT:
            got = data.get("format") if isinstance(data, dict) else type(data).__name__
            raise DataFormatError(f"{where}: field format: expected {cls._FORMAT!r}, "
                                  f"got {got!r}")
        meta = dict(data)
        try:
            arrays = {k: np.asarray(v["values"], dtype=np.dtype(v["dtype"])).reshape(
                v["shape"]) for k, v in meta.pop("inline_arrays", {}).items()}
        except (KeyError, TypeError, ValueError) as exc:
            raise DataFormatError(f"{where}: field inline_arrays: expected "
                                  f"{{key: {{dtype, shape, values}}}} ({exc})") from None
        return cls.from_state(meta, arrays, where)
