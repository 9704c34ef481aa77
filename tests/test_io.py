import json
import os
import sys

import cv2
import numpy as np
import pytest

import sketchsoup_nb as ss
from sketchsoup_nb import io
from sketchsoup_nb.errors import FormatError, InputError


def _gradient(h=24, w=32, channels=1, depth=np.uint8):
    top = np.iinfo(depth).max
    y, x = np.mgrid[0:h, 0:w]
    base = (x / (w - 1) * 0.8 + y / (h - 1) * 0.2) * top
    planes = [base, base[::-1], base[:, ::-1], np.full_like(base, top * 0.5)][:channels]
    img = np.stack(planes, axis=2) if channels > 1 else base
    return np.round(img).astype(depth)


def _write(path, rgb_like):
    """Write an RGB(A)/grey array with cv2, converting to BGR(A)."""
    a = rgb_like
    if a.ndim == 3 and a.shape[2] == 3:
        a = a[:, :, ::-1]
    elif a.ndim == 3 and a.shape[2] == 4:
        a = a[:, :, [2, 1, 0, 3]]
    assert cv2.imwrite(str(path), np.ascontiguousarray(a))
    return path


LOSSLESS = [
    (".png", 1, np.uint8),
    (".png", 3, np.uint8),
    (".png", 4, np.uint8),
    (".png", 1, np.uint16),
    (".png", 3, np.uint16),
    (".png", 4, np.uint16),
    (".tif", 1, np.uint8),
    (".tif", 3, np.uint8),
    (".tiff", 1, np.uint16),
    (".tif", 3, np.uint16),
    (".bmp", 1, np.uint8),
    (".bmp", 3, np.uint8),
]


@pytest.mark.parametrize(("ext", "channels", "depth"), LOSSLESS)
def test_lossless_formats_round_trip_exactly(tmp_path, ext, channels, depth):
    img = _gradient(channels=channels, depth=depth)
    path = _write(tmp_path / f"g{ext}", img)
    rgba = io.read_image(path, mode="rgba")
    assert rgba.dtype == np.float32 and rgba.shape == (24, 32, 4)
    top = np.iinfo(depth).max
    expected = img.astype(np.float64) / top
    if channels == 1:
        np.testing.assert_allclose(rgba[:, :, 0], expected, atol=1e-6)
        np.testing.assert_allclose(rgba[:, :, 2], expected, atol=1e-6)
    else:
        np.testing.assert_allclose(rgba[:, :, :channels], expected, atol=1e-6)
    if channels < 4:
        assert (rgba[:, :, 3] == 1).all()


@pytest.mark.parametrize(
    ("ext", "channels"), [(".jpg", 1), (".jpeg", 3), (".webp", 3), (".webp", 4)]
)
def test_lossy_formats_read_close(tmp_path, ext, channels):
    img = _gradient(channels=channels)
    path = tmp_path / f"g{ext}"
    a = img if channels == 1 else (img[:, :, ::-1] if channels == 3 else img[:, :, [2, 1, 0, 3]])
    assert cv2.imwrite(
        str(path),
        np.ascontiguousarray(a),
        [cv2.IMWRITE_JPEG_QUALITY, 100, cv2.IMWRITE_WEBP_QUALITY, 101],
    )
    rgba = io.read_image(path, mode="rgba")
    expected = img.astype(np.float64) / 255
    got = rgba[:, :, 0] if channels == 1 else rgba[:, :, :channels]
    assert np.abs(got - expected).mean() < 0.03


def test_rgba_is_composited_on_white(tmp_path):
    img = np.zeros((16, 16, 4), np.uint8)
    img[..., 0] = 255  # pure red
    img[:, :8, 3] = 255  # left half opaque, right half transparent
    img[:, 8:, 3] = 0
    path = _write(tmp_path / "a.png", img)
    rgb = io.read_image(path, mode="rgb")
    np.testing.assert_allclose(rgb[0, 0], [1, 0, 0])
    np.testing.assert_allclose(rgb[0, 15], [1, 1, 1])
    grey = io.read_image(path, mode="grey")
    assert grey.shape == (16, 16)
    assert grey[0, 15] == pytest.approx(1.0) and grey[0, 0] == pytest.approx(0.299, abs=1e-3)


def test_16bit_keeps_precision(tmp_path):
    img = np.full((16, 16), 12345, np.uint16)
    path = _write(tmp_path / "a.png", img)
    assert io.read_image(path, mode="grey")[0, 0] == pytest.approx(12345 / 65535, abs=1e-7)


# -- bad files --------------------------------------------------------------------------------


def _assert_names(excinfo, *needles):
    msg = str(excinfo.value)
    for n in needles:
        assert str(n) in msg, msg


def test_missing_file_names_it(tmp_path):
    with pytest.raises(InputError) as e:
        io.read_image(tmp_path / "nope.png")
    _assert_names(e, "nope.png", "does not exist")


def test_missing_folder_names_it(tmp_path):
    with pytest.raises(InputError) as e:
        ss.load_sketches(tmp_path / "nothing_here")
    _assert_names(e, "nothing_here")


def test_empty_folder(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError) as e:
        ss.load_sketches(tmp_path / "empty")
    _assert_names(e, "empty", "no images")


def test_folder_of_non_images_lists_what_it_holds(tmp_path):
    (tmp_path / "notes.txt").write_text("hello")
    (tmp_path / "labels.csv").write_text("a,b")
    with pytest.raises(InputError) as e:
        ss.load_sketches(tmp_path)
    _assert_names(e, "no images", "notes.txt", ".png")


def test_text_file_named_png(tmp_path):
    p = tmp_path / "fake.png"
    p.write_text("this is not an image")
    with pytest.raises(InputError) as e:
        io.read_image(p)
    _assert_names(e, "fake.png", "could not be decoded")


@pytest.mark.parametrize("ext", [".png", ".jpg", ".bmp", ".tif", ".webp"])
def test_truncated_file(tmp_path, ext):
    img = (np.random.default_rng(0).random((64, 64, 3)) * 255).astype(np.uint8)
    ok, buf = cv2.imencode(ext, img)
    p = tmp_path / f"cut{ext}"
    p.write_bytes(buf.tobytes()[: len(buf) // 2])
    with pytest.raises(InputError) as e:
        io.read_image(p)
    _assert_names(e, f"cut{ext}")


@pytest.mark.parametrize("ext", [".png", ".jpg", ".bmp", ".tif", ".webp"])
def test_a_corrupt_file_prints_nothing_and_says_why(tmp_path, ext, capfd):
    # libpng wrote "libpng error: IDAT: CRC error" to stderr itself (issue 16, item 6).
    img = (np.random.default_rng(0).random((64, 64, 3)) * 255).astype(np.uint8)
    data = bytearray(cv2.imencode(ext, img)[1].tobytes())
    data[len(data) // 3] ^= 0xFF
    data[len(data) // 2] ^= 0xFF
    (tmp_path / f"flip{ext}").write_bytes(bytes(data))
    try:
        io.read_image(tmp_path / f"flip{ext}")
    except InputError as e:
        assert f"flip{ext}" in str(e)
        if ext == ".png":
            assert "libpng error" in str(e)
    print("after", file=sys.stderr)
    assert capfd.readouterr().err == "after\n"


def test_zero_byte_file(tmp_path):
    p = tmp_path / "zero.png"
    p.write_bytes(b"")
    with pytest.raises(InputError) as e:
        io.read_image(p)
    _assert_names(e, "zero.png", "empty")


@pytest.mark.parametrize("shape", [(1, 1), (1, 50), (5, 5)])
def test_tiny_image(tmp_path, shape):
    p = _write(tmp_path / "tiny.png", np.zeros(shape, np.uint8))
    with pytest.raises(InputError) as e:
        io.read_image(p)
    _assert_names(e, "tiny.png", "at least")


def test_pixel_cap_is_checked_before_decoding(tmp_path, monkeypatch):
    p = _write(tmp_path / "big.png", np.zeros((200, 300), np.uint8))
    with pytest.raises(InputError) as e:
        io.read_image(p, max_pixels=50_000)
    _assert_names(e, "big.png", "megapixels", "max_pixels")
    monkeypatch.setattr(io, "MAX_PIXELS", 10_000)
    with pytest.raises(InputError):
        io.read_image(p)
    with pytest.raises(InputError) as e:
        ss.load_sketches([np.zeros((200, 300)), np.zeros((200, 300))])
    _assert_names(e, "sketches[0]", "megapixels")


def test_max_pixels_is_one_limit_for_every_check(monkeypatch):
    from sketchsoup_nb import _validate
    from sketchsoup_nb.shape import foreground_mask  # a check outside io

    assert io.MAX_PIXELS == _validate.MAX_PIXELS
    big = np.ones((200, 300), np.float32)
    monkeypatch.setattr(io, "MAX_PIXELS", 10_000)
    assert io.MAX_PIXELS == _validate.MAX_PIXELS == 10_000
    with pytest.raises(InputError, match="megapixels"):
        _validate.check_array_image(big, "image")
    with pytest.raises(InputError, match="megapixels"):
        foreground_mask(big)
    io.MAX_PIXELS = 1_000_000  # a plain assignment works too (monkeypatch restores it)
    assert _validate.check_array_image(big, "image").shape == (200, 300)


def test_unsupported_extension(tmp_path):
    p = tmp_path / "drawing.gif"
    p.write_bytes(b"GIF89a")
    with pytest.raises(InputError) as e:
        io.read_image(p)
    _assert_names(e, "drawing.gif", "supported")


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_arrays(bad):
    a = np.ones((20, 20), np.float32)
    a[5:8, 5:8] = 0
    b = a.copy()
    b[3, 4] = bad
    with pytest.raises(InputError) as e:
        ss.load_sketches([a, b])
    _assert_names(e, "sketches[1]", "NaN", "(3, 4)")


def test_float_out_of_range():
    a = np.ones((20, 20)) * 255.0
    with pytest.raises(InputError) as e:
        ss.load_sketches([a, a])
    _assert_names(e, "sketches[0]", "[0, 1]")


def test_light_pencil_is_not_blank():
    # Strokes at 30 % of black on white, and on grey paper: faint, not empty.
    for paper in (1.0, 0.75):
        page = np.full((40, 40), paper, np.float32)
        page[20, 5:35] = paper - 0.3 * paper
        assert ss.load_sketches([page, page]).shape == (40, 40)


def test_a_faint_even_grey_page_is_blank():
    page = np.full((40, 40), 0.8, np.float32)
    page[20, 5:35] = 0.77
    with pytest.raises(InputError, match=r"sketches\[0\] is blank.*0\.030 darker"):
        ss.load_sketches([page, page])


def test_blank_sketch_is_named(tmp_path):
    ink = np.ones((20, 20), np.float32)
    ink[10, 2:18] = 0
    _write(tmp_path / "a.png", (ink * 255).astype(np.uint8))
    _write(tmp_path / "b.png", np.full((20, 20), 250, np.uint8))
    with pytest.raises(InputError) as e:
        ss.load_sketches(tmp_path)
    _assert_names(e, "b.png", "blank", "0.980", "0.05")
    with pytest.raises(InputError) as e:
        ss.load_sketches([ink, np.ones((20, 20))])
    _assert_names(e, "sketches[1]", "blank")


@pytest.mark.parametrize("n", [0, 1])
def test_fewer_than_two_sketches(tmp_path, n):
    ink = np.ones((20, 20), np.float32)
    ink[10, 2:18] = 0
    for i in range(n):
        _write(tmp_path / f"{i}.png", (ink * 255).astype(np.uint8))
    with pytest.raises(InputError) as e:
        ss.load_sketches([ink] * n)
    _assert_names(e, "at least 2")
    if n:
        with pytest.raises(InputError) as e:
            ss.load_sketches(tmp_path)
        _assert_names(e, "at least 2")


def test_single_array_is_refused():
    with pytest.raises(InputError) as e:
        ss.load_sketches(np.zeros((20, 20)))
    _assert_names(e, "single image")


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.float32, np.float64, bool])
def test_array_dtypes(dtype):
    a = np.ones((20, 30))
    a[10, 5:25] = 0
    if dtype in (np.uint8, np.uint16):
        a = a * np.iinfo(dtype).max
    s = ss.load_sketches([a.astype(dtype), a.astype(dtype)])
    assert s[0].dtype == np.float32 and s.shape == (20, 30)
    assert s[0][10, 10] == 0 and s[0][0, 0] == 1
    assert s.names == ["sketch_0", "sketch_1"]


# -- canvas --------------------------------------------------------------------------------


def _dot_image(h, w, x, y):
    a = np.ones((h, w), np.float32)
    a[y - 1 : y + 2, x - 1 : x + 2] = 0.0
    return a


def _dark_centroid(img):
    wgt = np.clip(0.5 - img, 0, None)
    ys, xs = np.mgrid[0 : img.shape[0], 0 : img.shape[1]]
    return np.array([(xs * wgt).sum(), (ys * wgt).sum()]) / wgt.sum()


@pytest.mark.parametrize("size", [None, 64, 300])
def test_canvas_round_trip_and_placement(size):
    shapes_points = [((80, 120), (30, 50)), ((100, 50), (40, 70)), ((60, 60), (10, 45))]
    images = [_dot_image(h, w, x, y) for (h, w), (x, y) in shapes_points]
    s = ss.load_sketches(images, size=size)
    assert len({im.shape for im in s}) == 1
    if size is not None:
        assert max(s.shape) == size
    for img, t, (_, (x, y)) in zip(s, s.transforms, shapes_points, strict=True):
        p = np.array([[x, y]], float)
        back = t.from_canvas(t.to_canvas(p))
        np.testing.assert_allclose(back, p, atol=1e-9)
        scale = min(t.scale_x, t.scale_y)
        if scale > 0.4:  # the dot must survive resizing to be located
            np.testing.assert_allclose(
                _dark_centroid(img), t.to_canvas(p)[0], atol=max(0.6, 0.6 / scale * scale + 0.3)
            )
        assert img.min() >= 0 and img.max() <= 1
        assert abs(t.scale_x - t.scale_y) / t.scale_x < 0.05


def test_same_size_inputs_are_untouched():
    a = _dot_image(40, 60, 20, 20)
    s = ss.load_sketches([a, a.copy()])
    np.testing.assert_array_equal(s[0], a)
    t = s.transforms[0]
    assert (t.pad_left, t.pad_top, t.scale_x, t.scale_y) == (0, 0, 1, 1)


def test_load_sketches_from_files_keeps_names(tmp_path):
    for name in ["b_side", "a_front"]:
        _write(tmp_path / f"{name}.png", (_dot_image(30, 30, 15, 15) * 255).astype(np.uint8))
    s = ss.load_sketches(tmp_path)
    assert s.names == ["a_front", "b_side"]
    s2 = ss.load_sketches([tmp_path / "b_side.png", str(tmp_path / "a_front.png")])
    assert s2.names == ["b_side", "a_front"]


# -- writing --------------------------------------------------------------------------------


def test_save_image_round_trip(tmp_path):
    rgb = _gradient(channels=3)
    io.save_image(tmp_path / "sub" / "x.png", rgb)
    np.testing.assert_allclose(io.read_image(tmp_path / "sub" / "x.png"), rgb / 255.0, atol=1e-6)
    io.save_image(tmp_path / "g.png", np.full((10, 10), 0.5))
    assert io.read_image(tmp_path / "g.png", mode="grey")[0, 0] == pytest.approx(128 / 255)
    with pytest.raises(InputError):
        io.save_image(tmp_path / "x.xyz", rgb)


def _frames(n=6, h=32, w=48):
    out = []
    for k in range(n):
        f = np.full((h, w, 3), 255, np.uint8)
        f[:, k * 6 : k * 6 + 6] = (200, 30, 30)
        out.append(f)
    return out


def test_gif_round_trip(tmp_path):
    import imageio.v3 as iio

    frames = _frames()
    n = ss.save_animation((f for f in frames), tmp_path / "a.gif", fps=10)
    assert n == 6
    back = iio.imread(tmp_path / "a.gif", index=None)
    assert back.shape[0] == 6 and back.shape[1:3] == (32, 48)
    for f, b in zip(frames, back, strict=True):
        assert np.abs(f.astype(int) - b[..., :3].astype(int)).mean() < 6
    assert not list(tmp_path.glob("*.part*"))


def _read_mp4(path):
    # OpenCV's wheel decodes H.264 itself; imageio-ffmpeg's reader leaks a pipe.
    cap = cv2.VideoCapture(str(path))
    frames = []
    while True:
        ok, f = cap.read()
        if not ok:
            break
        frames.append(f[:, :, ::-1])
    cap.release()
    return frames


def test_mp4_round_trip_with_odd_size(tmp_path):
    frames = _frames(n=8, h=33, w=47)
    ss.save_animation(frames, tmp_path / "a.mp4", fps=8)
    back = _read_mp4(tmp_path / "a.mp4")
    assert len(back) == 8
    assert back[0].shape[:2] == (34, 48)
    assert np.abs(back[3][:33, :47].astype(int) - frames[3].astype(int)).mean() < 10


def test_animation_progress_is_done_and_total(tmp_path):
    calls = []
    ss.save_animation(_frames(3), tmp_path / "a.gif", progress=lambda d, t: calls.append((d, t)))
    assert calls == [(1, 3), (2, 3), (3, 3)]
    calls.clear()
    stream = (f for f in _frames(2))
    ss.save_animation(stream, tmp_path / "b.gif", progress=lambda d, t: calls.append((d, t)))
    assert calls == [(1, None), (2, None)]  # a generator has no length

    class Bar:
        n = 0

        def update(self, k):
            self.n += k

    bar = Bar()
    ss.save_animation(_frames(4), tmp_path / "c.gif", progress=bar)
    assert bar.n == 4


def test_animation_bad_frames_leave_nothing(tmp_path):
    frames = _frames(3) + [np.zeros((10, 10, 3), np.uint8)]
    with pytest.raises(InputError) as e:
        ss.save_animation(frames, tmp_path / "a.gif")
    _assert_names(e, "frames[3]", "one size")
    assert not list(tmp_path.iterdir())
    with pytest.raises(InputError):
        ss.save_animation([], tmp_path / "b.gif")
    with pytest.raises(InputError):
        ss.save_animation(_frames(2), tmp_path / "c.avi")


def test_correspondences_round_trip(tmp_path):
    corr = {(0, 1): [(1.5, 2.0, 3.0, 4.25)], (0, 2): np.array([[0, 0, 1, 1], [2, 2, 3, 3.5]])}
    io.save_correspondences(tmp_path / "c.json", corr, names=["a", "b", "c"])
    back = io.load_correspondences(tmp_path / "c.json")
    assert set(back) == {(0, 1), (0, 2)}
    np.testing.assert_allclose(back[(0, 2)], corr[(0, 2)])


def test_correspondences_bad_files(tmp_path):
    p = tmp_path / "c.json"
    p.write_text("{not json")
    with pytest.raises(FormatError):
        io.load_correspondences(p)
    p.write_text(json.dumps({"format": io.CORRESPONDENCE_FORMAT, "version": 99, "pairs": []}))
    with pytest.raises(FormatError) as e:
        io.load_correspondences(p)
    _assert_names(e, "99")
    p.write_text(
        json.dumps(
            {
                "format": io.CORRESPONDENCE_FORMAT,
                "version": 1,
                "pairs": [{"i": 0, "j": 1, "points": [[1, 2, 3]]}],
            }
        )
    )
    with pytest.raises(InputError) as e:
        io.load_correspondences(p)
    _assert_names(e, "pairs[0]", "c.json")
    with pytest.raises(InputError):
        io.load_correspondences(tmp_path / "missing.json")


def test_contact_sheet():
    sheet = io.contact_sheet(
        [np.zeros((10, 20)), np.ones((30, 30, 3))], columns=2, labels=["a", "b"]
    )
    assert sheet.dtype == np.uint8 and sheet.ndim == 3


def test_an_image_that_cannot_be_sized_from_its_header_is_not_decoded(tmp_path):
    # A Radiance HDR named .png: OpenCV would decode it (whatever size it
    # claims) before the pixel limit applied; Pillow cannot size it.
    ok, hdr = cv2.imencode(".hdr", np.ones((8, 8, 3), np.float32))
    assert ok
    path = tmp_path / "photo.png"
    path.write_bytes(hdr.tobytes())
    with pytest.raises(InputError, match="header is not that of a PNG"):
        io.read_image(path)


def test_an_oversized_image_file_is_refused_before_it_is_read(tmp_path, monkeypatch):
    path = tmp_path / "big.png"
    io.save_image(path, np.random.default_rng(0).random((64, 64)).astype(np.float32))
    monkeypatch.setattr(io, "MAX_FILE_BYTES", path.stat().st_size - 1)
    with pytest.raises(InputError, match="MiB"):
        io.read_image(path)
    # A sparse file claiming gigabytes is refused by its size, not read.
    sparse = tmp_path / "sparse.png"
    with open(sparse, "wb") as f:
        f.write(path.read_bytes()[:64])
        f.truncate(3 * 2**30)
    monkeypatch.undo()
    with pytest.raises(InputError, match="MiB"):
        io.read_image(sparse)


def test_pipes_and_link_loops_are_named_for_what_they_are(tmp_path):
    import os

    fifo = tmp_path / "camera.png"
    os.mkfifo(fifo)
    with pytest.raises(InputError, match="not a regular file"):
        io.read_image(fifo)
    loop = tmp_path / "loop.png"
    loop.symlink_to(loop)
    with pytest.raises(InputError, match="leads nowhere"):
        io.read_image(loop)
    with pytest.raises(InputError, match="is a folder"):
        io.read_image(tmp_path)


# -- outputs are written whole or not at all (issue 16, item 6) ---------------------------------


def test_a_failed_write_keeps_the_old_file_and_leaves_no_part_file(tmp_path):
    out = tmp_path / "sheet.png"
    io.save_image(out, np.zeros((8, 8), np.float32))
    before = out.read_bytes()
    with pytest.raises(RuntimeError), io.atomic_path(out) as tmp:
        tmp.write_bytes(b"half an image")
        raise RuntimeError("the disk filled up")
    assert out.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sheet.png"]


def test_a_failed_rename_leaves_no_part_file(tmp_path):
    # The destination is a folder: the final rename fails after the bytes are written.
    (tmp_path / "frames.gif").mkdir()
    frames = [np.full((8, 8), v, np.float32) for v in (0.0, 1.0)]
    with pytest.raises(OSError):
        io.save_animation(frames, tmp_path / "frames.gif", fps=4)
    with pytest.raises(OSError):
        io.save_correspondences(tmp_path / "frames.gif", {(0, 1): [(1, 1, 2, 2)]})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["frames.gif"]


def test_a_bad_frame_leaves_no_animation_behind(tmp_path):
    frames = [np.zeros((8, 8), np.float32), np.zeros((9, 8), np.float32)]
    with pytest.raises(InputError, match="one size"):
        io.save_animation(frames, tmp_path / "a.mp4", fps=4)
    assert list(tmp_path.iterdir()) == []


def test_written_files_get_the_usual_permissions(tmp_path):
    out = tmp_path / "a.png"
    io.save_image(out, np.zeros((8, 8), np.float32))
    mask = os.umask(0)
    os.umask(mask)
    assert out.stat().st_mode & 0o777 == 0o666 & ~mask


@pytest.mark.parametrize("mode", ["rgba", "rgb", "grey"])
def test_a_16bit_rgba_file_costs_little_more_than_its_pixels(tmp_path, mode):
    # Issue 16, item 2: a 40 MP 16-bit RGBA file peaked at 56 bytes per pixel. The least
    # a reader needs is the decoded 8 bytes plus the float output (16, 12 or 4); allow 30.
    import tracemalloc

    h, w = 600, 800
    img = np.empty((h, w, 4), np.uint16)
    img[..., 0] = np.linspace(0, 65535, w, dtype=np.uint16)[None]
    img[..., 1] = np.linspace(0, 65535, h, dtype=np.uint16)[:, None]
    img[..., 2], img[..., 3] = 30000, 65535
    img[100:200, 100:300, 3] = 20000
    path = tmp_path / "deep.png"
    cv2.imwrite(str(path), img)
    tracemalloc.start()
    try:
        out = io.read_image(path, mode=mode)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak - path.stat().st_size <= 30 * h * w
    # And the values are right: BGRA to RGBA, composited on white for rgb and grey.
    rgba = img[..., [2, 1, 0, 3]].astype(np.float64) / 65535
    rgb = rgba[..., :3] * rgba[..., 3:] + 1 - rgba[..., 3:]
    want = {"rgba": rgba, "rgb": rgb, "grey": rgb @ [0.299, 0.587, 0.114]}[mode]
    np.testing.assert_allclose(out, want, atol=2e-6)


def test_a_folder_argument_says_what_it_really_is(tmp_path):
    # Issue 16, item 6: a fifo was "a folder", a symlink loop "does not exist".
    loop = tmp_path / "loop"
    os.symlink(loop, loop)
    with pytest.raises(InputError, match="link that leads nowhere"):
        io.list_images(loop)
    os.mkfifo(tmp_path / "fifo")
    with pytest.raises(InputError, match="'.*fifo' is not a folder"):
        io.list_images(tmp_path / "fifo")
    with pytest.raises(InputError, match="does not exist"):
        io.list_images(tmp_path / "missing")
