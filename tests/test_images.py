"""The one float-to-uint8 rule, and the writers and pictures that follow it."""

import cv2
import numpy as np
import pytest

from sketchsoup_nb import io
from sketchsoup_nb._images import (
    MIN_TEXT_SCALE,
    drawable_text,
    fit_text,
    levels_to_uint8,
    put_text,
    to_uint8,
)
from sketchsoup_nb.widgets import to_png


def test_clips_scales_and_rounds_half_to_even():
    # k + 0.5 levels exactly: 0.5 and 2.5 go down to the even level, 1.5 up.
    halves = np.array([0.5, 1.5, 2.5, 253.5], np.float64) / 255.0
    assert to_uint8(halves).tolist() == np.rint(halves * 255).astype(int).tolist()
    assert levels_to_uint8(np.array([0.5, 1.5, 2.5, 253.5])).tolist() == [0, 2, 2, 254]
    assert to_uint8(np.array([-1.0, 0.0, 1.0, 2.0])).tolist() == [0, 0, 255, 255]
    assert to_uint8(np.array([np.nextafter(1 / 510, 0)])).tolist() == [0]


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_every_level_round_trips(dtype):
    levels = np.arange(256, dtype=np.uint8)
    assert np.array_equal(to_uint8(levels.astype(dtype) / 255), levels)
    assert to_uint8(levels.astype(dtype)).dtype == np.uint8


def test_writers_and_widgets_use_the_rule(tmp_path):
    rng = np.random.default_rng(0)
    img = rng.random((16, 20)).astype(np.float32)
    img[0, :4] = np.array([0.5, 1.5, 2.5, 3.5]) / 255  # near-halves: rounding matters
    expected = to_uint8(img)
    io.save_image(tmp_path / "a.png", img)
    assert np.array_equal(cv2.imread(str(tmp_path / "a.png"), cv2.IMREAD_GRAYSCALE), expected)
    png = np.frombuffer(to_png(img), np.uint8)
    assert np.array_equal(cv2.imdecode(png, cv2.IMREAD_GRAYSCALE), expected)


def test_any_caption_can_be_drawn():
    # A lone surrogate (a file name that is not UTF-8) segfaulted cv2.putText.
    img = np.full((20, 120, 3), 255, np.uint8)
    put_text(img, "fish_\udcff\udcfe é", (2, 15), 0.4, (0, 0, 0))
    assert (img < 128).any()
    assert drawable_text("fish_\udcff é") == "fish_? ?"


def test_a_caption_is_shrunk_to_fit_before_it_is_cut():
    # Issue 17, item 7: "aligned: fish_0023" was cut to "aligned: fish_0" under a thumbnail.
    def wide(text, scale):
        return cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)[0][0]

    assert fit_text("a", 92, 0.4) == ("a", 0.4)
    text, scale = fit_text("aligned: fish_0023", 92, 0.4)
    assert text == "aligned: fish_0023" and MIN_TEXT_SCALE <= scale < 0.4
    assert wide(text, scale) <= 92
    text, scale = fit_text("colour: fish_0001_with_a_very_long_name", 92, 0.4)
    assert scale == MIN_TEXT_SCALE and text.endswith("~") and wide(text, scale) <= 92
