"""The design space of a SketchSpace (paper 4.3) and the design loop (paper 6)."""

import numpy as np
import pytest
from scipy.stats import spearmanr

import sketchsoup_nb as ss
from sketchsoup_nb import cli
from sketchsoup_nb.errors import InputError


@pytest.fixture(scope="module")
def data():
    return ss.datasets.synthetic_sketches("car", views=5, seed=2, size=128)


@pytest.fixture(scope="module")
def space(data):
    return ss.register(data.images, iterations=2, refine=2)


def test_embedding_follows_the_warp_distances(space):
    d = space.design_distances()
    e = space.embedding.astype(np.float64)
    emb = np.hypot(*(e[:, None, :] - e[None, :, :]).transpose(2, 0, 1))
    iu = np.triu_indices(space.n, 1)
    assert spearmanr(d[iu], emb[iu]).statistic > 0.9
    assert space.embedding.shape == (space.n, 2) and space.embedding.dtype == np.float32


def test_weights_are_a_partition_of_unity_everywhere(space):
    e = space.embedding
    lo, hi = e.min(0) - 1.0 * np.ptp(e, 0), e.max(0) + 1.0 * np.ptp(e, 0)
    for x in np.linspace(lo[0], hi[0], 17):
        for y in np.linspace(lo[1], hi[1], 17):
            w = space.weights_at((x, y))
            assert (w >= 0).all() and abs(w.sum() - 1) < 1e-9 and (w > 0).sum() <= 3


def test_render_at_every_embedded_sketch_is_that_sketch(space):
    for i, xy in enumerate(space.embedding):
        img = space.render(space.weights_at(xy))
        assert np.abs(img - space.images[i]).max() < 1e-3


def test_flip_and_swap(space):
    before = space.embedding.copy()
    space.flip(0)
    np.testing.assert_allclose(space.embedding[:, 0], -before[:, 0], atol=1e-6)
    space.swap_axes()
    np.testing.assert_allclose(space.embedding[:, 1], -before[:, 0], atol=1e-6)
    space.swap_axes()
    space.flip(0)
    np.testing.assert_allclose(space.embedding, before, atol=1e-6)
    with pytest.raises(InputError):
        space.flip(2)


def test_bad_points(space):
    with pytest.raises(InputError):
        space.weights_at((np.nan, 0.0))
    with pytest.raises(InputError):
        space.weights_at((1.0, 2.0, 3.0))


def test_add_a_copy_lands_next_to_its_original(data):
    sp = ss.register(data.images[:4], iterations=2, refine=2)
    e0 = sp.embedding.copy()
    n = sp.add_sketch(data.images[2].copy())
    assert n == 4 and sp.n == 5
    e = sp.embedding
    d = np.hypot(*(e - e[4]).T)
    assert np.argsort(d)[1] == 2
    assert d[2] < 0.25 * np.median(d[:4])
    # The new sketch renders like any other, and the old pairs were kept.
    assert np.abs(sp.render(sp.weights_at(e[4])) - sp.images[4]).max() < 1e-3
    assert e0.shape == (4, 2)
    p, q, score = sp.matches(4, 2)
    assert len(p) > 20


def test_add_sketch_with_correspondences_and_bad_input(data):
    sp = ss.register(data.images[:3], iterations=1, refine=1)
    corr = {(3, 0): [(40.0, 60.0, 42.0, 61.0)]}
    n = sp.add_sketch(data.images[3], corr)
    p, q, _ = sp.matches(3, 0)
    k = np.flatnonzero(np.hypot(p[:, 0] - 40.0, p[:, 1] - 60.0) < 1e-3)
    assert len(k) == 1
    assert (
        np.hypot(
            *(q[k[0]] - sp.samples[0][np.argmin(np.hypot(*(sp.samples[0] - (42.0, 61.0)).T))])
        )
        < 1e-4
    )
    with pytest.raises(InputError, match="blank"):
        sp.add_sketch(np.ones((128, 128)))
    with pytest.raises(InputError, match="new sketch"):
        sp.add_sketch(data.images[4], {(0, 1): [(1, 1, 2, 2)]})
    assert sp.n == n + 1


def test_two_sketches_embed_on_a_segment(data):
    sp = ss.register(data.images[:2], iterations=1, refine=1)
    assert sp.design.is_1d and len(sp.design.triangles) == 0
    a, b = sp.embedding.astype(np.float64)
    w = sp.weights_at(0.25 * a + 0.75 * b)
    np.testing.assert_allclose(w, [0.25, 0.75], atol=1e-6)
    np.testing.assert_allclose(sp.weights_at(a + 3 * (a - b)), [1.0, 0.0], atol=1e-9)
    assert len(sp.tour_path(4)) == 8


def test_three_collinear_sketches(data):
    img = data.images[0]
    shifted = [np.roll(img, s, axis=1) for s in (0, 4, 8)]
    sp = ss.register(shifted, iterations=1, refine=1)
    w = sp.weights_at(sp.embedding.mean(0))
    assert (w >= 0).all() and abs(w.sum() - 1) < 1e-9


def test_save_load_keeps_the_design(space, tmp_path):
    space.flip(1)
    space.save(tmp_path / "s.npz")
    back = ss.SketchSpace.load(tmp_path / "s.npz")
    np.testing.assert_array_equal(back.embedding, space.embedding)
    xy = space.embedding.mean(0)
    np.testing.assert_allclose(
        back.render(back.weights_at(xy)), space.render(space.weights_at(xy))
    )
    space.flip(1)


def test_inside_extent_and_unit_points(space):
    e = space.design.points
    x0, x1, y0, y1 = space.extent
    assert (x0, x1, y0, y1) == (e[:, 0].min(), e[:, 0].max(), e[:, 1].min(), e[:, 1].max())
    assert space.inside(e.mean(0)) and all(space.inside(p) for p in e)
    assert not space.inside((x1 + (x1 - x0), y0)) and not space.inside((100 * x1, 100 * y1))
    np.testing.assert_allclose(space.from_unit((0, 1)), (x0, y1))
    np.testing.assert_allclose(space.from_unit((0.5, 0.5)), ((x0 + x1) / 2, (y0 + y1) / 2))
    with pytest.raises(InputError, match="xy"):
        space.inside((np.nan, 0))
    with pytest.raises(InputError, match="two numbers"):
        space.inside((1, 2, 3))


def test_cli_info_and_render_say_where_the_design_space_is(space, tmp_path, capsys):
    # Issue 17, item 5: --at=100,100 snapped silently to one sketch; --at -1,2 was refused.
    path = tmp_path / "s.npz"
    space.save(path)
    capsys.readouterr()
    assert cli.main(["info", str(path)]) == 0
    out = capsys.readouterr().out
    x0, x1, y0, y1 = space.extent
    assert f"x {x0:.3g}..{x1:.3g}, y {y0:.3g}..{y1:.3g}" in out and f"{space.n} sketches" in out
    far = f"{100 * max(abs(x0), abs(x1))},0"
    assert cli.main(["render", str(path), f"--at={far}", "--out", str(tmp_path / "a.png")]) == 0
    err = capsys.readouterr().err
    assert "outside the design space" in err and f"x {x0:.3g}..{x1:.3g}" in err
    mx, my = space.embedding.mean(0)
    negative = f"{mx - 1e-3:.6f},{my:.6f}" if mx - 1e-3 < 0 else f"-{abs(x1) + 1},{my:.6f}"
    assert negative.startswith("-")
    assert cli.main(["render", str(path), "--at", negative, "--out", str(tmp_path / "b.png")]) == 0
    assert (
        cli.main(["render", str(path), "--at-unit", "0.5,0.5", "--out", str(tmp_path / "c.png")])
        == 0
    )
    img = ss.read_image(tmp_path / "c.png", mode="grey")
    want = space.render(space.weights_at(space.from_unit((0.5, 0.5))))
    np.testing.assert_allclose(img, want, atol=1 / 255 + 1e-6)
    assert (
        cli.main(["render", str(path), "--at-unit", "1.5,0", "--out", str(tmp_path / "d.png")])
        == 2
    )
    assert "[0, 1]" in capsys.readouterr().err


def test_cli_render_and_tour(space, tmp_path):
    path = tmp_path / "s.npz"
    space.save(path)
    x, y = space.embedding.mean(0)
    assert cli.main(["render", str(path), f"--at={x},{y}", "--out", str(tmp_path / "f.png")]) == 0
    img = ss.read_image(tmp_path / "f.png", mode="grey")
    np.testing.assert_allclose(img, space.render(space.weights_at((x, y))), atol=1 / 255 + 1e-6)
    w = ",".join(["0.5", "0.5"] + ["0"] * (space.n - 2))
    assert (
        cli.main(
            ["render", str(path), "--weights", w, "--k", "0", "--out", str(tmp_path / "g.png")]
        )
        == 0
    )
    assert (
        cli.main(["render", str(path), "--weights", "1,2", "--out", str(tmp_path / "h.png")]) == 2
    )
    assert (
        cli.main(["tour", str(path), "--out", str(tmp_path / "t.gif"), "--steps", "3", "--quiet"])
        == 0
    )
    import imageio.v3 as iio

    frames = iio.imread(tmp_path / "t.gif", index=None)
    assert len(frames) == 3 * space.n
