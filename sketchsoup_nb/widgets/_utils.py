"""Pure helpers of the widgets: PNG encoding, coordinate mapping, pictures, the status line.

Nothing here imports ipywidgets, so every helper can be tested on its own.

Coordinates
-----------
Image pixels follow the package's convention: pixel ``(c, r)`` has its centre
at ``x = c, y = r`` and covers ``[c - 0.5, c + 0.5]``, so a point lies on an
image of width W when ``-0.5 <= x <= W - 0.5``. A widget shows an image at an
integer ``zoom``: the PNG it sends is ``zoom`` times the image's size and the
``<img>`` element is laid out at exactly that many CSS pixels, so one PNG
pixel is one CSS pixel and no CSS ``object_fit`` scaling is involved
(ipyevents issue #71 is about the mapping going wrong under ``object_fit``).
The browser reports the pointer as the integer index of the CSS pixel under
it (ipyevents' ``relativeX``/``relativeY``: chromium's whole-pixel
``clientX`` minus the element's left edge, rounded); that pixel's centre is
the best estimate of where the user pointed, and it lies within one display
pixel of the true position (less than ``1 / zoom`` image pixels) even when
the element sits at a fractional page offset.
"""

import base64
import html

import cv2
import numpy as np

from .._images import UINT8_MAX, fit_text, put_text, to_uint8
from .._validate import check_int, check_number
from ..errors import InputError, SketchSoupError

__all__ = [
    "ERROR_COLOUR",
    "GRID_GAP",
    "GRID_LABEL",
    "PAIR_COLOURS",
    "WidgetBar",
    "check_picture",
    "error_html",
    "grid_cell_at",
    "grid_picture",
    "grid_size",
    "report_errors",
    "show_png",
    "strip_picture",
    "thumbnail",
    "check_position",
    "display_to_image",
    "draw_marks",
    "embedding_to_picture",
    "event_to_display",
    "image_to_display",
    "pair_colour",
    "picture_to_embedding",
    "png_data_url",
    "to_png",
]

#: Ten well-separated RGB colours; the k-th correspondence of a pair takes
#: ``PAIR_COLOURS[k % 10]`` on both sketches.
PAIR_COLOURS = (
    (230, 25, 75),
    (60, 180, 75),
    (0, 130, 200),
    (245, 130, 48),
    (145, 30, 180),
    (70, 190, 190),
    (240, 50, 230),
    (128, 128, 0),
    (170, 110, 40),
    (0, 0, 128),
)


def pair_colour(index):
    """RGB colour of correspondence ``index`` (the same on both sketches)."""
    return PAIR_COLOURS[int(index) % len(PAIR_COLOURS)]


def check_picture(image, name="image"):
    """Return ``image`` as uint8 (H, W) or (H, W, 3) after checking it.

    Floats are converted by the package's one rule
    (:func:`sketchsoup_nb._images.to_uint8`: times 255, rounded half to even).

    Parameters
    ----------
    image : array
        Grey (H, W) or RGB (H, W, 3), uint8 or float in [0, 1].
    name : str
        The argument name used in messages.

    Raises
    ------
    InputError
        Another shape or dtype, non-finite values, or floats outside [0, 1].
    """
    a = np.asarray(image)
    if a.ndim == 3 and a.shape[2] == 1:
        a = a[:, :, 0]
    if a.ndim not in (2, 3) or (a.ndim == 3 and a.shape[2] != 3) or min(a.shape[:2]) < 1:
        raise InputError(f"{name} must be a grey (H, W) or RGB (H, W, 3) image; got {a.shape}")
    if a.dtype == np.uint8:
        return a
    if a.dtype.kind != "f":
        raise InputError(f"{name} must be uint8 or float in [0, 1]; got dtype {a.dtype}")
    if not np.isfinite(a).all():
        raise InputError(f"{name} contains NaN or infinite values")
    lo, hi = float(a.min()), float(a.max())
    if lo < 0.0 or hi > 1.0:
        raise InputError(
            f"{name} is a float image with values in [{lo:g}, {hi:g}]; expected [0, 1]"
        )
    return to_uint8(a)


def to_png(image, *, compression=1, name="image"):
    """Encode a grey or RGB image as PNG bytes.

    Parameters
    ----------
    image : array
        Grey (H, W) or RGB (H, W, 3), uint8 or float in [0, 1].
    compression : int
        zlib level 0 to 9; 1 is fast and still small for line drawings.

    Returns
    -------
    bytes

    Examples
    --------
    >>> import numpy as np
    >>> to_png(np.ones((4, 6), np.float32))[:8]
    b'\\x89PNG\\r\\n\\x1a\\n'
    """
    img = check_picture(image, name)
    if img.ndim == 3:
        img = img[:, :, ::-1]
    ok, buf = cv2.imencode(
        ".png", np.ascontiguousarray(img), [cv2.IMWRITE_PNG_COMPRESSION, int(compression)]
    )
    if not ok:
        raise InputError(f"could not encode {name} as PNG")
    return buf.tobytes()


def png_data_url(png):
    """A ``data:image/png;base64,...`` URL of PNG bytes."""
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")


def event_to_display(event, display_size):
    """The CSS-pixel position of a mouse event on an image laid out at ``display_size``.

    Parameters
    ----------
    event : dict
        An ipyevents mouse event (``relativeX``/``relativeY``, and the
        element's ``boundingRectWidth``/``boundingRectHeight`` when present).
    display_size : (int, int)
        The width and height the image was laid out at, in CSS pixels.

    Returns
    -------
    (float, float)
        Position in display pixels, ``(0, 0)`` the top left corner of the
        image. When the page is zoomed or the element resized, the bounding
        rectangle tells by how much, and the position is rescaled.
    """
    try:
        px, py = float(event["relativeX"]), float(event["relativeY"])
    except (KeyError, TypeError, ValueError):
        raise InputError(
            "a mouse event must carry 'relativeX' and 'relativeY' (an ipyevents mouse event)"
        ) from None
    w, h = display_size
    bw, bh = event.get("boundingRectWidth"), event.get("boundingRectHeight")
    if bw and bh:
        px *= w / float(bw)
        py *= h / float(bh)
    return px, py


def display_to_image(px, py, *, zoom, shape):
    """Image pixel position of the display pixel ``(px, py)`` at ``zoom``.

    Parameters
    ----------
    px, py : float
        Index of the display (CSS) pixel under the pointer, as ipyevents
        reports it.
    zoom : int
        Display pixels per image pixel.
    shape : (int, int)
        The image's (H, W).

    Returns
    -------
    (float, float)
        ``x, y`` in image pixels, clamped to the image
        (``-0.5 <= x <= W - 0.5``).

    Examples
    --------
    >>> display_to_image(10, 20, zoom=1, shape=(64, 64))
    (10.0, 20.0)
    >>> display_to_image(21, 0, zoom=2, shape=(64, 64))
    (10.25, -0.25)
    """
    zoom = check_int(zoom, "zoom", low=1, high=64)
    h, w = shape
    x = (float(px) + 0.5) / zoom - 0.5
    y = (float(py) + 0.5) / zoom - 0.5
    return min(max(x, -0.5), w - 0.5), min(max(y, -0.5), h - 0.5)


def image_to_display(x, y, *, zoom):
    """Display position (float CSS pixels) of image position ``(x, y)`` at ``zoom``.

    The inverse of :func:`display_to_image` (before rounding to a pixel).
    """
    return (float(x) + 0.5) * zoom - 0.5, (float(y) + 0.5) * zoom - 0.5


def picture_to_embedding(px, py, transform):
    """Embedding coordinates of picture pixel ``(px, py)``.

    Parameters
    ----------
    px, py : float
        Position in the picture of
        :func:`sketchsoup_nb.sketch.embedding_picture`.
    transform : (float, (2,) array)
        Its ``(scale, offset)``: ``picture_xy = embedding_xy * scale + offset``.

    Returns
    -------
    float64 (2,)
    """
    scale, offset = transform
    return (np.array([px, py], np.float64) - np.asarray(offset, np.float64)) / float(scale)


def embedding_to_picture(xy, transform):
    """Picture position of embedding point ``xy``; the inverse of :func:`picture_to_embedding`."""
    scale, offset = transform
    return np.asarray(xy, np.float64) * float(scale) + np.asarray(offset, np.float64)


def draw_marks(image, marks, *, zoom=1, radius=6):
    """The image at ``zoom`` as RGB uint8 with numbered point marks drawn on it.

    Parameters
    ----------
    image : float (H, W) in [0, 1] or uint8
        A grey sketch.
    marks : iterable of (x, y, label, colour, style)
        Positions in image pixels; ``label`` a short string (drawn beside the
        mark, may be empty); ``colour`` RGB; ``style`` one of ``"point"``,
        ``"selected"`` (a thicker ring) or ``"pending"`` (a hollow ring,
        waiting for its partner on the other sketch).
    zoom : int
        Display pixels per image pixel (nearest-neighbour enlargement, so the
        pixels the user aims at stay visible).
    radius : int
        Mark radius in display pixels.
    """
    zoom = check_int(zoom, "zoom", low=1, high=64)
    radius = check_int(radius, "radius", low=1, high=100)
    grey = check_picture(image)
    if grey.ndim == 3:
        grey = cv2.cvtColor(grey, cv2.COLOR_RGB2GRAY)
    if zoom > 1:
        grey = cv2.resize(grey, None, fx=zoom, fy=zoom, interpolation=cv2.INTER_NEAREST)
    canvas = cv2.cvtColor(grey, cv2.COLOR_GRAY2RGB)
    shift = 4  # sub-pixel drawing: cv2 takes fixed-point centres with 4 fractional bits
    for x, y, label, colour, style in marks:
        dx, dy = image_to_display(x, y, zoom=zoom)
        centre = (int(round(dx * (1 << shift))), int(round(dy * (1 << shift))))
        colour = tuple(int(c) for c in colour)
        r = radius << shift
        if style == "pending":
            cv2.circle(canvas, centre, r, colour, 1, cv2.LINE_AA, shift)
        else:
            cv2.circle(
                canvas,
                centre,
                r,
                (255, 255, 255),
                3 if style == "selected" else 2,
                cv2.LINE_AA,
                shift,
            )
            cv2.circle(
                canvas, centre, r, colour, 2 if style == "selected" else 1, cv2.LINE_AA, shift
            )
            cv2.circle(canvas, centre, 1 << shift, colour, -1, cv2.LINE_AA, shift)
        if label:
            org = (int(dx + radius + 2), int(dy - radius - 1))
            put_text(canvas, str(label), org, 0.45, (255, 255, 255), 3)
            put_text(canvas, str(label), org, 0.45, colour)
    return canvas


def check_position(x, y, shape, name):
    """Return ``(x, y)`` as floats after checking they lie on an image of ``shape``."""
    x = check_number(x, f"{name} x")
    y = check_number(y, f"{name} y")
    h, w = shape
    if not (-0.5 <= x <= w - 0.5 and -0.5 <= y <= h - 0.5):
        raise InputError(
            f"{name} ({x:g}, {y:g}) lies outside the sketch, which is {w}x{h} pixels "
            f"(x from -0.5 to {w - 0.5:g}, y from -0.5 to {h - 0.5:g})"
        )
    return x, y


def thumbnail(image, side):
    """``image`` (uint8, grey or RGB) scaled into a white ``side`` x ``side`` RGB cell, centred."""
    image = np.asarray(image)
    h, w = image.shape[:2]
    s = side / max(h, w)
    size = (max(1, round(w * s)), max(1, round(h * s)))
    small = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
    if small.ndim == 2:
        small = np.repeat(small[..., None], 3, axis=2)
    out = np.full((side, side, 3), UINT8_MAX, np.uint8)
    y, x = (side - small.shape[0]) // 2, (side - small.shape[1]) // 2
    out[y : y + small.shape[0], x : x + small.shape[1]] = small
    return out


#: Pixels between grid cells and around the grid.
GRID_GAP = 6
#: Height of the caption band under each grid cell, in pixels.
GRID_LABEL = 14
#: Thickness (OpenCV's) of the coloured outline drawn just outside a grid cell.
GRID_OUTLINE = 3
#: Caption font scale (OpenCV's Hershey simplex; shrunk to fit a cell) and colour (RGB).
GRID_FONT_SCALE, GRID_TEXT_COLOUR = 0.35, (40, 40, 40)


def grid_size(*, columns, rows, cell, gap=GRID_GAP, label=GRID_LABEL):
    """The (width, height) in pixels of a grid of ``columns`` x ``rows`` cells."""
    return gap + columns * (cell + gap), gap + rows * (cell + label + gap)


def grid_cell_at(px, py, *, columns, rows, cell, gap=GRID_GAP, label=GRID_LABEL):
    """The (column, row) of the grid cell under display pixel (px, py), or None.

    Cell (c, r) covers ``[gap + c * (cell + gap), gap + c * (cell + gap) + cell)``
    horizontally and the same with ``cell + label`` vertically; clicks in the
    gaps between cells select nothing. The inverse of :func:`grid_picture`'s
    layout.

    Examples
    --------
    >>> grid_cell_at(10, 10, columns=2, rows=2, cell=50)
    (0, 0)
    >>> grid_cell_at(58, 10, columns=2, rows=2, cell=50) is None  # between two cells
    True
    """
    pitch_x, pitch_y = cell + gap, cell + label + gap
    c, dx = divmod(float(px) - gap, pitch_x)
    r, dy = divmod(float(py) - gap, pitch_y)
    c, r = int(c), int(r)
    if not (0 <= c < columns and 0 <= r < rows) or dx >= cell or dy >= cell + label:
        return None
    return c, r


def grid_picture(thumbs, labels, *, columns, rows, cell, outlines=None):
    """Thumbnails in a grid, row by row, a caption under each, some outlined.

    Parameters
    ----------
    thumbs : sequence of uint8 (cell, cell, 3)
        At most ``columns * rows`` thumbnails (:func:`thumbnail` makes them).
    labels : sequence of str
        One caption per thumbnail, cut to fit the cell (a ``~`` marks the cut).
    columns, rows : int
        The grid's size in cells; the picture is :func:`grid_size` pixels.
    cell : int
        Side of a cell in pixels.
    outlines : sequence of RGB tuple or None, optional
        One per thumbnail: the colour of a frame just outside it, or None.

    Returns
    -------
    uint8 (H, W, 3)

    Examples
    --------
    >>> import numpy as np
    >>> cells = [np.zeros((32, 32, 3), np.uint8)] * 3
    >>> pic = grid_picture(cells, ["a", "b", "c"], columns=2, rows=2, cell=32,
    ...                    outlines=[None, (255, 0, 0), None])
    >>> pic.shape, pic[GRID_GAP - 2, 2 * GRID_GAP + 32 + 5].tolist()
    ((110, 82, 3), [255, 0, 0])
    """
    w, h = grid_size(columns=columns, rows=rows, cell=cell)
    pic = np.full((h, w, 3), UINT8_MAX, np.uint8)
    outlines = [None] * len(thumbs) if outlines is None else outlines
    for k, (thumb, text, colour) in enumerate(zip(thumbs, labels, outlines, strict=True)):
        r, c = divmod(k, columns)
        x, y = GRID_GAP + c * (cell + GRID_GAP), GRID_GAP + r * (cell + GRID_LABEL + GRID_GAP)
        pic[y : y + cell, x : x + cell] = thumb
        if colour is not None:
            # OpenCV draws a rectangle of thickness 3 as a 5 px band centred on
            # its corners' lines: here 1 to 5 px outside the cell, framing the
            # thumbnail without covering it.
            cv2.rectangle(pic, (x - 3, y - 3), (x + cell + 2, y + cell + 2), colour, GRID_OUTLINE)
        text, scale = fit_text(text, cell, GRID_FONT_SCALE)
        put_text(pic, text, (x, y + cell + GRID_LABEL - 3), scale, GRID_TEXT_COLOUR)
    return pic


#: Colour of the frame of the selected thumbnail in a strip (RGB).
STRIP_SELECTED = (230, 25, 75)


def strip_picture(thumbs, *, per_row=None, border=0, selected=None):
    """Thumbnails side by side, in rows of ``per_row``, optionally framed.

    Parameters
    ----------
    thumbs : sequence of uint8 (h, w, 3)
        All of one size.
    per_row : int, optional
        Start a new row after this many (default: one row). The last row is
        filled up with white cells.
    border : int
        Width of a white frame around each thumbnail, in pixels.
    selected : int, optional
        The thumbnail whose frame is drawn in :data:`STRIP_SELECTED`.

    Returns
    -------
    uint8 (H, W, 3)

    Examples
    --------
    >>> import numpy as np
    >>> cells = [np.zeros((10, 10, 3), np.uint8)] * 5
    >>> strip_picture(cells, per_row=2).shape
    (30, 20, 3)
    >>> pic = strip_picture(cells, border=3, selected=1)
    >>> pic.shape, pic[0, 16].tolist(), pic[0, 0].tolist()
    ((16, 80, 3), [230, 25, 75], [255, 255, 255])
    """
    cells = []
    for i, t in enumerate(thumbs):
        if border:
            shape = (t.shape[0] + 2 * border, t.shape[1] + 2 * border, 3)
            framed = np.full(shape, UINT8_MAX, np.uint8)
            if i == selected:
                framed[:] = STRIP_SELECTED
            framed[border:-border, border:-border] = t
            t = framed
        cells.append(t)
    if per_row is not None and len(cells) > per_row:
        cells += [np.full_like(cells[0], UINT8_MAX)] * (-len(cells) % per_row)
    per_row = len(cells) if per_row is None else per_row
    rows = [cells[s : s + per_row] for s in range(0, len(cells), per_row)]
    return np.concatenate([np.concatenate(r, 1) for r in rows], 0)


def show_png(widget, picture):
    """Put ``picture`` into an ``ipywidgets.Image`` laid out at exactly its pixel size.

    Without a fixed size a flex container stretches the image to its width.
    """
    h, w = picture.shape[:2]
    widget.value = to_png(picture)
    widget.layout.width, widget.layout.height = f"{w}px", f"{h}px"
    widget.layout.min_width, widget.layout.object_fit = f"{w}px", "fill"


class WidgetBar:
    """A ``tqdm``-like face for a progress widget (anything with ``value``,
    ``max`` and ``description``), so that ``progress=`` arguments can drive an
    ``ipywidgets.IntProgress``.
    """

    def __init__(self, widget):
        self.widget = widget

    def reset(self, total=None):
        self.widget.value = 0
        if total is not None:
            self.widget.max = max(1, int(total))

    def update(self, n=1):
        self.widget.value = min(self.widget.max, self.widget.value + int(n))

    def set_description(self, desc, refresh=True):
        self.widget.description = str(desc)[:24]


#: Colour of error messages in a widget's status line (CSS).
ERROR_COLOUR = "#b00"


def error_html(exc):
    """The status-line HTML of an error: its message, escaped, in :data:`ERROR_COLOUR`.

    Examples
    --------
    >>> error_html(ValueError("<b>no</b>"))
    "<span style='color:#b00'>&lt;b&gt;no&lt;/b&gt;</span>"
    """
    return f"<span style='color:{ERROR_COLOUR}'>{html.escape(str(exc))}</span>"


def report_errors(status, fn, *args, on_error=None):
    """Run a widget's handler ``fn(*args)``; show a package error in the status line.

    The one way every widget turns what went wrong into something the user
    reads: a :class:`~sketchsoup_nb.errors.SketchSoupError` (bad input, a
    sketch that cannot be registered, no path, ...) is shown in ``status``
    (an ``ipywidgets.HTML``) with its message HTML-escaped, instead of
    reaching the kernel log; any other exception is a bug and propagates.

    Parameters
    ----------
    status : ipywidgets.HTML
        Anything with a ``value``.
    fn : callable
    *args
        Passed to ``fn``.
    on_error : callable, optional
        Called (without arguments) before the message is shown, to undo a
        half-shown state (e.g. hide a progress bar).

    Returns
    -------
    The result of ``fn``, or None when it raised a package error.

    Examples
    --------
    >>> from types import SimpleNamespace
    >>> from sketchsoup_nb.errors import InputError
    >>> status = SimpleNamespace(value="")
    >>> def bad():
    ...     raise InputError("x must be <b>positive</b>")
    >>> report_errors(status, bad)
    >>> status.value
    "<span style='color:#b00'>x must be &lt;b&gt;positive&lt;/b&gt;</span>"
    """
    try:
        return fn(*args)
    except SketchSoupError as exc:
        if on_error is not None:
            on_error()
        status.value = error_html(exc)
        return None
