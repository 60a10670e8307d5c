"""Stored values of the skill store: JSON with exact numeric arrays, checked on the way back.

Nothing is pickled: arrays travel as base64 of their little-endian bytes with dtype and
shape, and every value read back is validated (declared sizes before any allocation);
anything malformed raises :class:`bcicore.errors.SkillStoreError`.
"""

from __future__ import annotations

import base64
import hashlib
import json
import math
import sqlite3
import time as _time
from typing import Any

import numpy as np

from .errors import SkillStoreError, ValidationError


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        arr = np.ascontiguousarray(obj)
        if arr.dtype.kind not in "biuf":
            raise TypeError(f"array of dtype {arr.dtype} is not storable")
        arr = arr.astype(arr.dtype.newbyteorder("<"), copy=False)
        return {"__ndarray__": base64.b64encode(arr.tobytes()).decode("ascii"),
                "dtype": arr.dtype.str, "shape": list(arr.shape)}
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, tuple | set | frozenset):
        return list(obj)
    raise TypeError(f"{type(obj).__name__} is not JSON serialisable")


def _json_hook(obj: dict) -> Any:
    if "__ndarray__" in obj and set(obj) == {"__ndarray__", "dtype", "shape"}:
        dtype = np.dtype(obj["dtype"])
        if dtype.kind not in "biuf" or not isinstance(obj["shape"], list) or not all(
                isinstance(n, int) and not isinstance(n, bool) and 0 <= n for n in obj["shape"]):
            raise ValueError(f"array of dtype {obj['dtype']!r} and shape {obj['shape']!r}")
        text = obj["__ndarray__"]
        # the declared size must match the payload before anything is decoded or shaped
        declared = math.prod(obj["shape"]) * dtype.itemsize
        if not isinstance(text, str) or declared != len(text) // 4 * 3 - text[-2:].count("="):
            raise ValueError(f"array payload does not match its declared shape "
                             f"{obj['shape']} x {dtype.itemsize} bytes")
        raw = base64.b64decode(text, validate=True)
        return np.frombuffer(raw, dtype=dtype).reshape(obj["shape"]).copy()
    return obj


def dumps_checked(obj: Any, argument: str) -> str:
    try:
        return json.dumps(obj, default=_json_default, sort_keys=True)
    except (TypeError, ValueError) as exc:
        raise ValidationError(argument, "JSON-serialisable values (numbers, str, lists, "
                              "dicts, numeric arrays)", str(exc)) from None


def loads_checked(text: str, what: str = "JSON") -> Any:
    """Stored JSON back as Python values; anything malformed is a :class:`SkillStoreError`
    (bad JSON, nesting deeper than the parser's stack, a bad array payload)."""
    try:
        return json.loads(text, object_hook=_json_hook)
    except (ValueError, TypeError, RecursionError, OverflowError, MemoryError) as exc:
        raise SkillStoreError(f"corrupt {what}: {type(exc).__name__}: {str(exc)[:200]}"
                              ) from None


def parse_demo_ids(text: str) -> tuple[int, ...]:
    ids = loads_checked(text, "demonstration ids")
    if not isinstance(ids, list) or not all(
            isinstance(i, int) and not isinstance(i, bool) for i in ids):
        raise SkillStoreError(f"corrupt demonstration ids: {str(ids)[:100]}")
    return tuple(ids)


#: Largest model state (JSON text) a store saves or reads, in bytes (64 MiB).
MAX_STATE_BYTES = 64 * 2**20
#: Largest memory a model's rebuild may declare it needs (``load_nbytes``), in bytes
#: (128 MiB: a GP of about 2000 points; a store of larger trusted models raises it).
MAX_LOAD_BYTES = 128 * 2**20


def stored_array(value: Any, argument: str) -> np.ndarray:
    try:
        arr = np.asarray(value)
    except Exception as exc:  # ragged lists and the like
        raise ValidationError(argument, "a numeric array", str(exc)) from None
    if arr.dtype.kind not in "biuf":
        raise ValidationError(argument, "a numeric array (bool, int or float)", arr.dtype)
    if arr.ndim == 0 or arr.shape[0] == 0:
        raise ValidationError(argument, "an array with at least one row", arr.shape)
    if arr.dtype.kind == "f" and not np.isfinite(arr).all():
        n_nan, n_inf = int(np.isnan(arr).sum()), int(np.isinf(arr).sum())
        raise ValidationError(argument, "finite values (no NaN or inf)",
                              f"{n_nan} NaN and {n_inf} inf in shape {arr.shape}")
    return np.ascontiguousarray(arr.astype(arr.dtype.newbyteorder("<"), copy=False))


def blob_checksum(x: bytes, y: bytes) -> str:
    return hashlib.blake2b(x + b"|" + y, digest_size=16).hexdigest()


def retry_locked(fn, attempts: int = 40, pause: float = 0.025):
    """``fn()``, again while SQLite says "database is locked" (for up to a second): the
    switch to WAL and a read-only look at a store another connection is creating can
    meet a lock the busy timeout does not wait for."""
    for attempt in range(attempts):
        try:
            return fn()
        except sqlite3.OperationalError as exc:
            if "locked" not in str(exc) or attempt == attempts - 1:
                raise
            _time.sleep(pause)
    raise AssertionError("unreachable")  # pragma: no cover


def read_header(conn: sqlite3.Connection) -> tuple[int, int, set[str]]:
    """``(application_id, user_version, tables)`` of an SQLite file in one read snapshot
    (three autocommit reads can see a store being created as tables without its tag);
    ``conn`` in autocommit mode (``isolation_level=None``)."""
    own = not conn.in_transaction
    if own:
        conn.execute("BEGIN")
    try:
        return (int(conn.execute("PRAGMA application_id").fetchone()[0]),
                int(conn.execute("PRAGMA user_version").fetchone()[0]),
                {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE "
                                            "type='table' AND name NOT LIKE 'sqlite_%'")})
    finally:
        if own:
            conn.execute("COMMIT")
