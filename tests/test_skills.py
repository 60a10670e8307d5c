"""Tests of the SQLite skill store: round trips, crash safety, concurrency, bad files."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from bcicore import plugins
from bcicore.errors import SkillStoreError, ValidationError
from bcicore.learners import GRNN
from bcicore.skills import APPLICATION_ID, SCHEMA_V1, SCHEMA_VERSION, SkillStore

REPO_SRC = str(Path(__file__).resolve().parents[1] / "src")


class MeanModel:
    """A tiny learner with the to_dict/from_dict contract (and a numpy array in its dict)."""

    def __init__(self, offset: float = 0.0):
        self.offset = offset

    def fit(self, X, y):
        self.mean_ = np.asarray(y, dtype=float).mean(axis=0) + self.offset
        return self

    def predict(self, X):
        return np.broadcast_to(self.mean_, (len(X),) + np.shape(self.mean_))

    def to_dict(self):
        return {"offset": self.offset, "mean_": np.atleast_1d(self.mean_)}

    @classmethod
    def from_dict(cls, data):
        model = cls(data["offset"])
        model.mean_ = data["mean_"]
        return model


plugins.register("regressor", "test-skills-mean", MeanModel, overwrite=True)


def make(k: int, n: int = 50):
    """Deterministic demonstration k: positions and headings."""
    t = np.linspace(0, 1, n)
    X = np.column_stack([t + k, np.sin(t * (k + 1))])
    return X, np.cos(X[:, 0]) + 0.01 * k


# ------------------------------------------------------------------------- round trips
def test_demonstrations_round_trip_exactly_with_meta(tmp_path):
    path = tmp_path / "skills.db"
    with SkillStore(path) as store:
        ids = []
        for k in range(3):
            X, Y = make(k)
            ids.append(store.add_demonstration("door", X, Y, source="sim", day=f"d{k}"))
        i32 = store.add_demonstration("wave", np.arange(6, dtype=np.int32).reshape(3, 2),
                                      np.ones((3, 4), dtype=np.float32), time=0.0)
    assert ids == sorted(ids) and len(set(ids)) == 3
    with SkillStore(path) as store:  # reopen: everything is there, bit for bit
        assert store.skills() == ["door", "wave"]
        demos = store.demonstrations("door")
        assert [d.id for d in demos] == ids
        for k, d in enumerate(demos):
            X, Y = make(k)
            np.testing.assert_array_equal(d.X, X)
            np.testing.assert_array_equal(d.Y, Y)
            assert d.meta["source"] == "sim" and d.meta["day"] == f"d{k}"
            assert abs(d.meta["time"] - time.time()) < 3600
        (w,) = store.demonstrations("wave")
        assert w.id == i32 and w.X.dtype == np.int32 and w.Y.dtype == np.float32
        assert w.Y.shape == (3, 4) and w.meta["time"] == 0.0 and w.meta["source"] is None
        assert store.n_demonstrations("door") == 3 and "door" in store and "x" not in store


def test_models_keep_history_and_rebuild_through_their_plugin():
    store = SkillStore(":memory:")
    for k in range(2):
        store.add_demonstration("door", *make(k))
    m1 = MeanModel(0.5).fit(*make(0))
    assert store.save_model("door", m1, score=0.7) == 1
    m2 = MeanModel(0.0).fit(*make(1))
    assert store.save_model("door", m2, demo_ids=[2]) == 2
    loaded = store.load_model("door")
    assert isinstance(loaded, MeanModel) and loaded.offset == 0.0
    np.testing.assert_array_equal(loaded.mean_, np.atleast_1d(m2.mean_))
    assert store.load_model("door", version=1).offset == 0.5
    records = store.models("door")
    assert [(r.version, r.demo_ids) for r in records] == [(1, (1, 2)), (2, (2,))]
    assert records[0].meta == {"score": 0.7}
    assert records[0].plugin == "regressor:test-skills-mean"
    assert records[0].class_path.endswith(":MeanModel")
    store.add_demonstration("wave", *make(3))
    assert store.skills() == ["door", "wave"] and store.skills(with_model=True) == ["door"]


def test_model_rebuilt_through_plugin_registry():
    class LocalModel(MeanModel):  # its class path (<locals>) is not importable
        pass

    plugins.register("regressor", "test-skills-local", LocalModel, overwrite=True)
    store = SkillStore(":memory:")
    store.save_model("door", LocalModel().fit(None, [1.0, 3.0]))
    assert store.models("door")[0].plugin == "regressor:test-skills-local"
    loaded = store.load_model("door")
    assert type(loaded) is LocalModel and loaded.mean_[0] == 2.0


class UnregisteredModel(MeanModel):
    """Has the to_dict/from_dict contract but no plugin name."""


def _craft_model_row(path, class_path: str, plugin: str | None) -> None:
    """Write a model row as an attacker would: straight into the SQLite file."""
    with SkillStore(path) as store:
        store.add_demonstration("door", *make(0))
        store.save_model("door", MeanModel().fit(*make(0)))
    conn = sqlite3.connect(path)
    with conn:
        conn.execute("UPDATE models SET class_path = ?, plugin = ?", (class_path, plugin))
    conn.close()


@pytest.mark.parametrize("plugin", [None, "", "os:system", "regressor:os.system",
                                    "skill:no-such-plugin"])
def test_crafted_store_never_imports_the_module_it_names(tmp_path, plugin):
    path = tmp_path / "crafted.db"
    _craft_model_row(path, "os:system", plugin)
    code = (
        "from bcicore.skills import SkillStore\n"
        "from bcicore.errors import SkillStoreError\n"
        f"store = SkillStore({str(path)!r})\n"
        "try:\n"
        "    store.load_model('door')\n"
        "except SkillStoreError as exc:\n"
        "    print('SkillStoreError', exc)\n"
    )
    # The class path names a module of our own making: loading must not import it.
    probe = tmp_path / "bcicore_crafted_probe.py"
    probe.write_text("import pathlib\npathlib.Path(__file__).with_suffix('.ran').touch()\n")
    conn = sqlite3.connect(path)
    with conn:
        conn.execute("UPDATE models SET class_path = ?", ("bcicore_crafted_probe:X",))
    conn.close()
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path)] + sys.path)}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, timeout=120)
    assert "SkillStoreError" in out.stdout, out.stdout + out.stderr
    assert not probe.with_suffix(".ran").exists()


def test_real_learners_round_trip_and_multi_day_refit_improves(tmp_path):
    import bcicore.learners as learners
    rng = np.random.default_rng(0)

    def heading(P):  # a smooth heading field over a 10 m x 10 m room (radians)
        return np.sin(P[:, 0] / 2.0) * np.cos(P[:, 1] / 3.0)

    def demo():
        start = rng.uniform(0, 10, 2)
        P = start + np.linspace(0, 1, 20)[:, None] * (np.array([5.0, 5.0]) - start)
        P = P + 0.05 * rng.standard_normal(P.shape)
        return P, heading(P) + 0.05 * rng.standard_normal(len(P))

    P_test = rng.uniform(0, 10, (200, 2))
    path = tmp_path / "multi_day.db"
    with SkillStore(path) as store:  # day 1
        for _ in range(2):
            store.add_demonstration("goal", *demo(), day="2026-12-14", source="sim")
        d = store.demonstrations("goal")
        gp = learners.GaussianProcess(length_scale=2.0).fit(
            np.concatenate([x.X for x in d]), np.concatenate([x.Y for x in d]))
        store.save_model("goal", gp)
        err1 = np.sqrt(np.mean((store.load_model("goal").predict(P_test) - heading(P_test))
                               ** 2))
    with SkillStore(path) as store:  # day 2: reopen, more demos, refit
        for _ in range(6):
            store.add_demonstration("goal", *demo(), day="2026-12-15", source="sim")
        d = store.demonstrations("goal")
        assert [x.meta["day"] for x in d] == ["2026-12-14"] * 2 + ["2026-12-15"] * 6
        gp2 = learners.GaussianProcess(length_scale=2.0).fit(
            np.concatenate([x.X for x in d]), np.concatenate([x.Y for x in d]))
        assert store.save_model("goal", gp2) == 2
    with SkillStore(path) as store:
        loaded = store.load_model("goal")
        assert store.models("goal")[-1].plugin == "regressor:gp"
        np.testing.assert_allclose(loaded.predict(P_test), gp2.predict(P_test), atol=1e-10)
        err2 = np.sqrt(np.mean((loaded.predict(P_test) - heading(P_test)) ** 2))
    assert err2 < err1
    # the GRNN too
    grnn = learners.GRNN().fit(*demo())
    store = SkillStore(":memory:")
    store.save_model("g", grnn)
    np.testing.assert_allclose(store.load_model("g").predict(P_test), grnn.predict(P_test),
                               atol=1e-12)


def test_delete_skill_and_demonstration():
    store = SkillStore(":memory:")
    a = store.add_demonstration("door", *make(0))
    store.add_demonstration("door", *make(1))
    store.add_demonstration("wave", *make(2))
    store.save_model("door", MeanModel().fit(*make(0)))
    store.delete_demonstration(a)
    assert [d.id for d in store.demonstrations("door")] == [2]
    store.delete("door")
    assert store.skills() == ["wave"]
    assert store._query("SELECT COUNT(*) FROM models")[0][0] == 0
    assert store._query("SELECT COUNT(*) FROM demonstrations")[0][0] == 1
    with pytest.raises(ValidationError, match="demo_id"):
        store.delete_demonstration(a)


# ------------------------------------------------------------------------- bad input
def test_bad_input_raises_and_touches_nothing(tmp_path):
    store = SkillStore(tmp_path / "s.db")
    store.add_demonstration("door", *make(0))
    store.save_model("door", MeanModel().fit(*make(0)))
    X, Y = make(1)
    Xnan = X.copy()
    Xnan[3, 1] = np.nan
    cases = [
        (ValidationError, "X: expected finite values", lambda: store.add_demonstration(
            "door", Xnan, Y)),
        (ValidationError, "Y: expected finite", lambda: store.add_demonstration(
            "new", X, np.full_like(Y, np.inf))),
        (ValidationError, "Y: expected 50 rows", lambda: store.add_demonstration(
            "door", X, Y[:-1])),
        (ValidationError, "X: expected a numeric array", lambda: store.add_demonstration(
            "door", [["a"]], [1])),
        (ValidationError, "at least one row", lambda: store.add_demonstration(
            "door", np.empty((0, 2)), np.empty(0))),
        (ValidationError, "skill", lambda: store.add_demonstration("", X, Y)),
        (ValidationError, "meta", lambda: store.add_demonstration("door", X, Y,
                                                                  source=object())),
        (ValidationError, "skill: expected a stored skill", lambda: store.demonstrations(
            "kitchen")),
        (ValidationError, "skill: expected a stored skill", lambda: store.load_model(
            "kitchen")),
        (ValidationError, "skill: expected a stored skill", lambda: store.delete("kitchen")),
        (ValidationError, "model: expected a fitted learner", lambda: store.save_model(
            "door", object())),
        (ValidationError, "registered in bcicore.plugins", lambda: store.save_model(
            "door", UnregisteredModel().fit(X, Y))),
        (ValidationError, "demo_ids", lambda: store.save_model(
            "door", MeanModel().fit(X, Y), demo_ids=[99])),
        (SkillStoreError, "version 7", lambda: store.load_model("door", version=7)),
    ]
    before = (store.skills(), [d.id for d in store.demonstrations("door")],
              [m.version for m in store.models("door")])
    for exc, match, call in cases:
        with pytest.raises(exc, match=match):
            call()
    after = (store.skills(), [d.id for d in store.demonstrations("door")],
             [m.version for m in store.models("door")])
    assert before == after
    store.add_demonstration("empty", X, Y)
    with pytest.raises(SkillStoreError, match="'empty' has no saved model"):
        store.load_model("empty")


def test_model_without_from_dict_is_refused_at_save():
    class NoFromDict:
        def to_dict(self):
            return {}

    with pytest.raises(ValidationError, match="from_dict"):
        SkillStore(":memory:").save_model("x", NoFromDict())


def test_path_in_missing_directory_or_a_directory(tmp_path):
    with pytest.raises(ValidationError, match="path: expected a file in an existing dir"):
        SkillStore(tmp_path / "nope" / "s.db")
    assert not (tmp_path / "nope").exists()
    with pytest.raises(ValidationError, match="not a directory"):
        SkillStore(tmp_path)


# ------------------------------------------------------------------------- bad files
@pytest.mark.parametrize("content", [b"hello, I am a text file\n" * 20,
                                     bytes(range(256)) * 16, b"\x00" * 4096])
def test_foreign_non_sqlite_file_raises_naming_it(tmp_path, content):
    path = tmp_path / "notes.txt"
    path.write_bytes(content)
    with pytest.raises(SkillStoreError, match="notes.txt: not a bcicore skill store"):
        SkillStore(path)
    assert path.read_bytes() == content  # untouched


def test_foreign_sqlite_database_raises_naming_it(tmp_path):
    path = tmp_path / "other_app.sqlite"
    conn = sqlite3.connect(path)
    conn.execute("CREATE TABLE users (id INTEGER, name TEXT)")
    conn.commit()
    conn.close()
    with pytest.raises(SkillStoreError, match="other_app.sqlite: not a bcicore skill store"
                       ".*another application.*users"):
        SkillStore(path)


def filled_store(path, n=20):
    with SkillStore(path) as store:
        for k in range(n):
            store.add_demonstration("door", *make(k, n=400))
    # closing the last connection checkpoints the WAL into the main file
    assert not Path(str(path) + "-wal").exists() or os.path.getsize(str(path) + "-wal") == 0


def test_truncated_store_raises_naming_it(tmp_path):
    path = tmp_path / "trunc.db"
    filled_store(path)
    size = path.stat().st_size
    with open(path, "r+b") as fh:
        fh.truncate(size // 2)
    with pytest.raises(SkillStoreError, match="trunc.db"):
        store = SkillStore(path)
        store.demonstrations("door")


def test_corrupted_bytes_are_detected(tmp_path):
    path = tmp_path / "bitrot.db"
    filled_store(path)
    raw = bytearray(path.read_bytes())
    X, _ = make(7, n=400)
    needle = X.astype("<f8").tobytes()[800:816]  # inside demonstration 8's X blob
    at = raw.find(needle)
    assert at > 0
    raw[at : at + 16] = b"\xff" * 16
    path.write_bytes(bytes(raw))
    with pytest.raises(SkillStoreError, match="bitrot.db.*demonstration 8 .*corrupt"):
        SkillStore(path).demonstrations("door")


def _raw_store(path, schema, version):
    conn = sqlite3.connect(path)
    conn.executescript(schema)
    conn.execute(f"PRAGMA application_id = {APPLICATION_ID}")
    conn.execute(f"PRAGMA user_version = {version}")
    conn.commit()
    return conn


def test_schema_v1_store_is_migrated(tmp_path):
    path = tmp_path / "v1.db"
    conn = _raw_store(path, SCHEMA_V1, 1)
    X, Y = make(0)
    conn.execute("INSERT INTO skills (name, created) VALUES ('door', 1.0)")
    store_tmp = SkillStore(":memory:")  # reuse the real encoding for the v1 rows
    store_tmp.add_demonstration("door", X, Y, source="v1")
    row = store_tmp._query("SELECT skill, created, meta, x_dtype, x_shape, x, y_dtype, "
                           "y_shape, y, checksum FROM demonstrations")[0]
    conn.execute("INSERT INTO demonstrations (skill, created, meta, x_dtype, x_shape, x, "
                 "y_dtype, y_shape, y, checksum) VALUES (?,?,?,?,?,?,?,?,?,?)", row)
    conn.execute("INSERT INTO models (skill, created, class_path, plugin, state, meta) "
                 "VALUES ('door', 2.0, ?, 'regressor:test-skills-mean', ?, '{}')",
                 (f"{MeanModel.__module__}:MeanModel",
                  json.dumps({"offset": 1.5, "mean_": [0.25]})))
    grnn = GRNN(spread=0.3).fit(X, Y)  # a v1 row without a plugin name: named in migration
    conn.execute("INSERT INTO skills (name, created) VALUES ('wave', 1.0)")
    conn.execute("INSERT INTO models (skill, created, class_path, plugin, state, meta) "
                 "VALUES ('wave', 2.0, 'bcicore.learners.grnn:GRNN', NULL, ?, '{}')",
                 (json.dumps(grnn.to_dict()),))
    conn.commit()
    conn.close()
    with SkillStore(path) as store:
        assert store.models("door")[0].version == 1
        model = store.load_model("door")
        assert model.offset == 1.5 and model.mean_ == [0.25]
        np.testing.assert_array_equal(store.demonstrations("door")[0].X, X)
        assert store.save_model("door", MeanModel().fit(X, Y)) == 2
        assert store.models("wave")[0].plugin == "regressor:grnn"
        np.testing.assert_allclose(store.load_model("wave").predict(X), grnn.predict(X))
    conn = sqlite3.connect(path)
    assert conn.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION
    conn.close()


@pytest.mark.parametrize("version, match", [(99, "newer bcicore .*schema version 99"),
                                            (0, "schema version 0 cannot be migrated")])
def test_unsupported_schema_versions_are_refused(tmp_path, version, match):
    path = tmp_path / f"v{version}.db"
    _raw_store(path, SCHEMA_V1, version).close()
    with pytest.raises(SkillStoreError, match=f"v{version}.db: .*{match}"):
        SkillStore(path)


# ------------------------------------------------------------------------- processes
CHILD = textwrap.dedent(
    """
    import sys, time
    import numpy as np
    sys.path.insert(0, {src!r})
    from bcicore.skills import SkillStore

    def make(k, n):
        rng = np.random.default_rng(k)
        return rng.standard_normal((n, 3)), rng.standard_normal(n)

    path, mode, n, stop = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
    store = SkillStore(path)
    if mode == "hang":
        for k in range(5):
            i = store.add_demonstration("walk", *make(k, n), k=k)
            print("COMMITTED", i, k, flush=True)
        state = {{"in_insert": False}}

        def trace(sql):
            if sql.startswith("INSERT INTO demonstrations"):
                state["in_insert"] = True

        def progress():
            if state["in_insert"] and store._conn.in_transaction:
                print("IN_TRANSACTION", flush=True)
                time.sleep(600)
            return 0

        store._conn.set_trace_callback(trace)
        store._conn.set_progress_handler(progress, 1)
        store.add_demonstration("walk", *make(5, n), k=5)
        print("NOT KILLED", flush=True)
    else:
        for k in range(stop):
            print("BEGIN", k, flush=True)
            i = store.add_demonstration("walk", *make(k, n), k=k)
            print("COMMITTED", i, k, flush=True)
            time.sleep(0.02 if mode == "paced" else 0.0)
    """
)


def _child_make(k, n):
    rng = np.random.default_rng(k)
    return rng.standard_normal((n, 3)), rng.standard_normal(n)


def _spawn(tmp_path, db, mode, n, stop=10**9):
    script = tmp_path / "child.py"
    script.write_text(CHILD.format(src=REPO_SRC))
    env = dict(os.environ, OMP_NUM_THREADS="1")
    return subprocess.Popen([sys.executable, str(script), str(db), mode, str(n), str(stop)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)


def _check_intact(db, committed, n):
    with SkillStore(db) as store:
        assert store._query("PRAGMA quick_check") == [("ok",)]
        demos = store.demonstrations("walk") if committed else []
        by_k = {d.meta["k"]: d for d in demos}
        for demo_id, k in committed:  # every committed demonstration, bit for bit
            d = by_k[k]
            assert d.id == demo_id
            X, Y = _child_make(k, n)
            np.testing.assert_array_equal(d.X, X)
            np.testing.assert_array_equal(d.Y, Y)
        # the store is still writable and readable
        new = store.add_demonstration("walk", *_child_make(1000, 10), k=1000)
        assert store.demonstrations("walk")[-1].id == new
    return demos


def test_kill_9_inside_add_demonstration_loses_nothing_committed(tmp_path):
    """A real subprocess SIGKILLed while inside the INSERT of add_demonstration."""
    db, n = tmp_path / "crash.db", 20_000
    proc = _spawn(tmp_path, db, "hang", n)
    committed = []
    try:
        for line in proc.stdout:
            words = line.split()
            if words[0] == "COMMITTED":
                committed.append((int(words[1]), int(words[2])))
            elif words[0] == "IN_TRANSACTION":
                break
        else:
            pytest.fail(f"child ended early: {proc.stderr.read()}")
        # the child holds an open write transaction right now: its write lock is taken
        probe = sqlite3.connect(db, timeout=0.0, isolation_level=None)
        with pytest.raises(sqlite3.OperationalError, match="locked"):
            probe.execute("BEGIN IMMEDIATE")
        probe.close()
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait(10)
    assert proc.returncode == -signal.SIGKILL
    assert len(committed) == 5
    demos = _check_intact(db, committed, n)
    assert sorted(d.meta["k"] for d in demos) == [0, 1, 2, 3, 4]  # the 6th never landed


def test_kill_9_at_random_moments_of_large_writes(tmp_path):
    """Large demonstrations (3.8 MB) spill to the WAL before commit; kill at random times."""
    db, n = tmp_path / "random_kill.db", 120_000
    rng = np.random.default_rng(1)
    all_committed: list[tuple[int, int]] = []
    for _round in range(2):
        proc = _spawn(tmp_path, db, "loop", n)
        committed, begun = [], -1
        try:
            target = 2 + int(rng.integers(0, 2))
            for line in proc.stdout:
                words = line.split()
                if words[0] == "COMMITTED":
                    committed.append((int(words[1]), int(words[2])))
                elif words[0] == "BEGIN":
                    begun = int(words[1])
                    if begun == target:
                        time.sleep(float(rng.uniform(0.0, 0.15)))
                        os.kill(proc.pid, signal.SIGKILL)
                        break
            else:
                pytest.fail(f"child ended early: {proc.stderr.read()}")
        finally:
            proc.kill()
            proc.wait(10)
            rest = proc.stdout.read().split("\n")
        committed += [(int(w[1]), int(w[2])) for w in (r.split() for r in rest)
                      if w and w[0] == "COMMITTED"]
        # earlier rounds' rows have keys k reused by this round: check this round only
        demos = _check_intact(db, committed, n)
        with SkillStore(db) as store:
            store.delete("walk")  # next round starts from an empty skill
        all_committed += committed
        assert len(demos) >= len(committed)
    assert len(all_committed) >= 4


def test_reader_and_writer_processes_at_once(tmp_path):
    """A session reads while another process keeps writing: never a partial row."""
    db, n = tmp_path / "shared.db", 5_000
    SkillStore(db).close()
    reader = SkillStore(db)
    proc = _spawn(tmp_path, db, "paced", n, stop=40)
    seen_counts = []
    try:
        while True:
            done = proc.poll() is not None
            if "walk" in reader:
                demos = reader.demonstrations("walk")  # verifies every checksum
                seen_counts.append(len(demos))
                for d in demos[-2:]:
                    X, Y = _child_make(d.meta["k"], n)
                    np.testing.assert_array_equal(d.X, X)
                    np.testing.assert_array_equal(d.Y, Y)
            if done:
                break
            time.sleep(0.005)
    finally:
        proc.kill()
        proc.wait(10)
    assert proc.returncode == 0, proc.stderr.read()
    assert seen_counts == sorted(seen_counts) and seen_counts[-1] == 40
    assert len(set(seen_counts)) > 5  # the reader really saw the store grow
    reader.close()


def test_concurrent_creation_and_open_during_a_write(tmp_path):
    import threading

    path = tmp_path / "race.db"
    errors, stores = [], []

    def open_store():
        try:
            stores.append(SkillStore(path))
        except Exception as exc:  # pragma: no cover - reported below
            errors.append(exc)

    threads = [threading.Thread(target=open_store) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(30)
    assert not errors and len(stores) == 4
    stores[0].add_demonstration("door", *make(0))
    assert [d.id for d in stores[3].demonstrations("door")] == [1]
    # another connection holds the write lock: opening and reading still work at once
    writer = sqlite3.connect(path, isolation_level=None)
    writer.execute("BEGIN IMMEDIATE")
    writer.execute("INSERT INTO skills (name, created) VALUES ('half', 0)")
    reader = SkillStore(path, timeout=1.0)  # would raise if opening needed the lock
    assert reader.skills() == ["door"]  # the uncommitted skill is invisible
    with pytest.raises(SkillStoreError, match="race.db: cannot start a write"):
        SkillStore(path, timeout=0.1).add_demonstration("door", *make(1))
    writer.execute("ROLLBACK")
    writer.close()
    for s in stores + [reader]:
        s.close()


# ---- safety: foreign files untouched, corrupt rows and crafted states refused (issue 19)

def test_foreign_sqlite_file_is_left_byte_identical(tmp_path):
    path = tmp_path / "other_app.sqlite"
    conn = sqlite3.connect(path)
    conn.execute("CREATE TABLE users (id INTEGER, name TEXT)")
    conn.execute("INSERT INTO users VALUES (1, 'ada')")
    conn.commit()
    conn.close()
    before = path.read_bytes()
    with pytest.raises(SkillStoreError, match="another application.*left unchanged"):
        SkillStore(path)
    assert path.read_bytes() == before  # not switched to WAL (header bytes 18-19 kept)
    assert not Path(str(path) + "-wal").exists()


def test_newer_store_is_refused_before_any_write(tmp_path):
    path = tmp_path / "newer.db"
    SkillStore(path).close()
    conn = sqlite3.connect(path)
    conn.execute("PRAGMA journal_mode=DELETE")
    conn.execute(f"PRAGMA user_version = {SCHEMA_VERSION + 1}")
    conn.commit()
    conn.close()
    before = path.read_bytes()
    with pytest.raises(SkillStoreError, match="newer bcicore"):
        SkillStore(path)
    assert path.read_bytes() == before


def _store_with_model(path):
    store = SkillStore(path)
    store.add_demonstration("door", *make(0, n=20))
    store.save_model("door", GRNN().fit(*make(0, n=20)))
    return store


@pytest.mark.parametrize(("column", "value"), [
    ("state", "{not json"), ("state", "[" * 100_000 + "]" * 100_000),
    ("state", '{"__ndarray__": "AAAA", "dtype": "<f8", "shape": [1000000]}'),
    ("state", '{"__ndarray__": "!!!!", "dtype": "<f8", "shape": [3]}'),
    ("state", '{"__ndarray__": "AAAA", "dtype": "|O", "shape": [1]}'),
    ("meta", "{broken"), ("demo_ids", "[1, 2"), ("demo_ids", '["a"]'),
    ("demo_ids", "[" * 100_000 + "]" * 100_000),
])
def test_corrupt_model_rows_raise_skill_store_errors(tmp_path, column, value):
    store = _store_with_model(tmp_path / "s.db")
    store._conn.execute(f"UPDATE models SET {column} = ?", (value,))
    with pytest.raises(SkillStoreError, match="s.db"):
        store.models("door") if column != "state" else store.load_model("door")
    store.close()


def test_corrupt_demonstration_metadata_raises_skill_store_error(tmp_path):
    store = _store_with_model(tmp_path / "s.db")
    store._conn.execute("UPDATE demonstrations SET meta = ?", ("[" * 100_000,))
    with pytest.raises(SkillStoreError, match="demonstration 1 of skill 'door'.*metadata"):
        store.demonstrations("door")
    store.close()


def test_crafted_small_gp_state_is_refused_before_allocating(tmp_path):
    """0.1 MB of state declaring n = 3000 points would need about 290 MB to rebuild."""
    from bcicore.learners import GaussianProcess

    store = SkillStore(tmp_path / "s.db")
    gp = GaussianProcess().fit(*make(0, n=20))
    store.save_model("door", gp)
    state = gp.to_dict()
    state["X"] = [[0, 0]] * 3000
    state["Y"] = [0] * 3000
    text = json.dumps(state)
    assert len(text) < 150_000
    store._conn.execute("UPDATE models SET state = ?", (text,))
    with pytest.raises(SkillStoreError, match="MiB.*max_load_bytes"):
        store.load_model("door")
    assert GaussianProcess.load_nbytes(state) > store.max_load_bytes / 2
    store.close()
    # a store told to trust bigger models rebuilds it (the cap is a policy, not a bug)
    with SkillStore(tmp_path / "s.db", max_load_bytes=2**30) as trusting:
        assert trusting.load_model("door").X_train_.shape == (3000, 2)


def test_state_larger_than_the_cap_is_refused_unread(tmp_path):
    with SkillStore(tmp_path / "s.db", max_state_bytes=100) as store:
        store.add_demonstration("door", *make(0, n=20))
        with pytest.raises(ValidationError, match="max_state_bytes"):
            store.save_model("door", GRNN().fit(*make(0, n=20)))
    with SkillStore(tmp_path / "s.db") as store:
        store.save_model("door", GRNN().fit(*make(0, n=20)))
    with SkillStore(tmp_path / "s.db", max_state_bytes=100) as store:
        with pytest.raises(SkillStoreError, match="exceeds max_state_bytes=100"):
            store.load_model("door")
