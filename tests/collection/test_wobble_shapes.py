"""De-wobbling that keeps shapes whole (issue 15): bounded warps, stretch, the report."""

import numpy as np
import pytest

import sketchsoup_nb.datasets as datasets
from sketchsoup_nb.collection._sequence import Sequence
from sketchsoup_nb.collection._wobble import (
    FRACTIONS,
    bounded_targets,
    candidate_contours,
    mask_iou,
    settle,
    warp_mask,
    warp_stretch,
)
from sketchsoup_nb.errors import InputError


def _square(lo=20, hi=40, per_side=8):
    t = np.linspace(0, 1, per_side, endpoint=False)[:, None]
    a, b, c, d = (np.array(v, float) for v in ([lo, lo], [hi, lo], [hi, hi], [lo, hi]))
    return np.vstack([a + t * (b - a), b + t * (c - b), c + t * (d - c), d + t * (a - d)])


def _square_mask(lo=20, hi=40, size=60):
    mask = np.zeros((size, size), bool)
    mask[lo:hi, lo:hi] = True
    return mask


@pytest.fixture(scope="module")
def bottles():
    """Five generated bottles (thin necks) far apart in shape: an unbounded warp breaks them."""
    data = datasets.synthetic_silhouettes(5, "bottle", seed=0, size=128)
    return Sequence.from_images(data.images, M=60).align()


@pytest.mark.parametrize("kind", ["similarity", "rigid"])
def test_stretch_of_a_rigid_motion_is_one(kind):
    mask, square = _square_mask(), _square()
    assert warp_stretch(mask, square, square, kind=kind, grid=4) == pytest.approx(1.0)
    turn = np.array([[np.cos(0.4), -np.sin(0.4)], [np.sin(0.4), np.cos(0.4)]])
    moved = (square - 30) @ turn.T + [33, 28]
    assert warp_stretch(mask, square, moved, kind=kind, grid=4) == pytest.approx(1.0)


def test_stretch_of_a_scaling_is_its_factor_or_its_inverse():
    mask, square = _square_mask(), _square()
    centre = square.mean(0)
    for factor in (1.3, 0.5):  # lengthening by 1.3, or shortening by 2
        moved = centre + factor * (square - centre)
        expected = max(factor, 1 / factor)
        assert warp_stretch(mask, square, moved, grid=4) == pytest.approx(expected)


def test_stretch_of_a_fold_is_large():
    mask, square = _square_mask(), _square()
    folded = square.copy()
    folded[:8, 1] += 30.0  # the top side pushed through the bottom one
    for kind in ("similarity", "rigid"):
        warped = warp_mask(mask, square, folded, kind=kind, grid=4)
        assert warp_stretch(warped, square, folded, kind=kind, grid=4) > 50.0


def test_bounded_targets_keep_both_bounds_and_move_as_far_as_allowed():
    mask, square = _square_mask(), _square()
    centre = square.mean(0)
    far = centre + 2.0 * (square - centre)  # twice the size: stretch 2, IoU 0.25
    targets, s = bounded_targets(mask, square, far, kind="rigid", grid=4)
    assert 0.0 < s < 1.0
    warped = warp_mask(mask, square, targets, kind="rigid", grid=4)
    assert mask_iou(warped, mask) >= 0.95
    assert warp_stretch(warped, square, targets, kind="rigid", grid=4) <= 1.5
    # a move within the bounds is kept whole
    big, big_mask = _square(20, 80), _square_mask(20, 80, size=100)
    near = big + [1.0, 0.0]  # IoU 59 / 61
    np.testing.assert_allclose(bounded_targets(big_mask, big, near, grid=4)[0], near)


def test_candidates_start_at_the_contour_and_stay_within_bounds():
    mask, square = _square_mask(), _square()
    centre = square.mean(0)
    cands = candidate_contours(mask, square, centre + 2.0 * (square - centre), grid=4)
    assert 2 <= len(cands) <= len(FRACTIONS)
    np.testing.assert_array_equal(cands[0], square)
    for q in cands:
        warped = warp_mask(mask, square, q, kind="rigid", grid=4)
        assert mask_iou(warped, mask) >= 0.95
        assert warp_stretch(warped, square, q, kind="rigid", grid=4) <= 1.5


def test_settle_never_raises_the_energy_and_finds_the_straight_trajectory():
    # Three squares in a row, the middle one pushed 6 px off the line: its
    # candidates are 0, 3 and 6 px back.
    base = _square()
    c = np.stack([base, base + [10.0, 6.0], base + [20.0, 0.0]])
    fwd, bwd = c[1:].copy(), c[:-1].copy()
    cands = [c[0][None], np.stack([c[1], c[1] - [0, 3.0], c[1] - [0, 6.0]]), c[2][None]]
    choice, out, f2, b2 = settle(c, fwd, bwd, cands, kind="rigid")
    assert list(choice) == [0, 2, 0]
    np.testing.assert_allclose(out[1], base + [10.0, 0.0], atol=1e-9)
    # correspondences carried: the partners on image 1 moved with it
    np.testing.assert_allclose(f2[0], out[1], atol=1e-6)
    np.testing.assert_allclose(b2[1], out[1], atol=1e-6)
    with pytest.raises(InputError, match="candidates"):
        settle(c, fwd, bwd, cands[:2])


def test_dewobbled_bottles_keep_their_shape_and_get_smoother(bottles):
    done = bottles.dewobble()
    report = done.dewobble_report()
    assert set(report) == {"iou", "stretch"}
    for values in report.values():
        assert values.dtype == np.float64 and values.shape == (len(bottles),)
        assert values[0] == values[-1] == 1.0
    assert report["iou"].min() >= 0.95
    assert report["stretch"].max() <= 1.5
    assert done.energy("dewobbled") < done.energy("aligned")
    aligned = done.stages["aligned"]
    for k in range(1, len(bottles) - 1):
        assert report["iou"][k] == mask_iou(done.masks[k], aligned.masks[k])


def test_the_unbounded_warp_breaks_the_same_bottles(bottles):
    """What the bounds prevent: the paper's warp all the way to the smoothed contours."""
    free = bottles.dewobble(mls="similarity", max_stretch=1e12, min_iou=0.0)
    report = free.dewobble_report()
    assert report["iou"].min() < 0.8
    assert report["stretch"].max() > 1.5


def test_no_filter_pass_leaves_the_images_as_they_were(bottles):
    done = bottles.dewobble(iterations=0)
    for k in range(len(bottles)):
        np.testing.assert_array_equal(done.images[k], bottles.images[k])
        np.testing.assert_array_equal(done.masks[k], bottles.masks[k])
    assert done.energy("dewobbled") == pytest.approx(done.energy("aligned"))


def test_report_needs_a_dewobbled_stage(bottles):
    with pytest.raises(InputError, match="dewobbled"):
        bottles.dewobble_report()
    # and the colour stage after it keeps the report
    final = bottles.dewobble(iterations=2).stabilise_colour()
    assert final.dewobble_report()["iou"].min() >= 0.95


def test_two_images_have_nothing_to_dewobble():
    data = datasets.synthetic_silhouettes(2, "fish", seed=3, size=96, dims=1)
    done = Sequence.from_images(data.images, M=40).dewobble(iterations=2)
    report = done.dewobble_report()
    np.testing.assert_array_equal(report["iou"], [1.0, 1.0])
    np.testing.assert_array_equal(report["stretch"], [1.0, 1.0])


#: A smooth path of the benchmark (benchmarks/dewobble.py, horses #3): seven
#: Weizmann horses from trotting to standing, where the paper's warp bends legs.
HORSES = ["horse147", "horse251", "horse065", "horse034", "horse153", "horse014", "horse281"]


@pytest.mark.shared
def test_real_horses_stay_whole_and_get_smoother(shared):
    from sketchsoup_nb import io

    folder = shared("weizmann_horses", "fg_white")
    images = [io.read_image(folder / f"{name}.png", mode="rgba") for name in HORSES]
    aligned = Sequence.from_images(images, names=HORSES).align()
    done = aligned.dewobble()
    report = done.dewobble_report()
    assert report["iou"].min() >= 0.95 and report["stretch"].max() <= 1.5
    assert done.energy("dewobbled") < done.energy("aligned")
    # unbounded, the same choice moves them much further
    free = aligned.dewobble(mls="similarity", max_stretch=1e12, min_iou=0.0).dewobble_report()
    assert free["iou"].min() < 0.9
