"""``Collection``: cache, graph, bad input and the ordered path on a generated family."""

import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time

import cv2
import numpy as np
import pytest
from scipy.stats import kendalltau

import sketchsoup_nb as ss
from sketchsoup_nb.collection import Collection
from sketchsoup_nb.datasets import synthetic_silhouettes
from sketchsoup_nb.errors import FormatError, InputError


@pytest.fixture(scope="module")
def leaves(tmp_path_factory):
    """40 leaves varying in one hidden parameter, their folder and a built collection."""
    folder = tmp_path_factory.mktemp("leaves")
    data = synthetic_silhouettes(40, "leaf", seed=3, size=128, dims=1)
    data.save(folder)
    coll = Collection.from_folder(folder, cache=folder / "cache.sqlite", n_jobs=1)
    coll.build_graph(k=6, n_jobs=1)
    yield data, folder, coll
    coll.close()


def test_path_between_extremes_is_ordered(leaves):
    data, _, coll = leaves
    value = dict(zip(data.names, data.params[:, 0], strict=True))
    lo, hi = min(value, key=value.get), max(value, key=value.get)
    path = coll.smooth_path(lo, hi)
    assert path[0] == lo and path[-1] == hi and len(path) >= 5
    tau = kendalltau(np.arange(len(path)), [value[i] for i in path]).statistic
    assert tau >= 0.9


def test_graph_has_k_nearest_and_distances(leaves):
    _, _, coll = leaves
    g = coll.graph
    assert set(g.nodes) == set(coll.ids)
    assert all(g.degree(v) >= 6 for v in g)
    assert all(d > 0 for _, _, d in g.edges.data("distance"))


def test_tour_and_explore_on_collection(leaves):
    data, _, coll = leaves
    anchors = data.names[:3]
    tour = coll.smooth_tour(anchors)
    assert set(anchors) <= set(tour)
    seq = coll.explore(start=data.names[0], length=12)
    assert seq[0] == data.names[0] and len(set(seq)) == 12
    assert coll.energy(seq) > 0


def test_warm_reopen_reads_everything_from_the_cache(leaves):
    _, folder, coll = leaves
    again = Collection.from_folder(folder, cache=folder / "cache.sqlite", n_jobs=1)
    g = again.build_graph(k=6, n_jobs=1)
    assert again.last_build["computed"] == 0
    assert sorted(g.edges) == sorted(coll.graph.edges)
    a, b = coll.ids[0], coll.ids[5]
    assert again.smooth_path(a, b) == coll.smooth_path(a, b)
    again.close()


def test_a_built_graph_is_kept_and_read_back_whole(leaves, tmp_path):
    _, folder, coll = leaves
    copy = tmp_path / "copy.sqlite"
    with sqlite3.connect(folder / "cache.sqlite") as src, sqlite3.connect(copy) as dst:
        src.backup(dst)
    with Collection.from_folder(folder, cache=copy, n_jobs=1) as again:
        # With the matches gone, only the kept graph can give the same edges.
        again.store.db.execute("DELETE FROM matches")
        again.store.db.commit()
        g = again.build_graph(k=6, n_jobs=1)
        pairs = coll.last_build["pairs"]
        assert again.last_build == {"pairs": pairs, "computed": 0, "cached": pairs}
        assert sorted(g.edges.data("distance")) == sorted(coll.graph.edges.data("distance"))
        # Another k is another graph: built from the matches, computed again here.
        again.build_graph(k=5, n_jobs=1)
        assert again.last_build["computed"] == again.last_build["pairs"] > 0


def test_bad_ids_and_arguments(leaves):
    data, _, coll = leaves
    with pytest.raises(InputError, match="not an image"):
        coll.smooth_path("nope", data.names[0])
    with pytest.raises(InputError, match="same image"):
        coll.smooth_path(data.names[0], data.names[0])
    with pytest.raises(InputError, match="more than once"):
        coll.smooth_tour([data.names[0], data.names[1], data.names[0]])
    with pytest.raises(InputError, match="smaller than the number"):
        coll.build_graph(k=40)
    with pytest.raises(InputError, match="list of image ids"):
        coll.smooth_tour(data.names[0])


def _folder(tmp_path, n=8, family="fish", seed=0):
    data = synthetic_silhouettes(n, family, seed=seed, size=96, dims=1, colour=False)
    data.save(tmp_path)
    return data


def test_unusable_images_are_reported_and_skipped(tmp_path):
    _folder(tmp_path, 5)
    cv2.imwrite(str(tmp_path / "blank.png"), np.full((64, 64), 255, np.uint8))
    with pytest.warns(UserWarning, match="skipped 1 of 6 images.*blank"):
        coll = Collection.from_folder(tmp_path, n_jobs=1)
    assert list(coll.skipped) == ["blank"] and "blank" in coll.skipped["blank"]
    assert len(coll) == 5
    with pytest.raises(InputError, match="was skipped"):
        coll.smooth_path("blank", coll.ids[0])


def test_hostile_files_in_a_folder_are_skipped_not_fatal(tmp_path):
    # Issue 16, item 2: a sparse multi-gigabyte PNG was read whole (then cv2.error), and
    # one such file aborted the whole folder; a Radiance HDR named .png was decoded (2.6 GB)
    # before any size check. Each is now one skipped image with its reason.
    _folder(tmp_path, 4)
    with open(tmp_path / "sparse.png", "wb") as f:
        f.write(b"\x89PNG\r\n\x1a\n")
        f.truncate(600 * 2**20)  # a hole: 600 MiB on paper, nothing on disk
    (tmp_path / "hdr.png").write_bytes(
        b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 20000 +X 20000\n" + bytes(4096)
    )
    with pytest.warns(UserWarning, match="skipped 2 of 6 images"):
        coll = Collection.from_folder(tmp_path, n_jobs=1)
    assert sorted(coll.skipped) == ["hdr", "sparse"] and len(coll) == 4
    assert "MiB, over the limit" in coll.skipped["sparse"]
    assert "could not be decoded" in coll.skipped["hdr"]


def test_fewer_than_three_images(tmp_path):
    _folder(tmp_path, 2)
    with pytest.raises(InputError, match="at least 3"):
        Collection.from_folder(tmp_path, n_jobs=1)


def test_foreign_and_corrupt_caches(tmp_path):
    _folder(tmp_path / "imgs", 4)
    junk = tmp_path / "junk.sqlite"
    junk.write_bytes(b"definitely not sqlite" * 100)
    with pytest.raises(FormatError, match="not a sketchsoup_nb"):
        Collection.from_folder(tmp_path / "imgs", cache=junk, n_jobs=1)
    other = tmp_path / "other.sqlite"
    with sqlite3.connect(other) as db:
        db.execute("CREATE TABLE t (x)")
    with pytest.raises(FormatError, match="another program"):
        Collection.from_folder(tmp_path / "imgs", cache=other, n_jobs=1)
    good = tmp_path / "good.sqlite"
    Collection.from_folder(tmp_path / "imgs", cache=good, n_jobs=1).close()
    with sqlite3.connect(good) as db:
        db.execute("UPDATE shapes SET counts = zeroblob(length(counts))")
    with pytest.raises(FormatError, match="damaged"):
        Collection.from_folder(tmp_path / "imgs", cache=good, n_jobs=1)
    with sqlite3.connect(good) as db:
        db.execute("UPDATE meta SET value = '999' WHERE key = 'version'")
    with pytest.raises(FormatError, match="version 999"):
        Collection.from_folder(tmp_path / "imgs", cache=good, n_jobs=1)


def test_changed_image_is_recomputed(tmp_path):
    data = _folder(tmp_path / "imgs", 6)
    cache = tmp_path / "c.sqlite"
    coll = Collection.from_folder(tmp_path / "imgs", cache=cache, n_jobs=1)
    coll.build_graph(k=2, n_jobs=1)
    before = coll.descriptors()[0].contour
    coll.close()
    other = synthetic_silhouettes(1, "bottle", seed=9, size=96, colour=False)
    cv2.imwrite(str(tmp_path / "imgs" / f"{data.names[0]}.png"), other.images[0])
    again = Collection.from_folder(tmp_path / "imgs", cache=cache, n_jobs=1)
    assert not np.allclose(again.descriptors()[0].contour, before)
    again.build_graph(k=2, n_jobs=1)
    assert 0 < again.last_build["computed"] < again.last_build["pairs"]
    again.close()


_CHILD = """
import sys, time
from sketchsoup_nb.collection import Collection, _graph

slow = _graph.match_batch

def match_batch(*args):
    time.sleep(0.3)
    return slow(*args)

_graph.match_batch = match_batch
coll = Collection.from_folder(sys.argv[1], cache=sys.argv[2], n_jobs=1)
print("ready", flush=True)
coll.build_graph(k=4, n_jobs=1)
"""


def test_resume_after_sigkill_computes_only_missing_pairs(tmp_path):
    _folder(tmp_path / "imgs", 16)
    cache = tmp_path / "c.sqlite"
    script = tmp_path / "child.py"
    script.write_text(textwrap.dedent(_CHILD))
    child = subprocess.Popen(
        [sys.executable, str(script), str(tmp_path / "imgs"), str(cache)],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert child.stdout.readline().strip() == "ready"
        deadline = time.monotonic() + 60
        done = 0
        while time.monotonic() < deadline and done == 0:
            time.sleep(0.05)
            with sqlite3.connect(cache) as db:
                done = db.execute("SELECT COUNT(*) FROM matches").fetchone()[0]
        os.kill(child.pid, signal.SIGKILL)
    finally:
        child.wait()
        child.stdout.close()
    assert child.returncode == -signal.SIGKILL
    with sqlite3.connect(cache) as db:
        kept = db.execute("SELECT COUNT(*) FROM matches").fetchone()[0]
    coll = Collection.from_folder(tmp_path / "imgs", cache=cache, n_jobs=1)
    coll.build_graph(k=4, n_jobs=1)
    b = coll.last_build
    assert 0 < kept < b["pairs"]
    assert b["cached"] == kept and b["computed"] == b["pairs"] - kept
    coll.close()


def test_dask_and_local_give_identical_edges(tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    _folder(tmp_path / "imgs", 10)
    local = Collection.from_folder(tmp_path / "imgs", n_jobs=1)
    g_local = local.build_graph(k=3, n_jobs=1)
    with (
        distributed.LocalCluster(
            n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        remote = Collection.from_folder(tmp_path / "imgs", scheduler=client)
        g_dask = remote.build_graph(k=3, scheduler=client)

    def edges(g):
        return sorted((min(u, v), max(u, v), d) for u, v, d in g.edges.data("distance"))

    assert edges(g_local) == edges(g_dask)
    assert remote.last_build["computed"] == remote.last_build["pairs"]


def test_top_level_export():
    assert ss.Collection is Collection


@pytest.mark.shared
def test_real_leaves_subset(shared, tmp_path):
    from sketchsoup_nb import io

    files = io.list_images(shared("leaves_uci100"))[:24]
    for f in files:
        (tmp_path / f.name).symlink_to(f)
    coll = Collection.from_folder(tmp_path, n_jobs=1)
    assert len(coll) == 24 and not coll.skipped
    coll.build_graph(k=5, n_jobs=1)
    assert coll.prefilter_recall(3, k=5, n_jobs=1) >= 0.9
    import networkx as nx

    comp = sorted(max(nx.connected_components(coll.graph), key=len))
    path = coll.smooth_path(comp[0], comp[-1])
    assert path[0] == comp[0] and path[-1] == comp[-1] and len(set(path)) == len(path)
