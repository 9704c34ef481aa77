"""EmbeddingExplorer handlers: pointer, sliders, modes, throttling, editing the space."""

import datetime
import threading

import cv2
import numpy as np
import pytest

import sketchsoup_nb as ss
from sketchsoup_nb.errors import InputError, RegistrationError
from sketchsoup_nb.sketch import embedding_picture
from sketchsoup_nb.widgets import EmbeddingExplorer, picture_to_embedding


def decode(png):
    return cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED)


def as_uint8(frame):
    return (frame * 255.0 + 0.5).astype(np.uint8)


def assert_shows(png, frame):
    """The PNG is ``frame`` (render_png rounds in one fused pass: within one grey level)."""
    shown = decode(png).astype(int)
    assert shown.shape == frame.shape
    assert np.abs(shown - as_uint8(frame)).max() <= 1


def test_pointer_renders_the_sketch_under_it(small_space):
    space = small_space
    ex = EmbeddingExplorer(space, size=300, background=False)
    assert ex.frames_rendered == 1  # the centre of the space, shown at once
    _, transform = embedding_picture(space, size=300)
    before = ex.frame_png
    ex.handle_event({"type": "mousemove", "relativeX": 120, "relativeY": 170})
    xy = picture_to_embedding(120, 170, transform)
    assert np.allclose(ex.last_xy, xy) and np.allclose(ex.pointer_xy, xy)
    assert ex.frames_rendered == 2 and ex.frame_png != before
    expected = space.render(space.weights_at(xy), k=2.0)
    assert_shows(ex.frame_png, expected)
    assert np.allclose(ex.last_weights, space.weights_at(xy))


def test_the_design_space_marks_where_the_pointer_is(small_space):
    # Issue 17, item 7: the marker was drawn only on mouseup, never while moving.
    ex = EmbeddingExplorer(small_space, size=300, background=False)
    plain = embedding_picture(small_space, size=300)[0].astype(int)
    for px, py in ((120, 170), (190, 110)):
        ex.handle_event({"type": "mousemove", "relativeX": px, "relativeY": py})
        assert np.allclose(ex.marker_xy, ex.pointer_xy)
        pic = decode(ex._picture.value)[:, :, ::-1].astype(int)  # RGB
        ys, xs = np.nonzero(np.abs(pic - plain).sum(2) > 60)
        # What the marker adds is a ring of radius 7 centred on the pointer.
        assert len(xs) > 20 and abs(xs.mean() - px) < 2 and abs(ys.mean() - py) < 2
        assert np.hypot(xs - px, ys - py).max() < 11


def test_k_mode_and_source_rerender(small_space):
    space = small_space
    ex = EmbeddingExplorer(space, size=300, background=False)
    xy = space.embedding[:3].mean(0)
    ex.show_at(xy)
    w = space.weights_at(xy)
    ex.k = 0.0
    assert_shows(ex.frame_png, space.render(w, k=0.0))
    ex.mode = "single"
    ex.source = 1
    expected = space.render(w, k=0.0, mode="single", source=1)
    assert_shows(ex.frame_png, expected)
    ex._source.value = -1  # the dropdown: largest contribution
    assert ex.source == -1
    expected = space.render(w, k=0.0, mode="single")
    assert_shows(ex.frame_png, expected)


def test_per_sketch_sliders(small_space):
    space = small_space
    ex = EmbeddingExplorer(space, size=300, background=False)
    ex.interface = "sliders"
    assert [s.value for s in ex._sliders.children] == pytest.approx(ex.last_weights, abs=0.01)
    for s, v in zip(ex._sliders.children, (0.6, 0.0, 0.2, 0.0), strict=True):
        s.value = v
    w = np.array([0.75, 0.0, 0.25, 0.0])
    assert np.allclose(ex.last_weights, w) and ex.last_xy is None
    assert_shows(ex.frame_png, space.render(w))
    # The pointer does nothing in the slider interface.
    n = ex.frames_rendered
    ex.handle_event({"type": "mousemove", "relativeX": 10, "relativeY": 10})
    assert ex.frames_rendered == n


def test_throttling_keeps_one_pending_position(small_space, monkeypatch):
    space = small_space
    ex = EmbeddingExplorer(space, size=300, background=True)
    assert ex.wait(10)
    original = space.render_png
    gate, started, calls = threading.Event(), threading.Event(), []

    def slow_render_png(weights, **kwargs):
        calls.append(np.asarray(weights))
        started.set()
        assert gate.wait(10)
        return original(weights, **kwargs)

    monkeypatch.setattr(space, "render_png", slow_render_png)
    n0 = ex.frames_rendered
    positions = [(40 + 4 * t, 60 + 3 * t) for t in range(60)]
    ex.pointer_moved(*positions[0])
    assert started.wait(10)
    for px, py in positions[1:]:  # all arrive while the first frame renders
        ex.pointer_moved(px, py)
        pending_xy, pending_weights = ex.pending
        assert np.allclose(pending_xy, ex.pointer_xy) and pending_weights is None
    gate.set()
    assert ex.wait(10)
    assert ex.pending is None
    assert len(calls) == 2 and ex.frames_rendered == n0 + 2  # the first and the last only
    last = picture_to_embedding(*positions[-1], ex._transform)
    assert np.allclose(ex.last_xy, last)
    monkeypatch.undo()
    expected = space.render(space.weights_at(last))
    assert_shows(ex.frame_png, expected)


def test_render_errors_are_shown_and_do_not_stop_the_worker(small_space, monkeypatch):
    ex = EmbeddingExplorer(small_space, size=300, background=True)
    ex.wait(10)

    def broken(weights, **kwargs):
        raise InputError("broken on purpose")

    monkeypatch.setattr(small_space, "render_png", broken)
    ex.show_at((0.0, 0.0))
    assert ex.wait(10)
    assert "broken on purpose" in ex._status.value and isinstance(ex.error, InputError)
    monkeypatch.undo()
    n = ex.frames_rendered
    ex.show_at((0.0, 0.0))
    assert ex.wait(10) and ex.frames_rendered == n + 1


def test_save_png(small_space, tmp_path):
    ex = EmbeddingExplorer(small_space, size=300, background=False)
    ex.show_at(small_space.embedding[1])
    path = tmp_path / "s.png"
    ex.save_png(path)
    saved = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    assert np.array_equal(saved, decode(ex.frame_png))
    with pytest.raises(InputError, match="does not end in .png"):
        ex.save_png(tmp_path / "s.jpg")


def test_bad_input(small_space):
    ex = EmbeddingExplorer(small_space, size=300, background=False)
    with pytest.raises(InputError, match="finite"):
        ex.show_at((np.nan, 0))
    with pytest.raises(InputError, match="4 finite non-negative"):
        ex.show_weights([1, 0])
    with pytest.raises(InputError, match="all zero"):
        ex.show_weights([0, 0, 0, 0])
    with pytest.raises(InputError, match="mode must be 'blend' or 'single'"):
        ex.mode = "mix"
    with pytest.raises(InputError, match="source must be between -1 and 3"):
        ex.source = 4
    with pytest.raises(InputError, match="axis must be between 0 and 1"):
        ex.flip(2)
    with pytest.raises(InputError, match="size must be between"):
        EmbeddingExplorer(small_space, size=10)
    with pytest.raises(InputError, match="k must be between 0 and 5"):
        EmbeddingExplorer(small_space, k=9)


def test_flip_swap_and_add_a_sketch(mug, tmp_path):
    space = ss.register(mug.images[:3], iterations=1, refine=1)
    ex = EmbeddingExplorer(space, size=300, background=False)
    before = space.embedding.copy()
    picture = ex._picture.value
    ex.flip(0)
    assert np.allclose(
        space.embedding[:, 0] - space.embedding[:, 0].mean(),
        -(before[:, 0] - before[:, 0].mean()),
        atol=1e-4,
    )
    assert ex._picture.value != picture
    flipped = space.embedding.copy()
    ex.swap_axes()
    assert np.allclose(space.embedding, flipped[:, ::-1], atol=1e-4)
    # Draw over a saved interpolation and add it back (section 6).
    ex.show_at(space.embedding[:2].mean(0))
    ex.save_png(tmp_path / "mix.png")
    n = ex.frames_rendered
    new = ex.add_sketch(tmp_path / "mix.png")
    assert new == 3 and space.n == 4
    assert len(ex._sliders.children) == 4 and len(ex._source.options) == 5
    assert ex.frames_rendered == n + 1 and np.allclose(ex.last_xy, space.embedding[3])


def _upload(explorer, image):
    """Hand ``image`` (float grey) to the explorer's upload button as a PNG file."""
    png = cv2.imencode(".png", as_uint8(image))[1].tobytes()
    explorer._upload.value = (
        {
            "name": "drawn.png",
            "type": "image/png",
            "size": len(png),
            "content": memoryview(png),
            "last_modified": datetime.datetime.now(datetime.UTC),
        },
    )


def test_upload_adds_the_sketch(mug, tmp_path):
    space = ss.register(mug.images[:3], iterations=1, refine=1)
    ex = EmbeddingExplorer(space, size=300, background=False)
    _upload(ex, mug.images[3])
    assert space.n == 4 and ex._upload.value == ()
    assert "added sketch 3" in ex._status.value


@pytest.mark.parametrize(
    "ink, error, message",
    [
        (None, InputError, "is blank"),
        # One tiny dot has ink, but too few stroke samples to mesh.
        ((slice(60, 62), slice(60, 62)), RegistrationError, "point samples"),
    ],
)
def test_upload_of_an_unusable_drawing_is_shown_not_raised(small_space, ink, error, message):
    ex = EmbeddingExplorer(small_space, size=300, background=False)
    image = np.ones(small_space.shape, np.float32)
    if ink is not None:
        image[ink] = 0.0
    n = small_space.n
    with pytest.raises(error, match=message):  # what the handler turns into a status line
        small_space.add_sketch(image)
    _upload(ex, image)  # does not raise
    assert message in ex._status.value and "color:#b00" in ex._status.value
    assert small_space.n == n and ex._upload.value == ()
    assert ex._progress.layout.visibility == "hidden"
