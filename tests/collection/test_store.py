"""The cache: stable keys, index-speaking reads, identical images."""

import shutil
import sqlite3

import numpy as np
import pytest

from sketchsoup_nb import io
from sketchsoup_nb.collection import Collection
from sketchsoup_nb.collection._collection import collection_settings
from sketchsoup_nb.collection._store import Store
from sketchsoup_nb.datasets import synthetic_silhouettes
from sketchsoup_nb.shape import match, tangent_angles


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """Ten fish, one of them twice under another name, built with k = 3."""
    folder = tmp_path_factory.mktemp("fish")
    data = synthetic_silhouettes(10, "fish", seed=2, size=96, dims=1, colour=False)
    data.save(folder)
    first = io.list_images(folder)[0]
    shutil.copy(first, folder / f"zz_copy{first.suffix}")
    cache = folder.parent / f"{folder.name}.sqlite"
    with Collection.from_folder(folder, cache=cache, n_jobs=1) as coll:
        coll.build_graph(k=3, n_jobs=1)
        coll.line_graph()
        yield folder, cache, coll, first.stem


def test_parameter_digests_are_those_existing_caches_hold(built):
    # Caches written before the store owned its keys hold these digests for
    # the default settings; a change here would orphan every cached row.
    _, cache, _, _ = built
    with sqlite3.connect(cache) as db:
        for table, digest in (
            ("shapes", "1f5425c68b2a8617"),
            ("matches", "2ef866c781c06067"),
            ("energies", "29fa0c9f51c43138"),
        ):
            assert db.execute(f"SELECT DISTINCT params FROM {table}").fetchall() == [(digest,)]


def test_identical_images_share_rows_and_are_each_others_nearest(built):
    folder, cache, coll, original = built
    assert "zz_copy" in coll.ids and original in coll.ids
    assert coll.graph.edges[original, "zz_copy"]["distance"] == 0.0
    with sqlite3.connect(cache) as db:
        assert db.execute("SELECT COUNT(*) FROM shapes").fetchone() == (10,)
    with Collection.from_folder(folder, cache=cache, n_jobs=1) as again:
        g = again.build_graph(k=3, n_jobs=1)
        assert again.last_build["computed"] == 0
        assert sorted(g.edges.data("distance")) == sorted(coll.graph.edges.data("distance"))
        path = again.smooth_path(original, coll.ids[-2])
        assert path == coll.smooth_path(original, coll.ids[-2])


def test_descriptors_round_trip_through_counts(built):
    _, _, coll, _ = built
    for d in coll.descriptors():
        np.testing.assert_allclose(d.histograms.sum(axis=1), 1.0)
        counts = d.histograms * (len(d) - 1)
        np.testing.assert_allclose(counts, np.rint(counts), atol=1e-9)
        np.testing.assert_array_equal(d.tangents, tangent_angles(d.contour))


def test_correspondences_either_way_round(built):
    _, cache, coll, _ = built
    store = coll.store
    i, j = 0, 1
    a, b = (i, j) if store.order[i] < store.order[j] else (j, i)
    found = store.correspondences([(a, b), (b, a)])
    descs = coll.descriptors()
    np.testing.assert_array_equal(found[a, b], match(descs[a], descs[b]).pairs)
    back = found[b, a]
    assert (np.diff(back[:, 0]) > 0).all()
    assert {tuple(p) for p in back[:, ::-1].tolist()} == {tuple(p) for p in found[a, b].tolist()}


def test_match_distances_are_keyed_by_index_in_store_order(built):
    _, _, coll, _ = built
    store = coll.store
    dist = store.match_distances()
    assert len(dist) == coll.last_build["pairs"]
    descs = coll.descriptors()
    for (i, j), d in list(dist.items())[:5]:
        assert store.order[i] < store.order[j]
        assert d == match(descs[i], descs[j]).distance


def test_a_store_for_other_settings_finds_nothing(built):
    folder, cache, _, _ = built
    store = Store(cache, collection_settings(M=60))
    try:
        files = io.list_images(folder)
        assert len(store.open_images(files)) == 10
    finally:
        store.close()


def _settings():
    return collection_settings(M=40)


def test_a_cache_path_that_cannot_be_a_cache_says_why(tmp_path):
    from sketchsoup_nb.errors import InputError

    with pytest.raises(InputError, match="is a folder"):
        Store(tmp_path, _settings())
    with pytest.raises(InputError, match="does not exist"):
        Store(tmp_path / "missing" / "c.sqlite", _settings())


def test_a_foreign_sqlite_file_is_refused_and_left_as_it_was(tmp_path):
    from sketchsoup_nb.errors import FormatError

    path = tmp_path / "theirs.sqlite"
    db = sqlite3.connect(path)
    db.execute("CREATE TABLE notes (text TEXT)")
    db.execute("INSERT INTO notes VALUES ('keep me')")
    db.commit()
    db.close()
    before = path.read_bytes()
    with pytest.raises(FormatError, match="another program"):
        Store(path, _settings())
    assert path.read_bytes() == before
    db = sqlite3.connect(path)
    assert db.execute("PRAGMA journal_mode").fetchone()[0] == "delete"
    db.close()
    assert not (tmp_path / "theirs.sqlite-wal").exists()
