import numpy as np
import pytest

import sketchsoup_nb as ss
from sketchsoup_nb.errors import InputError
from sketchsoup_nb.sketch._blend import PIVOT, Renderer, blend_alpha, blend_constants


@pytest.fixture(scope="module")
def space():
    data = ss.datasets.synthetic_sketches("car", views=4, seed=1, size=128)
    return ss.register(data.images, iterations=2, refine=2)


@pytest.mark.parametrize("a", [1e-3, 0.5, 1.0, 3.0, 30.0, 1e4])
def test_blending_constants_meet_the_three_conditions(a):
    assert blend_alpha(0.0, np.array([a]), False)[0] == pytest.approx(0.0, abs=1e-9)
    assert blend_alpha(1.0, np.array([a]), True)[0] == pytest.approx(1.0, abs=1e-9)
    assert blend_alpha(PIVOT, np.array([a]), True)[0] == pytest.approx(PIVOT, abs=1e-9)
    assert blend_alpha(PIVOT, np.array([a]), False)[0] == pytest.approx(PIVOT, abs=1e-9)
    m1, n1, m2, n2 = blend_constants(a)
    assert np.isfinite([m1, n1, m2, n2]).all()


def test_steeper_blending_suppresses_minor_contributions():
    c = 0.3
    soft = blend_alpha(c, np.array([0.5]), False)[0]
    steep = blend_alpha(c, np.array([50.0]), False)[0]
    assert steep < soft < c + 0.05


def test_render_at_a_vertex_is_that_sketch(space):
    for i in range(space.n):
        w = np.zeros(space.n)
        w[i] = 1.0
        for k in (0.0, 2.0, 5.0):
            assert np.abs(space.render(w, k=k) - space.images[i]).max() < 1e-3


def vertex_ink_ratios(renderer, n, k, delta):
    """Ink of the frames at (1 - delta) e_i + delta e_j (every j != i, and
    delta split over two) over the ink of the frame at e_i, for every i."""
    ratios = []
    for i in range(n):
        e = np.zeros(n)
        e[i] = 1.0
        base = (1.0 - renderer.render(e, k=k)).sum()
        others = [j for j in range(n) if j != i]
        for group in [[j] for j in others] + [others[:2], others[1:]]:
            w = (1.0 - delta) * e
            w[group] += delta / len(group)
            ratios.append((1.0 - renderer.render(w, k=k)).sum() / base)
    return np.array(ratios)


@pytest.fixture(scope="module")
def space256():
    # Thin strokes at 256 px: their resampling by a small warp softens them
    # enough that the old contrast normalisation put 1.06 to 1.09 times the
    # vertex's ink in the frames 1 to 2 % away from it.
    data = ss.datasets.synthetic_sketches("car", views=4, seed=0, size=256)
    return ss.register(data.images, iterations=2, refine=2)


def lighter(images):
    """The same sketches with 40 % of their ink, as a light pencil."""
    return [1.0 - 0.4 * (1.0 - im) for im in images]


@pytest.mark.parametrize("light", [False, True], ids=["as drawn", "40 % ink"])
@pytest.mark.parametrize("k", [0.0, 1.0, 2.0, 5.0])
def test_ink_is_continuous_at_the_vertices(space256, k, light):
    # Issue 14: leaving a vertex must not darken the drawing. The contrast
    # normalisation used to rescale every frame to the unwarped sketches'
    # stroke darkness, so the strokes softened by a tiny warp were scaled up.
    sp = space256
    images = lighter(sp.images) if light else sp.images
    renderer = Renderer(images, sp.warp_field, sp.confidence_map, sp.n - 2)
    for delta in (0.005, 0.01, 0.02):
        ratios = vertex_ink_ratios(renderer, sp.n, k, delta)
        assert np.abs(ratios - 1.0).max() < 0.05, (delta, ratios.round(3))


@pytest.mark.shared
def test_ink_is_continuous_at_the_vertices_of_real_light_sketches(shared):
    # Real 1 px shoe strokes at 40 % ink: 1.04 to 1.44 times the vertex's ink
    # 1 % away from it before issue 14.
    files = sorted(shared("qmul_shoe_sketches").glob("*.png"))[:4]
    sp = ss.register([ss.read_image(f, mode="grey") for f in files])
    renderer = Renderer(lighter(sp.images), sp.warp_field, sp.confidence_map, sp.n - 2)
    for k in (0.0, 2.0, 5.0):
        ratios = vertex_ink_ratios(renderer, sp.n, k, 0.01)
        assert np.abs(ratios - 1.0).max() < 0.05, (k, ratios.round(3))


def test_k0_is_linear_alpha_blending_of_the_warped_sketches(space):
    w = np.array([0.5, 0.3, 0.2, 0.0])
    blend = space.render(w, k=0.0, contrast=False)
    warped = [space.aligned(i, w) for i in range(3)]
    expected = sum(c * im for c, im in zip(w[:3], warped, strict=True))
    assert np.abs(blend - expected).max() < 1e-5


def test_single_mode_shows_one_sketch_warped(space):
    w = np.array([0.2, 0.6, 0.2, 0.0])
    single = space.render(w, mode="single", source=2)
    np.testing.assert_array_equal(single, space.aligned(2, w))
    default = space.render(w, mode="single")
    np.testing.assert_array_equal(default, space.aligned(1, w))


def test_blends_are_finite_and_not_blank(space):
    rng = np.random.default_rng(0)
    for _ in range(5):
        w = rng.dirichlet(np.ones(space.n))
        for k in (0.0, 2.0, 5.0):
            img = space.render(w, k=k)
            assert img.dtype == np.float32 and np.isfinite(img).all()
            assert (img < 0.5).mean() > 0.002


def test_contrast_is_stable_along_a_path(space):
    levels = []
    for t in np.linspace(0, 1, 9):
        w = np.array([1 - t, t, 0.0, 0.0])
        img = space.render(w, k=0.0)
        levels.append(np.percentile(1 - img, 99.5))
    assert max(levels) - min(levels) < 0.15


def test_render_png_round_trips(space, tmp_path):
    w = np.array([0.5, 0.5, 0.0, 0.0])
    data = space.render_png(w)
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    p = tmp_path / "f.png"
    p.write_bytes(data)
    back = ss.read_image(p, mode="grey")
    assert np.abs(back - space.render(w)).max() <= 1 / 255 + 1e-6


@pytest.mark.parametrize(
    ("weights", "needle"),
    [
        ([0.5, 0.5], "4 entries"),
        ([1.5, -0.5, 0.0, 0.0], "negative"),
        ([np.nan, 0.5, 0.5, 0.0], "NaN"),
        ([0.5, 0.2, 0.1, 0.0], "sum to 1"),
    ],
)
def test_bad_weights(space, weights, needle):
    with pytest.raises(InputError, match=needle):
        space.render(weights)


def test_weights_within_1e6_are_renormalised(space):
    w = np.array([0.5, 0.5 + 5e-7, 0.0, 0.0])
    np.testing.assert_allclose(space.render(w), space.render(w / w.sum()), atol=1e-6)


@pytest.mark.parametrize("k", [-0.1, 5.5, np.nan])
def test_bad_k(space, k):
    with pytest.raises(InputError, match="k"):
        space.render([1.0, 0, 0, 0], k=k)


def test_bad_index_and_mode(space):
    w = [1.0, 0, 0, 0]
    with pytest.raises(InputError, match="source"):
        space.render(w, mode="single", source=9)
    with pytest.raises(InputError, match="mode"):
        space.render(w, mode="mix")
    with pytest.raises(InputError, match="i must be"):
        space.aligned(7, w)
