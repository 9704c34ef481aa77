"""Far pairs through in-between sketches (issue 18, item 3; SketchSoup figure 10)."""

import cv2
import numpy as np
import pytest

import sketchsoup_nb as ss
from sketchsoup_nb.errors import InputError
from sketchsoup_nb.sketch import RegistrationParams
from sketchsoup_nb.sketch._preprocess import PAPER_SIZE
from sketchsoup_nb.sketch._refine import image_energy, ink_pyramid


@pytest.fixture(scope="module")
def arc():
    """Six generated views of a car on a 65 to 85 degree arc, their space and ground truth."""
    data = ss.datasets.synthetic_sketches("car", views=6, seed=0, size=160)
    return data, ss.register(data.images)


def _pairs(n):
    return [(i, j) for i in range(n) for j in range(n) if i != j]


def test_a_chain_is_used_only_when_it_lowers_the_image_energy(arc):
    data, space = arc
    chained = 0
    for i, j in _pairs(space.n):
        path = space.warp_path(i, j)
        assert path[0] == i and path[-1] == j and len(set(path)) == len(path)
        if len(path) > 2:
            chained += 1
            assert space.warp_energy(path) < space.warp_energy((i, j))
        else:
            np.testing.assert_array_equal(
                space.warp_field(i, j), space.warp_field(i, j, chained=False)
            )
    # Views 45 degrees apart and more are carried through in-between ones.
    assert chained >= 3


def test_chains_bring_far_views_closer_to_the_ground_truth(arc):
    data, space = arc
    direct, chained = [], []
    for i, j in _pairs(space.n):
        if abs(i - j) >= 2 and len(space.warp_path(i, j)) > 2:
            c = data.correspondences(i, j)
            for out, flag in ((direct, False), (chained, True)):
                field = space.warp_field(i, j, chained=flag)
                out.append(ss.datasets.endpoint_error(field, c[:, :2], c[:, 2:]))
    assert len(direct) >= 3
    assert np.median(chained) < np.median(direct)


def test_the_direct_warp_is_the_mesh_warp(arc):
    _, space = arc
    field = space.warp_field(0, 3, chained=False)
    expected = space.interpolator(0).field(space.warped_vertices(0, 3))
    np.testing.assert_array_equal(field, expected)


def test_identical_sketches_need_no_chain():
    img = ss.datasets.synthetic_sketches("lamp", views=1 + 1, seed=3, size=128).images[0]
    space = ss.register([img, img.copy(), img.copy()])
    for i, j in _pairs(3):
        assert space.warp_path(i, j) == (i, j)


def test_a_saved_space_chains_the_same_way(arc, tmp_path):
    _, space = arc
    space.save(tmp_path / "s.npz")
    back = ss.SketchSpace.load(tmp_path / "s.npz")
    for i, j in [(0, 3), (0, 5), (5, 1), (2, 3)]:
        assert back.warp_path(i, j) == space.warp_path(i, j)
        np.testing.assert_array_equal(back.warp_field(i, j), space.warp_field(i, j))


def test_bad_paths(arc):
    _, space = arc
    for path, needle in (((0,), "at least two"), ((0, 0), "differ"), ((0, 9), "path")):
        with pytest.raises(InputError, match=needle):
            space.warp_energy(path)


# -- the optical-flow start: off by default, and off changes nothing ---------------------------


def test_the_flow_start_is_off_by_default_and_old_files_lack_it(monkeypatch):
    assert RegistrationParams().flow_start == "none"
    saved = RegistrationParams().to_dict()
    del saved["flow_start"]
    assert RegistrationParams.from_saved(saved) == RegistrationParams()
    with pytest.raises(InputError, match="flow_start"):
        RegistrationParams(flow_start="farneback")


def test_with_the_flow_start_off_no_flow_is_computed(monkeypatch):
    from sketchsoup_nb.sketch import _engine

    def refuse(*args):
        raise AssertionError("flow computed with flow_start='none'")

    monkeypatch.setattr(_engine, "flow_field", refuse)
    views = ss.datasets.synthetic_sketches("mug", views=2, seed=1, size=96).images
    ss.register(views)


# -- refining from chains, and from optical flow: a start is kept only when it is better ------


def _fine_energy(space, i, j):
    """The image energy the engine chooses between refined starts by (its finest level)."""
    h, w = space.shape
    sigma = max(0.7, space.params.refine_sigmas[-1] * max(h, w) / PAPER_SIZE)
    level_i, level_j = (ink_pyramid(space.filtered[s], [sigma])[0] for s in (i, j))
    return image_energy(space.interpolator(i), space.warped_vertices(i, j), level_i, level_j)


@pytest.fixture(scope="module")
def arc_refined(arc):
    data, _ = arc
    return ss.register(data.images[:4], refine_from_chain=1)


def test_refining_from_chains_only_replaces_warps_by_better_aligned_ones(arc, arc_refined):
    data, _ = arc
    plain = ss.register(data.images[:4])
    replaced = 0
    for i, j in _pairs(4):
        before, after = _fine_energy(plain, i, j), _fine_energy(arc_refined, i, j)
        assert after <= before + 1e-9
        replaced += after < before
    assert replaced >= 2


def test_three_views_together_give_a_better_outer_pair_than_the_pair_alone(arc):
    data, _ = arc
    c = data.correspondences(0, 2)
    pair = ss.register([data.images[0], data.images[2]])
    three = ss.register([data.images[k] for k in (0, 1, 2)], refine_from_chain=1)
    alone = ss.datasets.endpoint_error(pair.warp_field(0, 1), c[:, :2], c[:, 2:])
    joint = ss.datasets.endpoint_error(three.warp_field(0, 2), c[:, :2], c[:, 2:])
    assert joint < alone


def test_a_flow_start_is_kept_only_when_it_ends_better_aligned():
    views = ss.datasets.synthetic_sketches("mug", views=2, seed=1, size=96).images
    plain = ss.register(views, refine=2)
    flow = ss.register(views, refine=2, flow_start="dis")
    for i, j in _pairs(2):
        assert _fine_energy(flow, i, j) <= _fine_energy(plain, i, j) + 1e-9


def test_a_chained_warp_is_drawn_without_scattered_ink(arc):
    # Inverting the composed field scattered ink far from the target where the
    # composition folds (up to 9 % of the ink here); the picture is now moved by
    # each direct warp in turn, and strays no more than the direct warp does.
    from sketchsoup_nb._fields import forward_warp
    from sketchsoup_nb.sketch import warped_sketch

    data, space = arc

    def stray(image, j):
        moved = image < 0.6
        target = (space.images[j] < 0.6).astype(np.uint8)
        far = cv2.distanceTransform(1 - target, cv2.DIST_L2, 3) > 15
        return (moved & far).sum() / max(moved.sum(), 1)

    pairs = [(i, j) for i in range(space.n) for j in range(space.n) if i != j]
    chained = [(i, j) for i, j in pairs if len(space.warp_path(i, j)) > 2]
    assert chained
    now, inverted = [], []
    for i, j in chained:
        now.append(stray(warped_sketch(space, i, j), j))
        inverted.append(stray(forward_warp(space.images[i], space.warp_field(i, j)), j))
        direct = stray(warped_sketch(space, i, j, chained=False), j)
        assert now[-1] <= direct + 0.01, (i, j, space.warp_path(i, j), now[-1], direct)
    assert sum(now) < 0.6 * sum(inverted)
