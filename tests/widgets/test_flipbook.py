"""FlipBook: frames, playback state, export and the kernel-free HTML player."""

import base64

import imageio.v2 as imageio
import numpy as np
import pytest

from sketchsoup_nb.errors import InputError
from sketchsoup_nb.widgets import FlipBook


@pytest.fixture
def frames():
    out = []
    for t in range(5):
        f = np.full((24, 32), 255, np.uint8)
        f[:, 4 + 5 * t] = 0
        out.append(f)
    return out


def test_frame_slider_swaps_the_image(frames):
    book = FlipBook(frames, fps=10)
    assert book.n == 5 and book._image.value == book.pngs[0]
    book._slider.value = 3
    assert book.frame == 3 and book._image.value == book.pngs[3]
    book.fps = 4
    assert book._play.interval == 250
    book.loop = False
    assert book._play.repeat is False


def test_to_html_holds_every_frame(frames):
    book = FlipBook(frames, fps=8)
    page = book.to_html(full=True)
    assert page.startswith("<!DOCTYPE html>")
    for png in book.pngs:
        assert base64.b64encode(png).decode() in page
    assert len(set(book.pngs)) == 5
    assert 'value="8"' in page and "setInterval" in page
    assert book.to_html().startswith('<div id="sketchsoup-flipbook-')


@pytest.mark.parametrize("suffix", [".gif", ".mp4", ".html"])
def test_export(frames, tmp_path, suffix):
    book = FlipBook([np.stack([f] * 3, -1) for f in frames], fps=5)
    path = tmp_path / f"book{suffix}"
    assert book.save(path) == 5
    if suffix == ".gif":
        assert len(imageio.mimread(path)) == 5
    assert path.stat().st_size > 0


def test_bad_input(frames):
    with pytest.raises(InputError, match="at least one frame"):
        FlipBook([])
    with pytest.raises(InputError, match="frames\\[1\\] has shape"):
        FlipBook([frames[0], np.zeros((5, 5), np.uint8)])
    with pytest.raises(InputError, match="frames\\[0\\]"):
        FlipBook([np.full((4, 4), 3.0)])
    with pytest.raises(InputError, match="single 2-D array"):
        FlipBook(frames[0])
    with pytest.raises(InputError, match="fps must be between"):
        FlipBook(frames, fps=0)
    book = FlipBook(frames)
    with pytest.raises(InputError, match="frame must be between 0 and 4"):
        book.frame = 5
    with pytest.raises(InputError, match="animation path"):
        book.save("book.txt")


def test_export_errors_are_shown_escaped(frames, tmp_path):
    book = FlipBook(frames, path=str(tmp_path / "first.gif"))
    assert book._path.value.endswith("first.gif")
    book._path.value = "<b>book</b>.txt"
    book._export.click()  # the button's handler: the error goes to the status line
    assert "unsupported extension" in book._status.value
    assert "&lt;b&gt;book&lt;/b&gt;.txt" in book._status.value and "<b>" not in book._status.value


def test_set_frames_replaces_the_frames_and_resets(frames):
    book = FlipBook(frames, fps=10)
    book.frame = 4
    other = [np.zeros((10, 12, 3), np.uint8), np.full((10, 12, 3), 200, np.uint8)]
    book.set_frames(other)
    assert book.n == 2 and book.frame == 0 and book._slider.max == 1 and book._play.max == 1
    assert book._image.value == book.pngs[0] and book._image.layout.width == "12px"
    with pytest.raises(InputError, match="frames is empty"):
        book.set_frames([])
    assert book.n == 2  # a bad call leaves the player as it was
