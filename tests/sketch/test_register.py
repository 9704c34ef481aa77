"""register(): the match-warp registration of a set of sketches (paper section 3).

The parts are tested beside their modules (test_preprocess, test_match,
test_cycles, test_warp, test_refine), the engine and its parameters in
test_engine, the resulting space in test_space.
"""

import cv2
import numpy as np
import pytest

import sketchsoup_nb as ss
from sketchsoup_nb.errors import InputError, RegistrationError
from sketchsoup_nb.sketch import register


@pytest.fixture(scope="module")
def views():
    return ss.datasets.synthetic_sketches("car", views=3, seed=4, size=192).images


def _ink(img):
    ys, xs = np.nonzero(img < 0.5)
    return xs, ys


def test_identical_sketches_register_to_identity(views):
    sp = register([views[0], views[0].copy(), views[0].copy()])
    xs, ys = _ink(views[0])
    for i, j in [(0, 1), (1, 2), (2, 0)]:
        f = sp.warp_field(i, j)
        assert np.median(np.hypot(*f[ys, xs].T)) < 0.5
        assert np.abs(f).max() < 0.5


def test_similarity_transform_is_recovered(views):
    img = views[1]
    h, w = img.shape
    m = cv2.getRotationMatrix2D((w / 2, h / 2), 3.0, 1.04)
    m[:, 2] += (3.0, -2.0)
    moved = cv2.warpAffine(img, m, (w, h), flags=cv2.INTER_LINEAR, borderValue=1.0)
    sp = register([img, moved])
    xs, ys = _ink(img)
    f = sp.warp_field(0, 1)
    pred = np.stack([xs, ys], 1) + f[ys, xs]
    true = np.stack([xs, ys], 1) @ m[:, :2].T + m[:, 2]
    err = np.hypot(*(pred - true).T)
    assert np.median(err) < 1.0


def test_user_correspondences_are_kept_exactly(views):
    corr = {
        (0, 1): [(60.0, 80.0, 64.5, 81.25), (120.0, 100.0, 118.0, 97.0), (90, 140, 95, 141)],
        (0, 2): [(60.0, 80.0, 70.0, 84.0), (150.0, 60.0, 146.0, 62.5)],
    }
    sp = register(views, corr)
    n = sp.n
    for (i, j), pts in corr.items():
        p, q, score = sp.matches(i, j)
        for xi, yi, xj, yj in pts:
            k = np.flatnonzero(np.hypot(p[:, 0] - xi, p[:, 1] - yi) < 1e-3)
            assert len(k) == 1
            np.testing.assert_allclose(q[k[0]], (xj, yj), atol=1e-3)
            assert score[k[0]] == n - 2
            f = sp.warp_field(i, j)
            # The dense warp carries the clicked point (nearly) onto its partner.
            got = np.array([xi, yi]) + f[int(round(yi)), int(round(xi))]
            assert np.hypot(*(got - (xj, yj))) < 3.0
    # Transitive through sketch 0: (60, 80) was clicked for both partners.
    p, q, score = sp.matches(1, 2)
    k = np.flatnonzero(np.hypot(p[:, 0] - 64.5, p[:, 1] - 81.25) < 1e-3)
    assert len(k) == 1 and np.allclose(q[k[0]], (70.0, 84.0), atol=1e-3)


# -- bad input ------------------------------------------------------------------------------


def test_blank_sketch(views):
    with pytest.raises(InputError, match=r"sketches\[1\] is blank"):
        register([views[0], np.ones_like(views[0])])


def test_single_sketch(views):
    with pytest.raises(InputError, match="at least 2"):
        register([views[0]])


@pytest.mark.parametrize(
    ("corr", "needle"),
    [
        ({(0, 5): [(10, 10, 12, 12)]}, "sketch 5"),
        ({(0, 1): [(10, 10, 500, 12)]}, "outside sketch 1"),
        ({(0, 1): [(10, np.nan, 12, 12)]}, "NaN"),
        ({(1, 1): [(10, 10, 12, 12)]}, "itself"),
        ({(0, 1): [(10, 10, 12, 12), (10, 10, 80, 90)]}, "contradict"),
        ({(0, 1): [(10, 10, 12)]}, "x_i, y_i, x_j, y_j"),
        ({"ab": [(10, 10, 12, 12)]}, "pair of sketch indices"),
    ],
)
def test_bad_correspondences(views, corr, needle):
    with pytest.raises(InputError, match=needle):
        register(views, corr)


def test_too_few_samples_is_a_registration_error(views):
    tiny = np.ones_like(views[0])
    tiny[50, 50] = 0.0
    with pytest.raises(RegistrationError, match="sketch 1"):
        register([views[0], tiny])


def test_correspondence_file(views, tmp_path):
    path = tmp_path / "points.json"
    ss.io.save_correspondences(path, {(0, 1): [(60.0, 80.0, 64.5, 81.25)]})
    sp = register(views[:2], path, iterations=1, refine=0)
    p, q, score = sp.matches(0, 1)
    assert np.any(np.hypot(p[:, 0] - 60, p[:, 1] - 80) < 1e-3)


def test_progress_reports_every_stage(views):
    seen = []
    register(
        views[:2], iterations=1, refine=1, progress=lambda done, total: seen.append((done, total))
    )
    assert seen and seen[-1][0] == seen[-1][1]


# -- user correspondences help (issue 14) ---------------------------------------------------


def _affine_of(clicks, shape):
    """The displacement field of the least-squares affine map of the clicks."""
    c = np.asarray(clicks, np.float64)
    m = np.linalg.lstsq(np.c_[c[:, :2], np.ones(len(c))], c[:, 2:], rcond=None)[0]
    ys, xs = np.mgrid[0 : shape[0], 0 : shape[1]].astype(np.float64)
    grid = np.stack([xs, ys], -1)
    return grid @ m[:2] + m[2] - grid


def _check_clicks_help(pair, clicks):
    field = register([pair.original, pair.deformed], {(0, 1): clicks}).warp_field(0, 1)
    ours = pair.registration_error(field)
    fit = pair.registration_error(_affine_of(clicks, pair.original.shape))
    for x, y, tx, ty in clicks:
        moved = np.array([x, y]) + field[int(round(y)), int(round(x))]
        # The warp passes through every click (CLICK_TOLERANCE).
        assert np.hypot(*(moved - (tx, ty))) < 1.0
    return ours, fit


def test_four_exact_clicks_beat_their_affine_fit_on_a_generated_sketch():
    image = ss.datasets.synthetic_sketches("car", views=2, seed=2, size=160).images[0]
    pair = ss.datasets.deformed_pair(image, 0.10, seed=3)
    ours, fit = _check_clicks_help(pair, pair.clicks())
    assert ours < 0.5 * fit
    assert ours < 2.0


@pytest.mark.shared
@pytest.mark.slow
@pytest.mark.parametrize("k", [27, 96, 108])
def test_four_exact_clicks_beat_their_affine_fit_on_real_shoes(shared, k):
    """Shoe sketches where the refinement, even started right, used to slide
    strokes onto their neighbours (6 to 13 px, worse than the clicks' own
    affine fit) and, for shoe 96, let go of a click lying on a stroke sample."""
    files = ss.io.list_images(shared("qmul_shoe_sketches"))
    pair = ss.datasets.deformed_pair(ss.read_image(files[k], mode="grey"), 0.10, seed=k)
    ours, fit = _check_clicks_help(pair, pair.clicks())
    assert ours < fit
    assert ours < 2.0


# -- issue 18: the new options are off by default, and off changes nothing ---------------------

#: Mean |W_ij(v) - v| over the mesh vertices of each pair of ``views``, as
#: register() gave it before the options of issue 18 (commit d871f1e).
BEFORE_ISSUE_18 = {
    (0, 1): 20.222207,
    (0, 2): 17.26028,
    (1, 0): 17.875976,
    (1, 2): 14.53604,
    (2, 0): 15.183958,
    (2, 1): 12.377118,
}


def test_with_the_new_options_off_registration_is_as_before(views):
    sp = register(views, flow_start="none", refine_from_chain=0, refine_matches=True)
    for (i, j), before in BEFORE_ISSUE_18.items():
        moved = sp.warped_vertices(i, j) - sp.meshes[i].vertices
        assert float(np.abs(moved).mean()) == pytest.approx(before, abs=1e-3)
    p = ss.sketch.RegistrationParams()
    assert (p.flow_start, p.refine_from_chain, p.refine_matches) == ("none", 0, True)
