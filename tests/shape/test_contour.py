import numpy as np
import pytest

from sketchsoup_nb.errors import InputError
from sketchsoup_nb.shape import contour, foreground_mask
from sketchsoup_nb.shape._contour import signed_area


def _rect(h=80, w=100, box=(20, 60, 15, 85)):
    m = np.zeros((h, w), bool)
    m[box[0] : box[1], box[2] : box[3]] = True
    return m


@pytest.mark.parametrize("M", [3, 50, 100, 137])
@pytest.mark.parametrize("dtype", [bool, np.uint8, np.float32])
def test_contour_shape_orientation_spacing(M, dtype):
    mask = _rect()
    image = (mask * (255 if dtype == np.uint8 else 1)).astype(dtype)
    xy = contour(image, M)
    assert xy.shape == (M, 2) and xy.dtype == np.float64
    assert signed_area(xy) < 0  # counter-clockwise on screen
    step = np.linalg.norm(np.diff(xy, axis=0, append=xy[:1]), axis=1)
    if M >= 50:
        assert step.std() < 0.1 * step.mean()  # evenly spaced (corners cut a little)
    assert xy[:, 1].min() >= 19 and xy[:, 1].max() <= 60
    assert np.argmin(xy[:, 1]) in (0, M - 1) or xy[0, 1] <= xy[:, 1].min() + 1e-6


def test_polarity_by_border(shapes):
    mask = shapes.u_shape()
    white_on_black = contour(mask.astype(np.uint8) * 255)
    black_on_white = contour((~mask).astype(np.uint8) * 255)
    np.testing.assert_allclose(white_on_black, black_on_white)


def test_alpha_channel_and_near_white_photo():
    mask = _rect()
    rgba = np.ones(mask.shape + (4,), np.float32)
    rgba[..., :3] = 0.3
    rgba[..., 3] = mask
    np.testing.assert_array_equal(foreground_mask(rgba), mask)
    photo = np.ones(mask.shape + (3,), np.float32)
    rng = np.random.default_rng(0)
    photo[mask] = rng.uniform(0.0, 0.9, (mask.sum(), 3))
    np.testing.assert_array_equal(foreground_mask(photo), mask)


def test_touching_border_is_closed_along_the_frame():
    mask = _rect(box=(0, 60, 15, 85))
    xy = contour(mask)
    assert np.isfinite(xy).all() and xy[:, 1].min() == pytest.approx(0, abs=0.5)
    with pytest.raises(InputError, match="touches the image border"):
        contour(mask, border="raise")


def test_largest_component_and_holes():
    mask = _rect()
    mask[2:6, 2:6] = True  # a speck
    mask[35:45, 40:60] = False  # a hole
    outer = contour(mask)
    assert outer[:, 0].min() > 10
    loops = contour(mask, holes=True)
    assert len(loops) == 2 and sum(len(x) for x in loops) == 100
    assert signed_area(loops[0]) < 0 < signed_area(loops[1])


def test_real_mpeg7_file(shared):
    from sketchsoup_nb.io import read_image

    image = read_image(shared("mpeg7_ce_shape1", "apple-1.png"), mode="grey")
    xy = contour(image)
    assert xy.shape == (100, 2) and signed_area(xy) < 0


@pytest.mark.parametrize(
    "image, message",
    [
        (np.zeros((40, 40), bool), "blank"),
        (np.full((40, 40), 0.7, np.float32), "blank"),
        (np.random.default_rng(1).random((60, 60)).astype(np.float32), "not a silhouette"),
        (np.tile(np.linspace(0, 1, 60, dtype=np.float32), (60, 1)), "not a silhouette"),
    ],
)
def test_bad_images(image, message):
    with pytest.raises(InputError, match=message):
        contour(image)


def test_empty_mask_with_threshold():
    with pytest.raises(InputError, match="empty"):
        contour(np.full((40, 40), 0.2, np.float32), threshold=0.5)


def test_too_small():
    mask = np.zeros((60, 60), bool)
    mask[28:33, 28:33] = True
    with pytest.raises(InputError, match="too small"):
        contour(mask, M=100)
    assert contour(mask, M=10).shape == (10, 2)


def test_equal_components():
    mask = np.zeros((60, 100), bool)
    mask[20:40, 10:40] = True
    mask[20:40, 60:90] = True
    with pytest.raises(InputError, match="nearly equal"):
        contour(mask)


@pytest.mark.parametrize(
    "kwargs", [{"M": 2}, {"M": 10.5}, {"smooth": -1}, {"border": "wrap"}, {"threshold": 1.0}]
)
def test_bad_arguments(kwargs):
    with pytest.raises(InputError):
        contour(_rect(), **kwargs)
