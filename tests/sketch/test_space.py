"""SketchSpace: access to the matches and warps, save and load (format version 1)."""

import numpy as np
import pytest

import sketchsoup_nb as ss
from sketchsoup_nb.errors import FormatError, InputError
from sketchsoup_nb.sketch import SketchSpace, register


@pytest.fixture(scope="module")
def views():
    return ss.datasets.synthetic_sketches("car", views=3, seed=4, size=192).images


@pytest.fixture(scope="module")
def space(views):
    return register(views)


def test_save_load_round_trip_is_bit_exact(space, tmp_path):
    path = tmp_path / "space.npz"
    space.save(path)
    back = SketchSpace.load(path)
    assert back.n == space.n and back.names == space.names and back.params == space.params
    for i in range(space.n):
        np.testing.assert_array_equal(back.images[i], space.images[i])
        np.testing.assert_array_equal(back.centerlines[i], space.centerlines[i])
        np.testing.assert_array_equal(back.samples[i], space.samples[i])
        for j in range(space.n):
            if i != j:
                for a, b in zip(back.matches(i, j), space.matches(i, j), strict=True):
                    np.testing.assert_array_equal(a, b)
                np.testing.assert_array_equal(back.warp_field(i, j), space.warp_field(i, j))


def test_load_rejects_truncated_foreign_and_other_versions(space, tmp_path):
    path = tmp_path / "space.npz"
    space.save(path)
    data = path.read_bytes()
    (tmp_path / "cut.npz").write_bytes(data[: len(data) // 2])
    with pytest.raises(FormatError, match="cut.npz"):
        SketchSpace.load(tmp_path / "cut.npz")
    np.savez(tmp_path / "other.npz", a=np.zeros(3))
    with pytest.raises(FormatError, match="not a sketchsoup_nb"):
        SketchSpace.load(tmp_path / "other.npz")
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["version"] = np.array(99)
    np.savez(tmp_path / "v99.npz", **arrays)
    with pytest.raises(FormatError, match="version 99"):
        SketchSpace.load(tmp_path / "v99.npz")
    with pytest.raises(InputError):
        SketchSpace.load(tmp_path / "missing.npz")


def test_matches_and_fields_are_sane(space):
    h, w = space.shape
    for i in range(space.n):
        for j in range(space.n):
            if i == j:
                continue
            p, q, score = space.matches(i, j)
            assert len(p) > 20 and p.dtype == np.float32
            assert (score >= 0).all() and (score <= space.n - 2).all()
            f = space.warp_field(i, j)
            assert f.shape == (h, w, 2) and f.dtype == np.float32
            assert np.isfinite(f).all()
    with pytest.raises(InputError):
        space.warp_field(0, 0)
    with pytest.raises(InputError):
        space.matches(0, 7)


def test_fixed_matches_are_the_user_points(views, tmp_path):
    corr = {(0, 1): [(60.0, 80.0, 64.5, 81.25), (120.0, 100.0, 118.0, 97.0)]}
    sp = register(views[:2], corr, iterations=1, refine=0)
    rows, cols = sp.fixed_matches(0, 1)
    assert rows.dtype == cols.dtype == np.int64 and len(rows) == len(cols) == 2
    assert sp.is_user[0][rows].all() and sp.is_user[1][cols].all()
    for (xi, yi, xj, yj), r, c in zip(corr[(0, 1)], rows, cols, strict=True):
        np.testing.assert_allclose(sp.samples[0][r], (xi, yi), atol=1e-4)
        np.testing.assert_allclose(sp.samples[1][c], (xj, yj), atol=1e-4)
    back_rows, back_cols = sp.fixed_matches(1, 0)
    np.testing.assert_array_equal(back_rows, cols)
    np.testing.assert_array_equal(back_cols, rows)
    # A copy: changing it does not change the space.
    rows[:] = 0
    assert (sp.fixed_matches(0, 1)[0] != 0).all()
    sp.save(tmp_path / "s.npz")
    loaded = SketchSpace.load(tmp_path / "s.npz")
    for a, b in zip(loaded.fixed_matches(0, 1), sp.fixed_matches(0, 1), strict=True):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(InputError):
        sp.fixed_matches(1, 1)


def test_pairs_without_user_points_fix_no_matches(space):
    rows, cols = space.fixed_matches(0, 2)
    assert len(rows) == len(cols) == 0
