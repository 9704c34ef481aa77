import numpy as np
import pytest

from sketchsoup_nb.datasets import deformed_pair, endpoint_error, synthetic_sketches
from sketchsoup_nb.errors import InputError


@pytest.fixture(scope="module")
def sketch():
    return synthetic_sketches("mug", views=2, seed=3, size=256).images[0]


@pytest.mark.parametrize("amplitude", [0.0, 0.06, 0.10])
def test_truth_maps_original_ink_onto_deformed_ink(sketch, amplitude):
    pair = deformed_pair(sketch, amplitude, seed=1, erase=0.0, hatching=False)
    h, w = sketch.shape
    mag = np.hypot(pair.truth[..., 0], pair.truth[..., 1])
    assert mag.max() <= amplitude * max(h, w) * 1.05 + 1e-3
    if amplitude:
        assert mag.max() > 0.8 * amplitude * max(h, w)
    ys, xs = np.nonzero(sketch < 0.3)
    tx = np.rint(xs + pair.truth[ys, xs, 0]).astype(int).clip(0, w - 1)
    ty = np.rint(ys + pair.truth[ys, xs, 1]).astype(int).clip(0, h - 1)
    # Where the original has dark ink, the deformed copy has ink at the mapped place.
    assert np.mean(pair.deformed[ty, tx] < 0.6) > 0.9


def test_deterministic_and_seeded(sketch):
    a = deformed_pair(sketch, 0.06, seed=2)
    b = deformed_pair(sketch, 0.06, seed=2)
    c = deformed_pair(sketch, 0.06, seed=3)
    np.testing.assert_array_equal(a.deformed, b.deformed)
    assert not np.array_equal(a.truth, c.truth)


def test_erase_and_hatching_change_the_ink(sketch):
    plain = deformed_pair(sketch, 0.06, seed=2, erase=0.0, hatching=False)
    messy = deformed_pair(sketch, 0.06, seed=2, erase=0.1, hatching=True)
    assert not np.array_equal(plain.deformed, messy.deformed)
    np.testing.assert_array_equal(plain.truth, messy.truth)


def test_bad_arguments(sketch):
    with pytest.raises(InputError, match="amplitude"):
        deformed_pair(sketch, 0.9)
    with pytest.raises(InputError, match="erase"):
        deformed_pair(sketch, 0.05, erase=2.0)


def test_registration_error_is_zero_for_the_truth(sketch):
    pair = deformed_pair(sketch, 0.06, seed=1)
    assert pair.registration_error(pair.truth) == 0.0
    ys, xs = np.nonzero(sketch < 0.5)
    unmoved = np.median(np.hypot(*pair.truth[ys, xs].T))
    assert pair.registration_error(np.zeros_like(pair.truth)) == pytest.approx(unmoved)


def test_endpoint_error_rounds_to_the_nearest_pixel_and_checks_shapes():
    field = np.zeros((4, 5, 2), np.float32)
    field[1, 2] = (3.0, 4.0)
    # (2.4, 0.6) reads the field at pixel (2, 1); points off the image read the border.
    assert endpoint_error(field, [[2.4, 0.6]], [[2.4, 0.6]]) == 5.0
    assert endpoint_error(field, [[-7.0, 9.0]], [[-7.0, 9.0]]) == 0.0
    with pytest.raises(InputError, match=r"\(H, W, 2\)"):
        endpoint_error(field[..., 0], [[0, 0]], [[0, 0]])
    with pytest.raises(InputError, match="two \\(K, 2\\) arrays"):
        endpoint_error(field, [[0, 0]], [[0, 0], [1, 1]])
    with pytest.raises(InputError, match="at least one point"):
        endpoint_error(field, np.zeros((0, 2)), np.zeros((0, 2)))


@pytest.mark.parametrize("k", [1, 4, 7])
def test_clicks_are_ink_points_spread_out_with_their_true_partners(sketch, k):
    pair = deformed_pair(sketch, 0.10, seed=2)
    clicks = np.array(pair.clicks(k))
    h, w = sketch.shape
    assert clicks.shape == (k, 4)
    xs, ys = clicks[:, 0].astype(int), clicks[:, 1].astype(int)
    assert (pair.original[ys, xs] < 0.5).all()
    np.testing.assert_allclose(clicks[:, 2:] - clicks[:, :2], pair.truth[ys, xs])
    assert (clicks[:, 2] >= 0).all() and (clicks[:, 2] <= w - 1).all()
    assert (clicks[:, 3] >= 0).all() and (clicks[:, 3] <= h - 1).all()
    if k > 1:
        gaps = np.linalg.norm(clicks[:, None, :2] - clicks[None, :, :2], axis=2)
        assert gaps[~np.eye(k, dtype=bool)].min() > 0.05 * max(h, w)
    with pytest.raises(InputError, match="k"):
        pair.clicks(0)
