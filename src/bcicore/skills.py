"""Persistent skill store: demonstrations and fitted models in one SQLite file.

The seed's users teach the robot a task over several days: every demonstration is kept,
the model is refitted when new ones arrive, and the running session reads the current
model while a retraining process writes the next one. :class:`SkillStore` keeps all of it
in one SQLite database (stdlib :mod:`sqlite3`) in WAL mode, so that

- every write (a demonstration, a model, a deletion) is one transaction: a crash or a
  ``kill -9`` in the middle leaves the previously committed content intact and readable;
- one writer and any number of readers, in threads or processes, may use the file at once
  (readers see the last committed state, never a half-written row);
- nothing is pickled: arrays are stored as raw little-endian bytes with dtype, shape and a
  checksum; models as the JSON of the learner's ``to_dict()``, rebuilt by the plugin
  registry (:mod:`bcicore.plugins`) or by the class's ``from_dict``.

The file is tagged with an SQLite ``application_id`` and a schema version
(``user_version``): a foreign or corrupt file raises :class:`SkillStoreError` naming it,
an older schema is migrated in one transaction, a newer one is refused.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import os
import sqlite3
import threading
import time as _time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import plugins
from ._skill_json import (
    MAX_LOAD_BYTES,
    MAX_STATE_BYTES,
    blob_checksum,
    dumps_checked,
    loads_checked,
    parse_demo_ids,
    read_header,
    retry_locked,
    stored_array,
)
from ._validation import check_int
from .errors import PluginError, SkillStoreError, ValidationError

__all__ = ["SkillStore", "Demonstration", "ModelRecord", "SCHEMA_VERSION", "APPLICATION_ID",
           "MAX_STATE_BYTES", "MAX_LOAD_BYTES"]

#: SQLite ``application_id`` of a bcicore skill store: the ASCII bytes "BCIS".
APPLICATION_ID = 0x42434953
#: Schema version written by this release (SQLite ``user_version``).
SCHEMA_VERSION = 2

_SQLITE_MAGIC = b"SQLite format 3\x00"

# Schema 1: one model per skill, no model history. Kept here because migration from it is
# part of the store's contract (and tested).
SCHEMA_V1 = """
CREATE TABLE store_info (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE skills (name TEXT PRIMARY KEY, created REAL NOT NULL,
                     meta TEXT NOT NULL DEFAULT '{}');
CREATE TABLE demonstrations (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    skill TEXT NOT NULL REFERENCES skills(name) ON DELETE CASCADE,
    created REAL NOT NULL, meta TEXT NOT NULL,
    x_dtype TEXT NOT NULL, x_shape TEXT NOT NULL, x BLOB NOT NULL,
    y_dtype TEXT NOT NULL, y_shape TEXT NOT NULL, y BLOB NOT NULL,
    checksum TEXT NOT NULL);
CREATE INDEX demonstrations_by_skill ON demonstrations(skill, id);
CREATE TABLE models (
    skill TEXT PRIMARY KEY REFERENCES skills(name) ON DELETE CASCADE,
    created REAL NOT NULL, class_path TEXT NOT NULL, plugin TEXT,
    state TEXT NOT NULL, meta TEXT NOT NULL);
"""

_MODELS_V2 = """
CREATE TABLE models (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    skill TEXT NOT NULL REFERENCES skills(name) ON DELETE CASCADE,
    version INTEGER NOT NULL, created REAL NOT NULL,
    class_path TEXT NOT NULL, plugin TEXT, state TEXT NOT NULL,
    demo_ids TEXT NOT NULL, meta TEXT NOT NULL,
    UNIQUE (skill, version));
"""

#: The current schema (version 2): every saved model is kept, numbered per skill.
SCHEMA = SCHEMA_V1[: SCHEMA_V1.index("CREATE TABLE models")] + _MODELS_V2.lstrip()

_TABLES = {
    "store_info": {"key", "value"},
    "skills": {"name", "created", "meta"},
    "demonstrations": {"id", "skill", "created", "meta", "x_dtype", "x_shape", "x",
                       "y_dtype", "y_shape", "y", "checksum"},
    "models": {"id", "skill", "version", "created", "class_path", "plugin", "state",
               "demo_ids", "meta"},
}


def _migrate_1_to_2(conn: sqlite3.Connection) -> None:
    conn.execute("ALTER TABLE models RENAME TO models_v1")
    conn.execute(_MODELS_V2)
    conn.execute(
        "INSERT INTO models (skill, version, created, class_path, plugin, state, demo_ids, "
        "meta) SELECT skill, 1, created, class_path, plugin, state, '[]', meta FROM models_v1"
    )
    conn.execute("DROP TABLE models_v1")
    _name_builtin_models(conn)


def _name_builtin_models(conn: sqlite3.Connection) -> None:
    """Give models saved without a plugin name the built-in name of their class path.

    Only string comparison with :data:`bcicore.plugins.BUILTINS`: nothing is imported.
    """
    for kind in MODEL_KINDS:
        for name, target in plugins.BUILTINS.get(kind, {}).items():
            conn.execute("UPDATE models SET plugin = ? WHERE plugin IS NULL AND "
                         "class_path = ?", (f"{kind}:{name}", target))


#: from-version -> function bringing a connection (inside a transaction) to from + 1.
_MIGRATIONS = {1: _migrate_1_to_2}


def _check_skill(skill: Any) -> str:
    if not isinstance(skill, str) or not skill.strip() or len(skill) > 200:
        raise ValidationError("skill", "a non-empty name of at most 200 characters", skill)
    return skill


@dataclass(frozen=True, eq=False)
class Demonstration:
    """One stored demonstration of a skill.

    Attributes
    ----------
    id : int
        Store-wide id, increasing in the order demonstrations were added.
    skill : str
    X, Y : ndarray
        Inputs and targets exactly as given (same dtype and shape), e.g. positions and
        headings, or times and trajectory samples.
    meta : dict
        ``time`` (Unix seconds), ``day`` (local ISO date), ``source`` and any other
        keyword given to :meth:`SkillStore.add_demonstration`.
    created : float
        Unix time of the commit.
    """

    id: int
    skill: str
    X: np.ndarray = field(repr=False)
    Y: np.ndarray = field(repr=False)
    meta: dict[str, Any]
    created: float


@dataclass(frozen=True)
class ModelRecord:
    """What is known about a saved model without rebuilding it."""

    skill: str
    version: int
    created: float
    class_path: str
    plugin: str | None
    demo_ids: tuple[int, ...]
    meta: dict[str, Any]


#: Plugin kinds whose models a skill store saves and rebuilds.
MODEL_KINDS = ("regressor", "trajectory", "skill")


def _plugin_of(model: Any) -> str | None:
    """``"kind:name"`` under which the model's class is registered, if any."""
    found = plugins.name_of(model, MODEL_KINDS)
    return None if found is None else f"{found[0]}:{found[1]}"



class SkillStore:
    """Skills, their demonstrations and fitted models in one SQLite file.

    Parameters
    ----------
    path : str or path-like
        The store file; created if absent (its directory must exist). ``":memory:"``
        gives a private in-memory store (tests).
    timeout : float
        Seconds to wait for another process's write transaction before giving up.
    max_state_bytes : int
        Largest model state (JSON) saved or read, in bytes; a larger stored state is
        refused from its size alone, before it is read.
    max_load_bytes : int
        Largest memory a model's rebuild may need, as its plugin's ``load_nbytes(state)``
        declares it from the state's sizes (a GP of n points needs about 32 n^2 bytes); a
        crafted small state that would allocate more is refused before allocating.

    Raises
    ------
    ValidationError
        If the directory of ``path`` does not exist or ``path`` is a directory.
    SkillStoreError
        If the file is not an SQLite database, is an SQLite database of another
        application, is corrupt, or has a schema version this release cannot read.

    Examples
    --------
    >>> store = SkillStore(":memory:")
    >>> demo_id = store.add_demonstration("door", [[0.0, 0.0], [1.0, 0.5]], [0.1, 0.2],
    ...                                   source="simulated", day="2026-12-14")
    >>> [d.id for d in store.demonstrations("door")], store.skills()
    ([1], ['door'])
    """

    def __init__(self, path: str | os.PathLike, timeout: float = 30.0, *,
                 max_state_bytes: int = MAX_STATE_BYTES, max_load_bytes: int = MAX_LOAD_BYTES):
        self.path = str(path)
        self._memory = self.path == ":memory:"
        if not self._memory:
            p = Path(path)
            if not p.parent.is_dir():
                raise ValidationError("path", "a file in an existing directory", self.path)
            if p.is_dir():
                raise ValidationError("path", "a file, not a directory", self.path)
            if p.exists() and p.stat().st_size > 0:
                with open(p, "rb") as fh:
                    head = fh.read(16)
                if head != _SQLITE_MAGIC:
                    raise SkillStoreError(
                        f"{self.path}: not a bcicore skill store (not an SQLite database; "
                        f"starts with {head[:8]!r})"
                    )
            if p.exists() and p.stat().st_size > 0:
                self._identify_read_only(p)
        self.max_state_bytes = int(check_int(max_state_bytes, "max_state_bytes", 1))
        self.max_load_bytes = int(check_int(max_load_bytes, "max_load_bytes", 1))
        self._lock = threading.RLock()
        try:
            self._conn = sqlite3.connect(self.path, timeout=timeout, isolation_level=None,
                                         check_same_thread=False)
        except sqlite3.Error as exc:
            raise SkillStoreError(f"{self.path}: cannot open ({exc})") from exc
        try:
            self._open()
        except BaseException:
            self._conn.close()
            raise

    # ------------------------------------------------------------------ opening
    def _identify_read_only(self, p: Path) -> None:
        """Refuse a foreign or newer SQLite file through a read-only connection: the
        switch to WAL rewrites the header, so a refused file stays byte-identical."""
        try:
            ro = sqlite3.connect(f"{p.resolve().as_uri()}?mode=ro", uri=True)
        except sqlite3.Error as exc:
            raise self._fail("cannot open read-only to identify it", exc) from exc
        try:
            ro.isolation_level = None
            app_id, version, tables = retry_locked(lambda: read_header(ro))
        except sqlite3.DatabaseError as exc:
            raise self._fail("not a readable bcicore skill store", exc) from exc
        finally:
            ro.close()
        if app_id != APPLICATION_ID and not (app_id == 0 and not tables):
            raise self._fail(
                f"not a bcicore skill store: an SQLite database of another application "
                f"(application_id {app_id:#x}, tables {sorted(tables)}); left unchanged")
        if app_id == APPLICATION_ID and version > SCHEMA_VERSION:
            raise self._fail(
                f"written by a newer bcicore (schema version {version}; this release reads "
                f"up to {SCHEMA_VERSION}): upgrade bcicore to open it; left unchanged")

    def _fail(self, what: str, exc: Exception | None = None) -> SkillStoreError:
        return SkillStoreError(f"{self.path}: {what}" + (f" ({exc})" if exc else ""))

    def _open(self) -> None:
        conn = self._conn
        try:
            if not self._memory:
                mode = retry_locked(lambda: conn.execute("PRAGMA journal_mode=WAL")
                                     .fetchone()[0])
                if str(mode).lower() != "wal":
                    raise self._fail(f"cannot switch to WAL journal mode (got {mode!r})")
            conn.execute("PRAGMA synchronous=FULL")  # a committed demo survives power loss
            conn.execute("PRAGMA foreign_keys=ON")
            if self._check_header(write=False):
                # creating or migrating: re-check under the write lock, since another
                # process may be doing the same right now
                with self._write():
                    self._check_header(write=True)
            check = conn.execute("PRAGMA quick_check").fetchall()
            if check != [("ok",)]:
                raise self._fail(f"corrupt database: {'; '.join(r[0] for r in check[:3])}")
            self._check_layout()
        except sqlite3.DatabaseError as exc:
            raise self._fail("not a readable bcicore skill store", exc) from exc

    def _check_header(self, write: bool) -> bool:
        """Validate identity and version; create or migrate when ``write``.

        Returns whether the file needs creating or migrating (only when not ``write``).
        """
        app_id, version, tables = self._header()
        if app_id == 0 and not tables:
            if not write:
                return True
            self._create()
            app_id, version, tables = self._header()
        if app_id != APPLICATION_ID:
            raise self._fail(
                f"not a bcicore skill store: an SQLite database of another "
                f"application (application_id {app_id:#x}, tables {sorted(tables)})"
            )
        if version > SCHEMA_VERSION:
            raise self._fail(
                f"written by a newer bcicore (schema version {version}; this "
                f"release reads up to {SCHEMA_VERSION}): upgrade bcicore to open it"
            )
        if version < SCHEMA_VERSION:
            if not write:
                return True
            self._migrate(version)
        return False

    def _header(self) -> tuple[int, int, set[str]]:
        return read_header(self._conn)

    def _create(self) -> None:
        for statement in SCHEMA.split(";"):
            if statement.strip():
                self._conn.execute(statement)
        self._conn.executemany(
            "INSERT INTO store_info (key, value) VALUES (?, ?)",
            [("created", repr(_time.time())), ("created_by", "bcicore")],
        )
        self._conn.execute(f"PRAGMA application_id = {APPLICATION_ID}")
        self._conn.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")

    def _migrate(self, version: int) -> None:
        if version not in _MIGRATIONS:
            raise self._fail(
                f"schema version {version} cannot be migrated (this release migrates "
                f"versions {sorted(_MIGRATIONS)} to {SCHEMA_VERSION})"
            )
        while version < SCHEMA_VERSION:
            _MIGRATIONS[version](self._conn)
            version += 1
        self._conn.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")
        self._conn.execute("INSERT OR REPLACE INTO store_info (key, value) VALUES (?, ?)",
                           ("migrated", repr(_time.time())))

    def _check_layout(self) -> None:
        for table, columns in _TABLES.items():
            found = {r[1] for r in self._conn.execute(f"PRAGMA table_info({table})")}
            if not columns <= found:
                raise self._fail(
                    f"corrupt skill store: table {table!r} has columns {sorted(found)}, "
                    f"expected {sorted(columns)}"
                )

    @contextmanager
    def _write(self) -> Iterator[sqlite3.Connection]:
        """One write transaction; rolled back on any exception."""
        with self._lock:
            self._check_open()
            try:
                self._conn.execute("BEGIN IMMEDIATE")
            except sqlite3.OperationalError as exc:  # e.g. locked beyond the timeout
                raise self._fail("cannot start a write transaction", exc) from exc
            try:
                yield self._conn
            except BaseException as exc:
                if self._conn.in_transaction:
                    self._conn.execute("ROLLBACK")
                if isinstance(exc, sqlite3.DatabaseError):
                    raise self._fail("write failed, nothing was changed", exc) from exc
                raise
            try:
                self._conn.execute("COMMIT")
            except sqlite3.DatabaseError as exc:
                if self._conn.in_transaction:
                    self._conn.execute("ROLLBACK")
                raise self._fail("commit failed, nothing was changed", exc) from exc

    def _query(self, sql: str, params: Sequence[Any] = ()) -> list[tuple]:
        with self._lock:
            self._check_open()
            try:
                return self._conn.execute(sql, params).fetchall()
            except sqlite3.DatabaseError as exc:
                raise self._fail("read failed", exc) from exc

    def _check_open(self) -> None:
        if self._conn is None:
            raise ValidationError("store", "an open SkillStore", f"closed store {self.path}")

    def _known(self, skill: Any) -> str:
        skill = _check_skill(skill)
        if not self._query("SELECT 1 FROM skills WHERE name = ?", (skill,)):
            known = self.skills()
            shown = known if len(known) <= 20 else known[:20] + ["..."]
            raise ValidationError("skill", f"a stored skill, one of {shown}", skill)
        return skill

    # ------------------------------------------------------------------ skills
    def skills(self, with_model: bool = False) -> list[str]:
        """Names of the stored skills, in the order they were created.

        With ``with_model=True`` only those with a saved model: the learned tasks a menu
        offers (``HierarchicalMenu(tasks=store.skills(with_model=True))``).
        """
        if with_model:
            return [r[0] for r in self._query(
                "SELECT name FROM skills WHERE EXISTS (SELECT 1 FROM models "
                "WHERE models.skill = skills.name) ORDER BY created, name")]
        return [r[0] for r in self._query("SELECT name FROM skills ORDER BY created, name")]

    def delete(self, skill: str) -> None:
        """Delete a skill with all its demonstrations and models (one transaction)."""
        skill = self._known(skill)
        with self._write() as conn:
            conn.execute("DELETE FROM skills WHERE name = ?", (skill,))

    def __contains__(self, skill: object) -> bool:
        return isinstance(skill, str) and bool(
            self._query("SELECT 1 FROM skills WHERE name = ?", (skill,)))

    # ------------------------------------------------------------------ demonstrations
    def add_demonstration(self, skill: str, X: Any, Y: Any, **meta: Any) -> int:
        """Store one demonstration; returns its id.

        Parameters
        ----------
        skill : str
            Skill name; created on its first demonstration.
        X, Y : array-like
            Inputs and targets with the same number of rows (e.g. positions ``(n, 2)``
            and headings ``(n,)``). Numeric, finite.
        **meta
            JSON-serialisable metadata. ``time`` (Unix seconds, default now), ``day``
            (ISO date, default the local date of ``time``) and ``source`` (default None)
            are always present.

        Raises
        ------
        ValidationError
            Bad name, non-numeric or non-finite arrays, mismatched rows, meta that is not
            JSON; nothing is written.
        """
        skill = _check_skill(skill)
        x, y = stored_array(X, "X"), stored_array(Y, "Y")
        if x.shape[0] != y.shape[0]:
            raise ValidationError("Y", f"{x.shape[0]} rows like X", y.shape)
        t = meta.get("time", _time.time())
        if not isinstance(t, int | float) or not math.isfinite(t):
            raise ValidationError("time", "Unix time in seconds", t)
        full = {"time": float(t), "day": _dt.datetime.fromtimestamp(t).date().isoformat(),
                "source": None}
        full.update(meta)
        meta_json = dumps_checked(full, "meta")
        xb, yb = x.tobytes(), y.tobytes()
        with self._write() as conn:
            now = _time.time()
            conn.execute("INSERT OR IGNORE INTO skills (name, created) VALUES (?, ?)",
                         (skill, now))
            cur = conn.execute(
                "INSERT INTO demonstrations (skill, created, meta, x_dtype, x_shape, x, "
                "y_dtype, y_shape, y, checksum) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (skill, now, meta_json, x.dtype.str, json.dumps(list(x.shape)), xb,
                 y.dtype.str, json.dumps(list(y.shape)), yb, blob_checksum(xb, yb)),
            )
            return int(cur.lastrowid or 0)

    def demonstrations(self, skill: str) -> list[Demonstration]:
        """All demonstrations of ``skill``, oldest first."""
        skill = self._known(skill)
        rows = self._query(
            "SELECT id, created, meta, x_dtype, x_shape, x, y_dtype, y_shape, y, checksum "
            "FROM demonstrations WHERE skill = ? ORDER BY id", (skill,))
        return [self._demo(skill, row) for row in rows]

    def _demo(self, skill: str, row: tuple) -> Demonstration:
        demo_id, created, meta, xd, xs, xb, yd, ys, yb, checksum = row
        if blob_checksum(bytes(xb), bytes(yb)) != checksum:
            raise self._fail(f"demonstration {demo_id} of skill {skill!r} is corrupt "
                             f"(checksum mismatch)")
        try:
            X = np.frombuffer(xb, dtype=np.dtype(xd)).reshape(json.loads(xs)).copy()
            Y = np.frombuffer(yb, dtype=np.dtype(yd)).reshape(json.loads(ys)).copy()
        except (ValueError, TypeError, RecursionError) as exc:
            raise self._fail(f"demonstration {demo_id} of skill {skill!r} is corrupt",
                             exc) from exc
        try:
            meta_dict = loads_checked(meta, "metadata")
        except SkillStoreError as exc:
            raise self._fail(f"demonstration {demo_id} of skill {skill!r}: {exc}") from None
        return Demonstration(int(demo_id), skill, X, Y, meta_dict, float(created))

    def delete_demonstration(self, demo_id: int) -> None:
        """Delete one demonstration (e.g. a demonstration saved by mistake)."""
        if isinstance(demo_id, bool) or not isinstance(demo_id, int | np.integer):
            raise ValidationError("demo_id", "an integer id", demo_id)
        with self._write() as conn:
            cur = conn.execute("DELETE FROM demonstrations WHERE id = ?", (int(demo_id),))
            if cur.rowcount != 1:
                raise ValidationError("demo_id", "the id of a stored demonstration", demo_id)

    def n_demonstrations(self, skill: str) -> int:
        """Number of stored demonstrations of ``skill``."""
        skill = self._known(skill)
        return int(self._query("SELECT COUNT(*) FROM demonstrations WHERE skill = ?",
                               (skill,))[0][0])

    # ------------------------------------------------------------------ models
    def save_model(self, skill: str, model: Any, demo_ids: Sequence[int] | None = None,
                   **meta: Any) -> int:
        """Store a fitted model of ``skill`` as its newest version; returns the version.

        Parameters
        ----------
        skill : str
            Skill name (created if absent).
        model : object
            A fitted learner with ``to_dict()`` (JSON-serialisable; numpy arrays are
            allowed and stored exactly) whose class is registered in
            :mod:`bcicore.plugins` (kind ``regressor``, ``trajectory`` or ``skill``) and
            has a ``from_dict`` classmethod. The plugin name is what :meth:`load_model`
            rebuilds it from: opening a store never imports a module the file names.
        demo_ids : sequence of int, optional
            The demonstrations it was fitted on (default: all stored ones of the skill).
        **meta
            JSON-serialisable notes (score, hyper-parameters...).
        """
        skill = _check_skill(skill)
        to_dict = getattr(model, "to_dict", None)
        if not callable(to_dict):
            raise ValidationError("model", "a fitted learner with to_dict()",
                                  type(model).__name__)
        cls = type(model)
        class_path = f"{cls.__module__}:{cls.__qualname__}"
        if not callable(getattr(cls, "from_dict", None)):
            raise ValidationError("model", "a class with a from_dict() classmethod",
                                  class_path)
        plugin = _plugin_of(model)
        if plugin is None:
            raise ValidationError(
                "model", f"an instance of a class registered in bcicore.plugins under one "
                f"of the kinds {list(MODEL_KINDS)} (plugins.register(kind, name, cls))",
                class_path)
        state = dumps_checked(to_dict(), "model.to_dict()")
        if len(state) > self.max_state_bytes:
            raise ValidationError("model", f"a state of at most max_state_bytes="
                                  f"{self.max_state_bytes} bytes", f"{len(state)} bytes")
        meta_json = dumps_checked(meta, "meta")
        with self._write() as conn:
            now = _time.time()
            conn.execute("INSERT OR IGNORE INTO skills (name, created) VALUES (?, ?)",
                         (skill, now))
            if demo_ids is None:
                ids = [r[0] for r in conn.execute(
                    "SELECT id FROM demonstrations WHERE skill = ? ORDER BY id", (skill,))]
            else:
                ids = [int(i) for i in demo_ids]
                found = {r[0] for r in conn.execute(
                    "SELECT id FROM demonstrations WHERE skill = ?", (skill,))}
                missing = sorted(set(ids) - found)
                if missing:
                    raise ValidationError("demo_ids", f"ids of demonstrations of {skill!r}",
                                          missing)
            version = int(conn.execute(
                "SELECT COALESCE(MAX(version), 0) + 1 FROM models WHERE skill = ?",
                (skill,)).fetchone()[0])
            conn.execute(
                "INSERT INTO models (skill, version, created, class_path, plugin, state, "
                "demo_ids, meta) VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
                (skill, version, now, class_path, plugin, state, json.dumps(ids), meta_json),
            )
        return version

    def models(self, skill: str) -> list[ModelRecord]:
        """Every saved model version of ``skill``, oldest first (without rebuilding)."""
        skill = self._known(skill)
        rows = self._query(
            "SELECT version, created, class_path, plugin, demo_ids, meta FROM models "
            "WHERE skill = ? ORDER BY version", (skill,))
        try:
            return [ModelRecord(skill, int(v), float(c), cp, pl, parse_demo_ids(d),
                                loads_checked(m, "model metadata")) for v, c, cp, pl, d, m in rows]
        except SkillStoreError as exc:
            raise self._fail(f"skill {skill!r}: {exc}") from None

    def load_model(self, skill: str, version: int | None = None) -> Any:
        """Rebuild the newest (or the given ``version`` of the) model of ``skill``.

        The model is rebuilt only through the plugin name stored with it (its factory's
        ``from_dict``): the class path in the file is information, never imported, so a
        crafted file cannot make this import a module.

        Raises
        ------
        SkillStoreError
            No model saved, or the model cannot be rebuilt (the message says why).
        """
        skill = self._known(skill)
        if version is None:
            rows = self._query("SELECT version, class_path, plugin, length(state) FROM "
                               "models WHERE skill = ? ORDER BY version DESC LIMIT 1", (skill,))
        else:
            version = check_int(version, "version", 1)
            rows = self._query("SELECT version, class_path, plugin, length(state) FROM "
                               "models WHERE skill = ? AND version = ?", (skill, version))
        if not rows:
            versions = [m.version for m in self.models(skill)]
            raise SkillStoreError(
                f"{self.path}: skill {skill!r} has no saved model"
                + (f" version {version} (versions {versions})" if version is not None else "")
            )
        v, class_path, plugin, size = rows[0]
        where = f"{self.path}: model version {v} of skill {skill!r}"
        if size is None or int(size) > self.max_state_bytes:
            raise SkillStoreError(f"{where}: state of {size} bytes exceeds max_state_bytes="
                                  f"{self.max_state_bytes} (not read)")
        kind, sep, name = (plugin or "").partition(":")
        if not sep or kind not in MODEL_KINDS:
            raise SkillStoreError(f"{where} names no plugin of kind {list(MODEL_KINDS)} "
                                  f"(plugin {plugin!r}, class {class_path!r}); it cannot "
                                  "be rebuilt without importing code the file names")
        try:
            factory = plugins.get_factory(kind, name)
        except PluginError as exc:
            raise SkillStoreError(f"{where}: plugin {plugin!r} is not registered ({exc})"
                                  ) from None
        from_dict = getattr(factory, "from_dict", None)
        if not callable(from_dict):
            raise SkillStoreError(f"{where}: plugin {plugin!r} has no from_dict()")
        state = self._query("SELECT state FROM models WHERE skill = ? AND version = ?",
                            (skill, v))[0][0]
        try:
            data = loads_checked(state, "model state")
        except SkillStoreError as exc:
            raise SkillStoreError(f"{where}: {exc}") from None
        need = getattr(factory, "load_nbytes", None)
        if callable(need):  # what the rebuild will allocate, from the declared sizes
            try:
                nbytes = int(need(data))
            except Exception as exc:
                raise SkillStoreError(f"{where}: malformed state for plugin {plugin!r}: "
                                      f"{type(exc).__name__}: {exc}") from exc
            if nbytes > self.max_load_bytes:
                raise SkillStoreError(
                    f"{where}: rebuilding it needs about {nbytes / 2**20:.0f} MiB, more than "
                    f"max_load_bytes={self.max_load_bytes / 2**20:.0f} MiB (raise the cap "
                    "for a store you trust)")
        try:
            return from_dict(data)
        except Exception as exc:
            raise SkillStoreError(f"{where} cannot be rebuilt by plugin {plugin!r}: "
                                  f"{type(exc).__name__}: {exc}") from exc

    # ------------------------------------------------------------------ lifetime
    def close(self) -> None:
        """Close the connection (idempotent)."""
        with self._lock:
            if self._conn is not None:
                self._conn.close()
                self._conn = None  # type: ignore[assignment]

    def __enter__(self) -> SkillStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        if self._conn is None:
            return f"SkillStore({self.path!r}, closed)"
        return f"SkillStore({self.path!r}, skills={self.skills()})"
