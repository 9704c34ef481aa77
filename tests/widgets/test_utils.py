"""Pure helpers: PNG encoding and the explicit pixel mapping."""

import cv2
import numpy as np
import pytest

from sketchsoup_nb.errors import InputError
from sketchsoup_nb.widgets import _utils


def decode(png):
    return cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED)


@pytest.mark.parametrize("dtype", [np.uint8, np.float32, np.float64])
def test_png_round_trip_grey(dtype):
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, (17, 23)).astype(np.uint8)
    data = img if dtype == np.uint8 else (img / 255.0).astype(dtype)
    assert np.array_equal(decode(_utils.to_png(data)), img)


def test_png_round_trip_rgb_keeps_channel_order():
    img = np.zeros((5, 7, 3), np.uint8)
    img[..., 0] = 200  # red
    out = decode(_utils.to_png(img))[..., ::-1]  # cv2 decodes to BGR
    assert np.array_equal(out, img)


@pytest.mark.parametrize(
    "bad",
    [np.full((4, 4), 2.0), np.full((4, 4), np.nan), np.zeros((4, 4, 2)), np.zeros((4, 4), "i8")],
)
def test_png_bad_input(bad):
    with pytest.raises(InputError):
        _utils.to_png(bad)


@pytest.mark.parametrize("zoom", [1, 2, 3, 4])
def test_display_pixel_centres_map_to_image_pixels(zoom):
    # The centre display pixel of image pixel c (odd zoom), or the two around
    # it (even zoom), map to within a quarter pixel of c.
    for c in (0, 5, 63):
        px = c * zoom + zoom // 2
        x, y = _utils.display_to_image(px, px, zoom=zoom, shape=(64, 64))
        assert abs(x - c) <= 0.25 + 1e-9 and x == y
        back = _utils.image_to_display(x, y, zoom=zoom)
        assert back == pytest.approx((px, px))


def test_display_to_image_clamps_to_the_image():
    assert _utils.display_to_image(-3, 500, zoom=2, shape=(100, 200)) == (-0.5, 99.5)


def test_event_to_display_rescales_by_the_bounding_rectangle():
    ev = {"relativeX": 50, "relativeY": 20, "boundingRectWidth": 100, "boundingRectHeight": 50}
    assert _utils.event_to_display(ev, (200, 100)) == (100.0, 40.0)
    assert _utils.event_to_display({"relativeX": 3, "relativeY": 4}, (10, 10)) == (3.0, 4.0)
    with pytest.raises(InputError, match="relativeX"):
        _utils.event_to_display({"type": "click"}, (10, 10))


def test_picture_and_embedding_maps_are_inverse():
    t = (12.5, np.array([30.0, -4.0]))
    xy = _utils.picture_to_embedding(80, 21, t)
    assert np.allclose(_utils.embedding_to_picture(xy, t), [80, 21])


def test_draw_marks_size_and_colour():
    img = np.ones((20, 30), np.float32)
    pic = _utils.draw_marks(img, [(10, 5, "1", (230, 25, 75), "point")], zoom=3, radius=4)
    assert pic.shape == (60, 90, 3) and pic.dtype == np.uint8
    cx, cy = _utils.image_to_display(10, 5, zoom=3)
    assert tuple(pic[round(cy), round(cx)]) != (255, 255, 255)


def test_check_position():
    assert _utils.check_position(-0.5, 9.5, (10, 10), "p") == (-0.5, 9.5)
    with pytest.raises(InputError, match="outside the sketch, which is 10x10"):
        _utils.check_position(10, 0, (10, 10), "p")


def test_report_errors_shows_package_errors_and_lets_bugs_through():
    from types import SimpleNamespace

    from sketchsoup_nb.errors import NoPathError

    status, undone = SimpleNamespace(value=""), []

    def fail(exc):
        raise exc

    assert _utils.report_errors(status, lambda x: x + 1, 1) == 2 and status.value == ""
    error = NoPathError("no path <a> to <b>")
    _utils.report_errors(status, fail, error, on_error=lambda: undone.append(True))
    assert status.value == _utils.error_html(error) and undone == [True]
    assert "&lt;a&gt;" in status.value and "<a>" not in status.value
    with pytest.raises(ZeroDivisionError):
        _utils.report_errors(status, fail, ZeroDivisionError("a bug"))


def test_grid_and_strip_pictures_lay_out_the_thumbnails():
    side = 20
    thumbs = [np.full((side, side, 3), 10 * k, np.uint8) for k in range(5)]
    kw = dict(columns=3, rows=2, cell=side)
    pic = _utils.grid_picture(thumbs, list("abcde"), outlines=[None, (1, 2, 3)] + [None] * 3, **kw)
    assert pic.shape[1::-1] == _utils.grid_size(**kw)
    gap, label = _utils.GRID_GAP, _utils.GRID_LABEL
    for k in range(5):
        r, c = divmod(k, 3)
        x, y = gap + c * (side + gap), gap + r * (side + label + gap)
        assert _utils.grid_cell_at(x, y, **kw) == (c, r)
        assert (pic[y : y + side, x : x + side] == 10 * k).all()
    x = gap + side + gap
    # The outline frames cell 1 from 1 to 5 px outside it; cell 0 has none.
    assert pic[gap - 1, x + 5].tolist() == pic[gap - 5, x + 5].tolist() == [1, 2, 3]
    assert pic[gap - 1, gap + 5].tolist() == [255, 255, 255]
    rows = _utils.strip_picture(thumbs, per_row=2)
    assert rows.shape == (3 * side, 2 * side, 3)
    assert (rows[2 * side :, side:] == 255).all()  # the last row is filled with white
    framed = _utils.strip_picture(thumbs, border=3, selected=4)
    assert framed.shape == (side + 6, 5 * (side + 6), 3)
    assert framed[0, 4 * (side + 6)].tolist() == list(_utils.STRIP_SELECTED)
    assert (framed[3:-3, 3 : 3 + side] == 0).all()
