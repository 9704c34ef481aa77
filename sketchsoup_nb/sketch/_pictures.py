"""Pictures of a registration, as RGB arrays (no plotting library needed).

Used by the demo, the CLI and the teaching notebooks.
"""

import cv2
import numpy as np

from .._fields import forward_warp
from .._images import UINT8_MAX, levels_to_uint8, put_text, to_uint8
from ..errors import RegistrationError
from ._embed import line_direction as _line_direction
from ._preprocess import preprocess

#: Score colours: red for unconfirmed matches, through yellow, to green for
#: matches confirmed by every other sketch.
_LOW, _MID, _HIGH = np.array([220, 40, 40]), np.array([230, 190, 30]), np.array([30, 160, 60])
#: match_picture: how strongly the two sketches' ink tints the paper, and the
#: colours (RGB) of sketch i (the source) and sketch j (the target).
MATCH_INK, MATCH_SOURCE, MATCH_TARGET = 0.45, (240, 140, 40), (60, 60, 60)
#: overlay_picture: colour (RGB) of the warped sketch, and how far the sketch
#: under it is faded towards paper.
OVERLAY_WARPED, OVERLAY_FADE = (20, 90, 220), 0.55
#: mesh_picture: how far the sketch under its mesh is faded towards paper.
MESH_FADE = 0.3


def score_colour(score, n):
    """RGB colour of a cycle-consistency score out of N - 2."""
    t = 0.0 if n <= 2 else min(1.0, score / (n - 2))
    c = _LOW + (_MID - _LOW) * min(1.0, 2 * t) if t < 0.5 else _MID + (_HIGH - _MID) * (2 * t - 1)
    return tuple(int(v) for v in c)


def _grey_rgb(img, fade=0.0):
    """A grey sketch as RGB uint8, its ink lightened towards paper by ``fade``."""
    ink = 1.0 - np.clip(img, 0.0, 1.0)
    return cv2.cvtColor(to_uint8(1.0 - ink * (1.0 - fade)), cv2.COLOR_GRAY2RGB)


def match_picture(space, i, j, *, scale=2, max_lines=600):
    """Sketches i (orange) and j (grey) on one canvas, with each match drawn
    from its point in i to its point in j, coloured by cycle score (red:
    unconfirmed, green: confirmed by every other sketch)."""
    p, q, score = space.matches(i, j)
    if len(p) > max_lines:
        keep = np.linspace(0, len(p) - 1, max_lines).astype(int)
        p, q, score = p[keep], q[keep], score[keep]
    a = np.clip(1.0 - space.images[i], 0, 1)[..., None]
    b = np.clip(1.0 - space.images[j], 0, 1)[..., None]
    base = np.full(a.shape[:2] + (3,), float(UINT8_MAX), np.float32)
    base = base * (1 - MATCH_INK * b) + MATCH_INK * b * np.array(MATCH_TARGET, np.float32)
    base = base * (1 - MATCH_INK * a) + MATCH_INK * a * np.array(MATCH_SOURCE, np.float32)
    canvas = cv2.resize(levels_to_uint8(base), None, fx=scale, fy=scale)
    for (x0, y0), (x1, y1), s in zip(p, q, score, strict=True):
        c = score_colour(int(s), space.n)
        a0 = (int(x0 * scale), int(y0 * scale))
        b0 = (int(x1 * scale), int(y1 * scale))
        cv2.line(canvas, a0, b0, c, 1, cv2.LINE_AA)
        cv2.circle(canvas, b0, 2, c, -1, cv2.LINE_AA)
    return canvas


def warped_sketch(space, i, j, *, chained=True):
    """Sketch i moved by its warp W_ij onto the shape of sketch j (float32 grey).

    ``chained=False`` uses the direct warp of the pair, never a chain
    (:meth:`SketchSpace.warp_field`). A chain is drawn step by step, the
    picture moved by each direct warp in turn: each of those inverts
    cleanly, while their composition can fold where strokes at different
    depths cross, and inverting it there would scatter ink.
    """
    path = space.warp_path(i, j) if chained else (i, j)
    image = space.images[i]
    for a, b in zip(path[:-1], path[1:], strict=True):
        image = forward_warp(image, space.warp_field(a, b, chained=False))
    return image


def overlay_picture(space, i, j, *, chained=True):
    """Sketch j in grey under sketch i warped onto it in blue: aligned strokes coincide."""
    warped = warped_sketch(space, i, j, chained=chained)
    base = _grey_rgb(space.images[j], OVERLAY_FADE)
    ink = np.clip(1.0 - warped, 0, 1)[..., None]
    blue = np.array(OVERLAY_WARPED, np.float32)
    return levels_to_uint8(base.astype(np.float32) * (1 - ink) + blue * ink)


def mesh_picture(space, i, j=None, *, scale=2):
    """Sketch i with its warping mesh; warped toward j when j is given."""
    mesh = space.meshes[i]
    verts = mesh.vertices if j is None else space.warped_vertices(i, j)
    img = space.images[i] if j is None else warped_sketch(space, i, j)
    canvas = cv2.resize(_grey_rgb(img, MESH_FADE), None, fx=scale, fy=scale)
    pts = np.rint(verts[mesh.triangles] * scale).astype(np.int32)
    cv2.polylines(canvas, list(pts), True, (120, 150, 230), 1, cv2.LINE_AA)
    s = verts[: mesh.n_samples] * scale
    for x, y in s:
        cv2.circle(canvas, (int(x), int(y)), 2, (220, 60, 40), -1, cv2.LINE_AA)
    return canvas


def embedding_picture(space, *, size=720, thumb=None, marker=None):
    """The 2D design space: Delaunay triangles and a thumbnail of every sketch.

    ``marker`` (x, y) in embedding coordinates draws the pointer. Returns the
    picture and the affine map (scale, offset) from embedding to picture
    pixels, so that a widget can map clicks back.
    """
    pts = space.embedding.astype(np.float64)
    thumb = thumb or max(48, size // 7)
    lo, hi = pts.min(0), pts.max(0)
    span = max(float((hi - lo).max()), 1e-9)
    scale = (size - 2 * thumb) / span
    offset = thumb - lo * scale + ((size - 2 * thumb) - (hi - lo) * scale) / 2
    canvas = np.full((size, size, 3), UINT8_MAX, np.uint8)
    xy = pts * scale + offset
    design = space.design
    for tri in design.triangles:
        p = np.rint(xy[tri]).astype(np.int32)
        cv2.polylines(canvas, [p], True, (170, 190, 230), 1, cv2.LINE_AA)
    if design.is_1d:
        order = np.argsort(design.points @ _line_direction(design.points))
        for a, b in zip(order[:-1], order[1:], strict=True):
            cv2.line(
                canvas,
                tuple(np.rint(xy[a]).astype(int)),
                tuple(np.rint(xy[b]).astype(int)),
                (170, 190, 230),
                1,
                cv2.LINE_AA,
            )
    for i, (x, y) in enumerate(xy):
        t = cv2.resize(space.images[i], (thumb, thumb), interpolation=cv2.INTER_AREA)
        t = cv2.cvtColor(to_uint8(t), cv2.COLOR_GRAY2RGB)
        x0, y0 = int(round(x - thumb / 2)), int(round(y - thumb / 2))
        x0, y0 = min(max(x0, 0), size - thumb), min(max(y0, 0), size - thumb)
        region = canvas[y0 : y0 + thumb, x0 : x0 + thumb]
        np.minimum(region, t, out=region)
        cv2.rectangle(canvas, (x0, y0), (x0 + thumb - 1, y0 + thumb - 1), (200, 200, 200), 1)
        # The number grows with the thumbnail: about a sixth of its side.
        digits = max(0.45, thumb / 170)
        put_text(
            canvas,
            str(i),
            (x0 + 3, y0 + 3 + int(24 * digits)),
            digits,
            (200, 60, 40),
            1 + (thumb > 90),
        )
    if marker is not None:
        m = np.asarray(marker, np.float64) * scale + offset
        cv2.circle(canvas, (int(m[0]), int(m[1])), 7, (220, 40, 40), 2, cv2.LINE_AA)
    return canvas, (scale, offset)


def k_strip(space, weights, ks=(0.0, 2.0, 5.0)):
    """One blend at several k side by side (section 4.2, figure 4b)."""
    frames = [space.render(weights, k=k) for k in ks]
    gap = np.ones((frames[0].shape[0], 6), np.float32)
    parts = []
    for f in frames:
        parts += [f, gap]
    img = to_uint8(np.concatenate(parts[:-1], 1))
    img = cv2.cvtColor(img, cv2.COLOR_GRAY2RGB)
    w = frames[0].shape[1] + 6
    for n, k in enumerate(ks):
        put_text(img, f"k = {k:g}", (n * w + 6, 18), 0.5, (200, 60, 40))
    return img


def warps_picture(space):
    """Every sketch warped onto every other: row i holds :func:`overlay_picture` (i, j), j != i."""
    n = space.n
    rows = [
        np.concatenate([overlay_picture(space, i, j) for j in range(n) if j != i], 1)
        for i in range(n)
    ]
    return np.concatenate(rows, 0)


#: correspondence_picture: white pixels between the two sketches, and the
#: saturation and value (OpenCV 8-bit HSV) of the point colours, whose hue
#: runs once round the colour wheel (0 to 180 in OpenCV's units) over the points.
PAIR_GAP, PAIR_SATURATION, PAIR_VALUE, HUE_TURN = 8, 220, 230, 180
#: Point radius: one pixel per this many pixels of image height, at least 2.
PAIR_RADIUS_PER_PX, PAIR_MIN_RADIUS = 120, 2


def correspondence_picture(image_i, image_j, points, *, max_points=60):
    """Two sketches side by side, corresponding points in matching colours.

    Parameters
    ----------
    image_i, image_j : float (H, W) in [0, 1]
        Two grey sketches of one size.
    points : (K, 4) array
        Rows ``x_i, y_i, x_j, y_j`` in pixels, e.g. ground-truth
        correspondences (:meth:`SyntheticSketches.correspondences`) or the
        picker's.
    max_points : int
        Draw at most this many, evenly spread over the rows.

    Returns
    -------
    uint8 (H, 2 W + 8, 3)

    Examples
    --------
    >>> import numpy as np
    >>> a = np.ones((32, 32), np.float32)
    >>> correspondence_picture(a, a, [[4, 4, 20, 6]]).shape
    (32, 72, 3)
    """
    pts = np.asarray(points, np.float64).reshape(-1, 4)
    if len(pts) > max_points:
        pts = pts[np.linspace(0, len(pts) - 1, max_points).astype(int)]
    a, b = to_uint8(image_i), to_uint8(image_j)
    gap = np.full((a.shape[0], PAIR_GAP), UINT8_MAX, np.uint8)
    canvas = cv2.cvtColor(np.concatenate([a, gap, b], axis=1), cv2.COLOR_GRAY2RGB)
    off = a.shape[1] + PAIR_GAP
    r = max(PAIR_MIN_RADIUS, a.shape[0] // PAIR_RADIUS_PER_PX)
    for k, (xi, yi, xj, yj) in enumerate(pts):
        hue = int(HUE_TURN * k / max(1, len(pts)))
        hsv = np.uint8([[[hue, PAIR_SATURATION, PAIR_VALUE]]])
        colour = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)[0, 0].tolist()
        cv2.circle(canvas, (int(round(xi)), int(round(yi))), r, colour, -1, cv2.LINE_AA)
        cv2.circle(canvas, (int(round(xj)) + off, int(round(yj))), r, colour, -1, cv2.LINE_AA)
    return canvas


#: media_sheet: how far a variant is faded under its red centre lines, their
#: colour (RGB), the white gap between cells, the label colour and height,
#: and the cell width past which text grows with the cell.
SHEET_FADE, SHEET_LINE, SHEET_GAP, SHEET_LABEL, SHEET_LABEL_PX = (
    0.6,
    (220, 30, 30),
    6,
    (30, 60, 160),
    16,
)
SHEET_TEXT_CELL = 256


def _rgb(image):
    """A grey or RGB float image in [0, 1] as RGB uint8."""
    pixels = to_uint8(image)
    return pixels if pixels.ndim == 3 else cv2.cvtColor(pixels, cv2.COLOR_GRAY2RGB)


def _grey(image):
    """A grey float image; RGB goes to Rec. 601 luma, as ``ss.load_sketches`` converts it."""
    image = np.asarray(image, np.float32)
    return image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)


def _text_scale(cell):
    """Text grows with the cell: OpenCV's font scale is in pixels, not in cell widths."""
    return max(1.0, cell.shape[1] / SHEET_TEXT_CELL)


def _label(cell, text):
    k = _text_scale(cell)
    height = int(SHEET_LABEL_PX * k)
    cv2.rectangle(cell, (0, 0), (cell.shape[1] - 1, height), (255, 255, 255), -1)
    put_text(cell, text, (3, height - int(4 * k)), 0.4 * k, SHEET_LABEL)
    return cell


def _reason(cell, text):
    """The refusal's message, wrapped to the cell's width, in red."""
    cell = _label(cell, "refused:")
    k = _text_scale(cell)
    step, width = int(13 * k), int(cell.shape[1] / (6 * k))
    line, y = "", int(2 * SHEET_LABEL_PX * k)
    for word in text.split():
        if line and len(line) + len(word) > width:
            put_text(cell, line, (3, y), 0.35 * k, SHEET_LINE)
            line, y = "", y + step
        line = f"{line} {word}".strip()
    put_text(cell, line, (3, y), 0.35 * k, SHEET_LINE)
    return cell


def _fit(picture, size):
    h, w = picture.shape[:2]
    if (w, h) == size:
        return picture
    shrink = w > size[0]
    return cv2.resize(picture, size, interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)


def media_sheet(variants, *, cell=None):
    """One sketch in several media, each beside what section 3.1 makes of it.

    One row per variant: the variant as given, the normalised image that the
    centre lines are traced on (``pre.media.image`` where preprocessing
    normalises the medium, else ``pre.filtered``), and the centre lines in
    red over the faded variant. A variant that :func:`preprocess` refuses
    keeps its row, with the reason in place of the last two pictures.

    Parameters
    ----------
    variants : sequence of (str, array)
        Labels and images: grey (H, W) or RGB (H, W, 3) floats in [0, 1],
        e.g. ``[(m, ss.datasets.media_variant(sketch, m)) for m in media]``.
        RGB images reach :func:`preprocess` as Rec. 601 grey, as
        ``ss.load_sketches`` converts them. Sizes may differ (scans).
    cell : (int, int), optional
        Width and height of every picture; default the first variant's size.

    Returns
    -------
    uint8 (R cell_h + (R - 1) 6, 3 cell_w + 12, 3)

    References
    ----------
    .. [1] Arora et al., SketchSoup, 2017, section 3.1.

    Examples
    --------
    >>> import numpy as np
    >>> page = np.ones((64, 64), np.float32)
    >>> page[20:23, 8:56] = page[8:56, 30:33] = 0.0
    >>> media_sheet([("as drawn", page), ("grey", 0.5 + 0.5 * page)]).shape
    (134, 204, 3)
    """
    variants = list(variants)
    if cell is None:
        h, w = np.asarray(variants[0][1]).shape[:2]
        cell = (w, h)
    cell = (int(cell[0]), int(cell[1]))
    blank = np.full((cell[1], cell[0], 3), UINT8_MAX, np.uint8)
    rows = []
    for label, image in variants:
        image = np.asarray(image, np.float32)
        size = "" if image.shape[1::-1] == cell else f" ({image.shape[1]} x {image.shape[0]})"
        shown = _label(_fit(_rgb(image), cell), f"{label}{size}")
        try:
            pre = preprocess(_grey(image), name=label)
        except RegistrationError as exc:
            reason = _reason(blank.copy(), str(exc))
            cells = [shown, reason, blank]
        else:
            media = getattr(pre, "media", None)
            normal = media.image if media is not None else pre.filtered
            what = "normalised" if media is not None else "filtered"
            lines = _rgb(1.0 - (1.0 - _grey(image)) * (1.0 - SHEET_FADE))
            lines[pre.centerline] = SHEET_LINE
            cells = [
                shown,
                _label(_fit(_rgb(normal), cell), what),
                _label(_fit(lines, cell), f"centre lines, {len(pre.samples)} samples"),
            ]
        gap = np.full((cell[1], SHEET_GAP, 3), UINT8_MAX, np.uint8)
        rows.append(np.concatenate([cells[0], gap, cells[1], gap, cells[2]], 1))
    gap = np.full((SHEET_GAP, rows[0].shape[1], 3), UINT8_MAX, np.uint8)
    parts = [p for row in rows for p in (row, gap)][:-1]
    return np.concatenate(parts, 0)
