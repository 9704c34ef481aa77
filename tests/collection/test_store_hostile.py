"""Hostile and unlucky caches: the true message, never a wrong answer (issue 16, item 5).

A cache of another shape, a flipped bit in any column, a crafted row with a
valid checksum and mutated bytes anywhere in the file give a FormatError
naming the file (and the field); a read-only cache answers what it holds and
refuses only new work; a locked cache says it is locked.
"""

import json
import math
import os
import shutil
import sqlite3
import struct
import subprocess
import sys
import tempfile
import textwrap
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import sketchsoup_nb
from sketchsoup_nb.collection import Collection
from sketchsoup_nb.collection import _store as store_module
from sketchsoup_nb.collection._collection import collection_settings
from sketchsoup_nb.datasets import synthetic_silhouettes
from sketchsoup_nb.errors import FormatError, SketchSoupError

M, K = 40, 3


def _answers(folder, cache, **options):
    """Everything a collection reads from its cache, built from it (recomputing what misses)."""
    with Collection.from_folder(folder, cache=cache, n_jobs=1, M=M, **options) as coll:
        descs = coll.descriptors()
        g = coll.build_graph(k=K, n_jobs=1)
        computed = coll.last_build["computed"]
        line = coll.line_graph()
        store, index = coll.store, {v: i for i, v in enumerate(coll.ids)}
        pairs = [(index[a], index[b]) for a, b in g.edges]
        corr = store.correspondences(pairs + [(b, a) for a, b in pairs])
        return {
            "ids": list(coll.ids),
            "contours": np.stack([d.contour for d in descs]),
            "histograms": np.stack([d.histograms for d in descs]),
            "global": store.global_descriptors(),
            "edges": sorted(g.edges.data("distance")),
            "distances": store.match_distances(),
            "correspondences": corr,
            "energies": line.matrix.toarray(),
            "computed": computed,
        }


def _assert_same(got, intact):
    assert got["ids"] == intact["ids"]
    for key in ("contours", "histograms", "global", "energies"):
        np.testing.assert_array_equal(got[key], intact[key], err_msg=key)
    assert got["edges"] == intact["edges"]
    # A match row whose key was hit is a miss; the kept graph needs no rematch.
    assert got["distances"].items() <= intact["distances"].items()
    assert got["correspondences"].keys() == intact["correspondences"].keys()
    for pair, p in got["correspondences"].items():
        np.testing.assert_array_equal(p, intact["correspondences"][pair])


class _Built(tuple):
    """(folder, cache bytes, answers), shown short in a failing example's report."""

    def __repr__(self):
        return f"<the cache of {self[0]}>"


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """Eight shapes, their cache (M = 40, k = 3, triplet energies) closed, and its answers."""
    root = tmp_path_factory.mktemp("hostile")
    folder = root / "imgs"
    folder.mkdir()
    synthetic_silhouettes(8, "fish", seed=4, size=64, dims=1, colour=False).save(folder)
    cache = root / "cache.sqlite"
    intact = _answers(folder, cache)
    assert not cache.with_name(cache.name + "-wal").exists()
    assert intact["computed"] == len(intact["distances"]) == 28
    return _Built((folder, cache.read_bytes(), intact))


def _copy(built, tmp_path, name="c.sqlite"):
    path = tmp_path / name
    path.write_bytes(built[1])
    return path


# -- the CRC of a row, written out again: the format's definition ----------------------


def _row_crc(values):
    c = 0
    for v in values:
        if v is None:
            tag, data = b"N", b""
        elif isinstance(v, bytes):
            tag, data = b"B", v
        elif isinstance(v, str):
            tag, data = b"T", v.encode()
        elif isinstance(v, float):
            tag, data = b"R", struct.pack("<d", v)
        else:
            tag, data = b"I", struct.pack("<q", v)
        c = zlib.crc32(tag + struct.pack("<Q", len(data)) + data, c)
    return c


def _edit(path, table, change, *, crc=True):
    """Change one row of ``table`` (change(dict of columns) edits it), its CRC made valid."""
    with sqlite3.connect(path) as db:
        names = [r[1] for r in db.execute(f"PRAGMA table_info({table})")]
        rowid, *row = db.execute(f"SELECT rowid, * FROM {table} ORDER BY rowid LIMIT 1").fetchone()
        values = dict(zip(names, row, strict=True))
        change(values)
        if crc:
            values["crc"] = _row_crc([values[n] for n in names if n != "crc"])
        sets = ", ".join(f"{n} = ?" for n in names)
        db.execute(f"UPDATE {table} SET {sets} WHERE rowid = ?", [*values.values(), rowid])
    db.close()


def _refused(built, path, *words):
    with pytest.raises(FormatError) as info:
        _answers(built[0], path)
    text = str(info.value)
    assert str(path) in text
    for w in words:
        assert w in text, text
    return text


def test_the_test_crc_is_the_stores(built, tmp_path):
    path = _copy(built, tmp_path)
    with sqlite3.connect(path) as db:
        for table in ("shapes", "matches", "energies", "graphs"):
            for *values, crc in db.execute(f"SELECT * FROM {table}"):
                assert _row_crc(values) == crc
    db.close()
    _assert_same(_answers(built[0], path), built[2])


# -- 1. tables of another shape ---------------------------------------------------------


def test_a_meta_table_of_another_shape_is_refused_and_left_as_it_was(tmp_path):
    path = tmp_path / "theirs.sqlite"
    with sqlite3.connect(path) as db:
        db.execute("CREATE TABLE meta (name TEXT, format TEXT, version INTEGER)")
        db.execute("INSERT INTO meta VALUES ('x', 'sketchsoup_nb.collection', 2)")
    db.close()
    before = path.read_bytes()
    with pytest.raises(FormatError, match="table 'meta' has the columns") as info:
        store_module.Store(path, collection_settings(M=M))
    assert str(path) in str(info.value)
    assert path.read_bytes() == before
    assert not path.with_name(path.name + "-wal").exists()


@pytest.mark.parametrize(
    "table, sql",
    [
        ("shapes", "ALTER TABLE shapes ADD COLUMN extra TEXT"),
        ("matches", "ALTER TABLE matches RENAME COLUMN distance TO cost"),
        ("energies", "ALTER TABLE energies DROP COLUMN crc"),
        (
            "graphs",
            "DROP TABLE graphs; CREATE TABLE graphs (key TEXT PRIMARY KEY, "
            "edges BLOB NOT NULL, pairs INTEGER NOT NULL, distances BLOB NOT NULL, "
            "crc INTEGER NOT NULL)",
        ),
    ],
)
def test_a_table_of_another_shape_is_refused_before_reading(built, tmp_path, table, sql):
    path = _copy(built, tmp_path)
    with sqlite3.connect(path) as db:
        db.executescript(sql)
    db.close()
    before = path.read_bytes()
    text = _refused(built, path, f"table '{table}'")
    assert "damaged" in text
    assert path.read_bytes() == before


def test_a_version_1_cache_is_told_to_rebuild_and_left_as_it_was(built, tmp_path):
    # Version 1: the same tables, CRCs of the blobs only; early ones had no graphs.
    path = _copy(built, tmp_path)
    with sqlite3.connect(path) as db:
        db.execute("UPDATE meta SET value = '1' WHERE key = 'version'")
        db.execute("DROP TABLE graphs")
    db.close()
    before = path.read_bytes()
    _refused(built, path, "written by format version 1, this is version 2; delete it to rebuild")
    assert path.read_bytes() == before


# -- 2. a flipped bit in any column ----------------------------------------------------


def _flip_real(x):
    (bits,) = struct.unpack("<q", struct.pack("<d", x))
    return struct.unpack("<d", struct.pack("<q", bits ^ (1 << 3)))[0]


@pytest.mark.parametrize(
    "table, column, flip",
    [
        ("shapes", "mean_distance", _flip_real),
        ("shapes", "height", lambda v: v ^ 1),
        ("shapes", "width", lambda v: v ^ 4),
        ("matches", "distance", _flip_real),
        ("graphs", "pairs", lambda v: v ^ 2),
        ("energies", "neighbours", lambda v: v[:-1] + chr(ord(v[-1]) ^ 1)),
        ("matches", "a", lambda v: v[:-1] + chr(ord(v[-1]) ^ 1)),
    ],
)
def test_a_flipped_number_or_key_is_a_checksum_mismatch(built, tmp_path, table, column, flip):
    path = _copy(built, tmp_path)

    def change(row):
        row[column] = flip(row[column])

    _edit(path, table, change, crc=False)
    # Keys too: a match filed under another hash would answer for another pair.
    _refused(built, path, "(crc: checksum mismatch)")


def test_a_flipped_reason_is_a_checksum_mismatch(built, tmp_path):
    folder = tmp_path / "imgs"
    shutil.copytree(built[0], folder)
    cv2.imwrite(str(folder / "blank.png"), np.full((64, 64), 255, np.uint8))
    path = tmp_path / "c.sqlite"
    with pytest.warns(UserWarning, match="skipped"):
        Collection.from_folder(folder, cache=path, n_jobs=1, M=M).close()
    with sqlite3.connect(path) as db:
        db.execute("UPDATE shapes SET reason = 'a lie' WHERE ok = 0")
    db.close()
    with pytest.raises(FormatError, match="checksum mismatch") as info:
        Collection.from_folder(folder, cache=path, n_jobs=1, M=M)
    assert str(path) in str(info.value)


# -- 3. crafted rows with a valid checksum ------------------------------------------------


def _blob(dtype, values):
    return np.asarray(values, dtype).tobytes()


CRAFTED = [
    ("matches", "pairs", lambda r: r.update(pairs=_blob("<u2", [[0, 0], [1, M]]))),
    ("matches", "pairs", lambda r: r.update(pairs=r["pairs"][:-1])),
    ("matches", "pairs", lambda r: r.update(pairs=_blob("<u2", [[3, 0], [1, 1]]))),
    ("matches", "distance", lambda r: r.update(distance="near")),
    ("matches", "distance", lambda r: r.update(distance=math.inf)),
    ("matches", "distance", lambda r: r.update(distance=-1.0)),
    ("graphs", "edges", lambda r: r.update(edges=_blob("<i4", [[0, 8]]))),
    ("graphs", "edges", lambda r: r.update(edges=_blob("<i4", [[-1, 2]]))),
    ("graphs", "distances", lambda r: r.update(distances=r["distances"][:-8])),
    ("graphs", "distances", lambda r: r.update(distances=r["distances"][:-1])),
    ("graphs", "pairs", lambda r: r.update(pairs="many")),
    ("shapes", "height", lambda r: r.update(height="tall")),
    ("shapes", "width", lambda r: r.update(width=-64)),
    ("shapes", "mean_distance", lambda r: r.update(mean_distance=math.inf)),
    ("shapes", "mean_distance", lambda r: r.update(mean_distance=None)),
    ("shapes", "contour", lambda r: r.update(contour=_blob("<f8", [math.nan] * 2 * M))),
    ("shapes", "contour", lambda r: r.update(contour=r["contour"][:-16])),
    ("shapes", "counts", lambda r: r.update(counts=b"\xff" * len(r["counts"]))),
    ("shapes", "global", lambda r: r.update(**{"global": r["global"][:-8]})),
    ("shapes", "ok", lambda r: r.update(ok=7)),
    ("energies", "energies", lambda r: r.update(energies=r["energies"][:-8])),
    ("energies", "energies", lambda r: r.update(energies=_blob("<f8", [-1.0] * 3))),
    ("energies", "neighbours", lambda r: r.update(neighbours=b"\x00")),
]


@pytest.mark.parametrize(
    "table, field, change", CRAFTED, ids=[f"{t}.{f}-{i}" for i, (t, f, _) in enumerate(CRAFTED)]
)
def test_a_crafted_row_with_a_valid_checksum_names_its_field(
    built, tmp_path, table, field, change
):
    path = _copy(built, tmp_path)
    _edit(path, table, change)
    _refused(built, path, f"({field}:")


# -- 4. read-only and locked caches ------------------------------------------------------

_CHILD = """
import json, sys
from sketchsoup_nb.collection import Collection
from sketchsoup_nb.errors import SketchSoupError

folder, cache = sys.argv[1], sys.argv[2]
out = {}
with Collection.from_folder(folder, cache=cache, n_jobs=1, M=40) as coll:
    g = coll.build_graph(k=3, n_jobs=1)
    out["computed"] = coll.last_build["computed"]
    out["edges"] = sorted(g.edges.data("distance"))
    out["energies"] = coll.line_graph().matrix.toarray().tolist()
try:
    with Collection.from_folder(folder, cache=cache, n_jobs=1, M=40, occlusion=0.5) as coll:
        out["shapes"] = len(coll)
        coll.build_graph(k=3, n_jobs=1)
    out["new work"] = "no error"
except SketchSoupError as exc:
    out["new work"] = type(exc).__name__ + ": " + str(exc)
print(json.dumps(out))
"""


def _chmod_stops_writes(folder):
    probe = Path(folder) / "probe"
    probe.write_text("")
    probe.chmod(0o444)
    try:
        with open(probe, "a"):
            return False
    except PermissionError:
        return True
    finally:
        probe.unlink()


@pytest.fixture
def shared_dir():
    """A folder that another user (uid 65534) can reach, removed afterwards."""
    d = Path(tempfile.mkdtemp(prefix="sketchsoup_ro_"))
    d.chmod(0o755)
    try:
        yield d
    finally:
        for p in [d, *d.rglob("*")]:
            if p.is_dir():
                p.chmod(0o755)
        shutil.rmtree(d)


def _run_unprivileged(args, cwd):
    """Run the interpreter with ``args`` as uid/gid 65534 when root, else as we are."""
    home = Path(cwd) / "home"  # the child's own: numba and matplotlib write caches
    home.mkdir(exist_ok=True)
    if os.geteuid() == 0:
        os.chown(home, 65534, 65534)
    env = dict(
        os.environ,
        PYTHONPATH=str(Path(sketchsoup_nb.__file__).resolve().parents[1]),
        HOME=str(home),
        MPLCONFIGDIR=str(home),
        NUMBA_CACHE_DIR=str(home),
    )
    command, drop = [sys.executable, *args], {}
    if os.geteuid() == 0:
        setpriv = shutil.which("setpriv")
        if setpriv:
            command = [setpriv, "--reuid=65534", "--regid=65534", "--clear-groups", *command]
        else:
            drop = {"user": 65534, "group": 65534, "extra_groups": []}
    return subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True, **drop)


@pytest.mark.parametrize("where", ["read-only file", "read-only folder"])
def test_a_read_only_cache_answers_what_it_holds(built, shared_dir, where):
    if os.geteuid() != 0 and not _chmod_stops_writes(shared_dir):
        pytest.skip("not root (cannot drop privileges) and chmod does not stop writes here")
    try:
        probe = _run_unprivileged(["-c", "import sketchsoup_nb.collection"], shared_dir)
        failed = probe.returncode and probe.stderr[-300:]
    except OSError as exc:
        failed = str(exc)
    if failed:
        pytest.skip(f"uid 65534 cannot run the interpreter or import the package: {failed}")
    folder, box = shared_dir / "imgs", shared_dir / "box"
    shutil.copytree(built[0], folder)
    box.mkdir()
    cache = box / "c.sqlite"
    cache.write_bytes(built[1])
    script = shared_dir / "child.py"
    script.write_text(textwrap.dedent(_CHILD))
    for p in [folder, *folder.iterdir(), script]:
        p.chmod(0o755 if p.is_dir() else 0o644)
    if where == "read-only file":
        if os.geteuid() == 0:
            os.chown(box, 65534, 65534)  # the folder is the child's; the file is not
        cache.chmod(0o444)
    else:
        if os.geteuid() == 0:
            os.chown(cache, 65534, 65534)  # the file is the child's; the folder is not
        box.chmod(0o555)
    before = cache.read_bytes()
    run = _run_unprivileged([str(script), str(folder), str(cache)], shared_dir)
    assert run.returncode == 0, run.stderr
    out = json.loads(run.stdout)
    intact = built[2]
    assert out["computed"] == 0
    assert [tuple(e) for e in out["edges"]] == intact["edges"]
    np.testing.assert_array_equal(np.array(out["energies"]), intact["energies"])
    assert out["shapes"] == 8  # the shapes are read; only the new matches cannot be kept
    assert out["new work"].startswith("SketchSoupError: could not write to cache")
    assert str(cache) in out["new work"]
    assert "read-only: it still answers what it holds" in out["new work"]
    assert "free some space" not in out["new work"]
    assert cache.read_bytes() == before


@pytest.fixture
def short_lock(monkeypatch):
    monkeypatch.setattr(store_module, "LOCK_WAIT", 0.2)


def test_a_locked_cache_says_locked_never_damaged(built, tmp_path, short_lock):
    path = _copy(built, tmp_path)
    with sqlite3.connect(path) as db:
        db.execute("PRAGMA journal_mode=DELETE")  # a reader waits for a writer's lock
    db.close()
    holder = sqlite3.connect(path, isolation_level=None)
    holder.execute("BEGIN EXCLUSIVE")
    try:
        with pytest.raises(SketchSoupError) as info:
            Collection.from_folder(built[0], cache=path, n_jobs=1, M=M)
    finally:
        holder.execute("ROLLBACK")
        holder.close()
    text = str(info.value)
    assert not isinstance(info.value, FormatError)
    assert f"cache '{path}' is locked by another process (waited 0.2 s)" in text
    assert "damaged" not in text and "not a sketchsoup_nb" not in text


def test_a_cache_locked_by_a_writer_still_answers_and_says_locked_for_new_work(
    built, tmp_path, short_lock
):
    path = _copy(built, tmp_path)
    holder = sqlite3.connect(path, isolation_level=None)
    holder.execute("BEGIN EXCLUSIVE")  # in WAL mode readers go on; a writer waits
    try:
        _assert_same(_answers(built[0], path), built[2])
        with pytest.raises(SketchSoupError) as info:
            _answers(built[0], path, occlusion=0.5)
    finally:
        holder.execute("ROLLBACK")
        holder.close()
    text = str(info.value)
    assert not isinstance(info.value, FormatError)
    assert str(path) in text and "locked" in text and "damaged" not in text


# -- 5. mutated bytes anywhere ---------------------------------------------------------


MUTATIONS = st.one_of(
    st.tuples(st.just("flip"), st.lists(st.integers(min_value=0), min_size=1, max_size=4)),
    st.tuples(st.just("truncate"), st.integers(min_value=0)),
    st.tuples(st.just("overwrite"), st.integers(min_value=0), st.binary(min_size=1, max_size=64)),
    # One bit of one field of one row, wherever it is in the file's pages.
    st.tuples(
        st.just("cell"),
        st.integers(0, 3),
        st.integers(0, 99),
        st.integers(0, 11),
        st.integers(min_value=0),
    ),
)


def _flip_value(v, bit):
    if isinstance(v, bytes):
        if not v:
            return b"\0"
        raw = bytearray(v)
        raw[bit // 8 % len(raw)] ^= 1 << (bit % 8)
        return bytes(raw)
    if isinstance(v, str):
        at = bit // 7 % len(v)
        return v[:at] + chr(ord(v[at]) ^ (1 << (bit % 7))) + v[at + 1 :]
    if isinstance(v, float):
        (bits,) = struct.unpack("<q", struct.pack("<d", v))
        return struct.unpack("<d", struct.pack("<q", bits ^ (1 << (bit % 63))))[0]
    if isinstance(v, int):
        return v ^ (1 << (bit % 62))
    return bit % 3  # NULL (a failed shape's empty field) becomes a number


def _mutate_cell(path, table, row, column, bit):
    """Flip one bit of one stored field, behind the cache's back (its CRC unchanged)."""
    table = ("shapes", "matches", "energies", "graphs")[table]
    with sqlite3.connect(path) as db:
        names = [r[1] for r in db.execute(f"PRAGMA table_info({table})")]
        rows = db.execute(f"SELECT rowid, * FROM {table} ORDER BY rowid").fetchall()
        rowid, *values = rows[row % len(rows)]
        name = names[column % len(names)]
        new = _flip_value(values[column % len(names)], bit)
        try:
            db.execute(f'UPDATE {table} SET "{name}" = ? WHERE rowid = ?', (new, rowid))
        except sqlite3.IntegrityError:
            pass  # a key flipped onto another row's: SQLite refuses it, nothing changes
    db.close()


def _mutate(path, raw, mutation):
    """Write ``raw`` to ``path`` damaged by ``mutation``."""
    kind = mutation[0]
    if kind == "cell":
        path.write_bytes(raw)
        _mutate_cell(path, *mutation[1:])
        return
    raw = bytearray(raw)
    if kind == "flip":
        for f in mutation[1]:
            bit = f % (8 * len(raw))
            raw[bit // 8] ^= 1 << (bit % 8)
    elif kind == "truncate":
        del raw[mutation[1] % len(raw) :]
    else:
        at = mutation[1] % len(raw)
        raw[at : at + len(mutation[2])] = mutation[2]
    path.write_bytes(bytes(raw))


@pytest.fixture(scope="module")
def scratch(tmp_path_factory):
    return tmp_path_factory.mktemp("mutated")


@settings(
    max_examples=100,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(mutation=MUTATIONS)
def test_mutated_bytes_give_the_same_answers_or_a_format_error(built, scratch, mutation):
    path = scratch / "mutated.sqlite"
    for p in (path, path.with_name(path.name + "-wal"), path.with_name(path.name + "-shm")):
        p.unlink(missing_ok=True)
    _mutate(path, built[1], mutation)
    try:
        got = _answers(built[0], path)
    except FormatError as exc:
        assert str(path) in str(exc)
        return
    _assert_same(got, built[2])


def test_a_full_disk_says_free_some_space_and_keeps_what_was_written(built, tmp_path):
    path = _copy(built, tmp_path)
    with Collection.from_folder(built[0], cache=path, n_jobs=1, M=M, occlusion=0.5) as coll:
        pages = coll.store.db.execute("PRAGMA page_count").fetchone()[0]
        coll.store.db.execute(f"PRAGMA max_page_count = {pages}")
        with pytest.raises(SketchSoupError) as info:
            coll.build_graph(k=K, n_jobs=1)
    text = str(info.value)
    assert not isinstance(info.value, FormatError)
    assert str(path) in text and "free some space" in text and "read-only" not in text
    _assert_same(_answers(built[0], path), built[2])
