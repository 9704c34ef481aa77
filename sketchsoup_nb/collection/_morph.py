"""Data-driven morphs along a smooth sequence (smooth-sequences paper, section 7.1).

Each consecutive pair (k, k + 1) is triangulated from both sides: on image
k's shape towards k + 1 (the *forward* mesh) and on image k + 1's shape
towards k (the *backward* mesh). A mesh is the shape's contour (the
constraint), a grid of interior points and a ring of points just outside
the contour, so that the anti-aliased rim of the silhouette moves with the
shape; Delaunay (``scipy.spatial``, BSD) with contour segments split until
every one of them is an edge of the triangulation (a conforming Delaunay
triangulation; the ``triangle`` package is not used because its licence
forbids commercial use). The contour points go to their partners and the
other points follow the membrane interpolation of the contour displacement.

A frame at time t moves every vertex linearly; each side warps its own
image, colours and coverage (alpha, from the image's silhouette with a soft
edge), by one affine map per triangle (a vectorised backward barycentric
map and one ``cv2.remap``). The two sides are composited with premultiplied
alpha and weights (1 - t, t), their colours mixed in LCh
(``_appearance.mix_rgb``). A part that only one image has therefore fades
(and shrinks towards its partner arc) instead of snapping in at t = 1, and
no side ever samples the other image's background. The frames at t = 0 and
t = 1 are the images themselves.

Textures: ``"all"`` shows every image of the sequence (the N-step morph);
``"ends"`` carries only the two end images' textures along the chain of
pair warps (the direct morph); an int n carries n evenly chosen images'.
"""

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.spatial import Delaunay

from .._images import levels_to_uint8
from .._validate import check_int
from ..errors import InputError
from ._appearance import mix_rgb

__all__ = [
    "Layer",
    "PairMesh",
    "blend_layers",
    "fold_over_fraction",
    "image_layer",
    "iter_morph",
    "over_background",
    "pair_mesh",
    "render",
    "render_side",
    "texture_anchors",
]

#: Interior vertices aimed at per pair mesh.
INTERIOR_POINTS = 200

#: Rounds of splitting contour segments missing from the triangulation.
CONFORM_ROUNDS = 6

#: Width (px) of the band outside the silhouette that a pair mesh covers, so
#: that the anti-aliased edge of an image (:data:`EDGE`) is inside the mesh.
RIM = 3.0

#: How far (px) outside its silhouette an image's edge may be anti-aliased:
#: the pixels there are part of its layer, with the coverage they show
#: (:func:`image_layer`).
EDGE = 2.0

#: A triangle of the band outside the contour stretched beyond this many
#: times its longest side at the source is not drawn (see ``_drawn_triangles``).
RIM_STRETCH = 3.0


@dataclass(frozen=True, eq=False)
class PairMesh:
    """A triangulated shape and where each vertex goes.

    Attributes
    ----------
    source, target : ndarray of float64, (V, 2)
        Vertex positions on the first and on the second image.
    triangles : ndarray of int, (T, 3)
        One orientation for all at the source, so that a fold is a change
        of sign (see :func:`fold_over_fraction`).
    core : ndarray of bool, (T,), optional
        The triangles inside the shape's contour; the others cover the band
        of :data:`RIM` px outside it. None: every triangle is inside.
    """

    source: np.ndarray
    target: np.ndarray
    triangles: np.ndarray
    core: np.ndarray = None

    def at(self, t):
        """Vertex positions at time t in [0, 1] (linear motion)."""
        return (1.0 - t) * self.source + t * self.target

    @property
    def core_triangles(self):
        """The triangles inside the contour, (T', 3)."""
        return self.triangles if self.core is None else self.triangles[self.core]


@dataclass(frozen=True, eq=False)
class Layer:
    """Colours and coverage of one image or one warped side of a frame.

    Attributes
    ----------
    rgba : ndarray of float32, (H, W, 4)
        Straight (not premultiplied) colour in [0, 255], meaningless where
        the alpha is 0, and coverage in [0, 1].
    box : (x0, y0, x1, y1)
        Outside these columns ``x0:x1`` and rows ``y0:y1`` the alpha is 0
        (the work of a frame is done inside it).
    """

    rgba: np.ndarray
    box: tuple

    @property
    def rgb(self):
        """(H, W, 3) colour."""
        return self.rgba[..., :3]

    @property
    def alpha(self):
        """(H, W) coverage."""
        return self.rgba[..., 3]


def _box_of(alpha):
    rows, cols = np.nonzero(alpha.any(1)), np.nonzero(alpha.any(0))
    if len(rows[0]) == 0:
        return (0, 0, 0, 0)
    return (int(cols[0][0]), int(rows[0][0]), int(cols[0][-1]) + 1, int(rows[0][-1]) + 1)


def _union(a, b):
    if a[2] <= a[0] or a[3] <= a[1]:
        return b
    if b[2] <= b[0] or b[3] <= b[1]:
        return a
    return (min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3]))


def _signed_areas(v, tri):
    a, b, c = v[tri[:, 0]], v[tri[:, 1]], v[tri[:, 2]]
    return 0.5 * (
        (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    )


def _inside_polygon(pts, poly):
    """Even-odd rule, vectorised over points."""
    x, y = pts[:, 0:1], pts[:, 1:2]
    a, b = poly, np.roll(poly, -1, axis=0)
    cross = (a[None, :, 1] > y) != (b[None, :, 1] > y)
    dy = b[:, 1] - a[:, 1]
    t = np.divide(
        y - a[None, :, 1], dy[None], out=np.zeros((len(pts), len(a))), where=dy[None] != 0
    )
    xs = a[None, :, 0] + t * (b[:, 0] - a[:, 0])[None]
    return ((cross & (x < xs)).sum(1) % 2) == 1


def _edges(tri):
    e = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
    e.sort(axis=1)
    return e


def _at_pixels(image, pts):
    rows = np.clip(np.rint(pts[:, 1]).astype(int), 0, image.shape[0] - 1)
    cols = np.clip(np.rint(pts[:, 0]).astype(int), 0, image.shape[1] - 1)
    return image[rows, cols]


def _interior_points(mask, poly, interior):
    """A square grid inside the shape, at least half a step from its edge, and the step."""
    area = float(mask.sum())
    if interior == 0 or area == 0:
        return np.empty((0, 2)), max(2.0, np.sqrt(max(area, 4.0) / 16))
    step = max(2.0, np.sqrt(area / interior))
    dist = cv2.distanceTransform(np.pad(mask, 1).astype(np.uint8), cv2.DIST_L2, 3)[1:-1, 1:-1]
    gx, gy = np.meshgrid(
        np.arange(step / 2, mask.shape[1], step), np.arange(step / 2, mask.shape[0], step)
    )
    cand = np.column_stack([gx.ravel(), gy.ravel()])
    inner = cand[_at_pixels(dist, cand) >= step / 2]
    return inner[_inside_polygon(inner, poly)], step


def _ring_points(mask, step, rim):
    """Points on the outline of the silhouette grown by ``rim`` px, about ``step`` apart."""
    if rim <= 0 or not mask.any():
        return np.empty((0, 2))
    size = 2 * int(np.ceil(rim)) + 1
    disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size))
    grown = cv2.dilate(mask.astype(np.uint8), disc)
    outlines, _ = cv2.findContours(grown, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    pts = []
    for c in outlines:
        c = c[:, 0, :].astype(np.float64)
        if len(c) >= 3:
            pts.append(c[:: max(1, int(round(step)))])
    return np.vstack(pts) if pts else np.empty((0, 2))


def pair_mesh(contour, partners, mask, field, *, interior=INTERIOR_POINTS, rim=RIM):
    """Triangulate one shape, constrained by its contour, and map it onto the next.

    Parameters
    ----------
    contour : array-like, (M, 2)
        The shape's contour (pixels of the first image).
    partners : array-like, (M, 2)
        Each contour point's partner on the second image.
    mask : ndarray of bool, (H, W)
        The shape (for the interior and the ring points).
    field : callable
        ``field(xy) -> xy'``, where interior and ring points go (the membrane
        map, ``_appearance.membrane_field``).
    interior : int
        Interior points aimed at (a square grid inside the shape, kept at
        least half a grid step from the contour).
    rim : float
        Width (px) of the band outside the silhouette that the mesh also
        covers (triangles outside the contour whose centroid is within
        ``rim + 1`` px of the silhouette and no longer than 3 grid steps);
        0 for the contour's inside only.

    Returns
    -------
    PairMesh
        The contour points first (as given, then any split points), then the
        interior points, then the ring.

    References
    ----------
    .. [1] Smooth image sequences paper, section 7.1 (a Delaunay triangulation
       with the shape contours as constraints).
    """
    interior = check_int(interior, "interior", low=0)
    poly = np.asarray(contour, np.float64)
    goal = np.asarray(partners, np.float64)
    inner, step = _interior_points(mask, poly, interior)
    ring = _ring_points(mask, step, rim)
    if len(ring):
        # Ring points closer than a step to the contour would make slivers.
        near = np.min(np.hypot(*(ring[:, None] - poly[None]).transpose(2, 0, 1)), 1)
        ring = ring[near >= 0.5 * min(step, rim)]
    # The contour's points keep their indices; split points are appended, and
    # ``order`` walks the (refined) polygon through them.
    order = np.arange(len(poly))
    for _ in range(CONFORM_ROUNDS):
        tri = Delaunay(np.vstack([poly, inner, ring])).simplices
        n_poly = len(poly)
        have = {tuple(e) for e in _edges(tri)}
        seg = np.column_stack([order, np.roll(order, -1)])
        seg.sort(axis=1)
        missing = np.array([tuple(e) not in have for e in seg])
        if not missing.any():
            break
        # Split each missing segment at its midpoint (its partner: the midpoint
        # of the partners, as the arc-length rule would give).
        i, j = order[missing], np.roll(order, -1)[missing]
        mid = n_poly + np.arange(len(i))
        poly = np.vstack([poly, 0.5 * (poly[i] + poly[j])])
        goal = np.vstack([goal, 0.5 * (goal[i] + goal[j])])
        order = np.insert(order, np.nonzero(missing)[0] + 1, mid)
    pts = np.vstack([poly, inner, ring])
    tri = Delaunay(pts).simplices
    tri = tri[np.abs(_signed_areas(pts, tri)) > 1e-9]
    centroids = pts[tri].mean(1)
    core = _inside_polygon(centroids, poly[order])
    keep = core
    if len(ring):
        outside = cv2.distanceTransform((~mask).astype(np.uint8), cv2.DIST_L2, 3)
        longest = np.max(np.hypot(*(pts[tri] - pts[np.roll(tri, 1, 1)]).transpose(2, 0, 1)), 1)
        keep = core | ((_at_pixels(outside, centroids) <= rim + 1) & (longest <= 3 * step))
    tri, core = tri[keep], core[keep]
    others = np.vstack([inner, ring])
    target = np.vstack([goal, field(others) if len(others) else np.empty((0, 2))])
    # One orientation for every triangle at the source, so a fold is a sign change.
    flip = _signed_areas(pts, tri) < 0
    tri[flip] = tri[flip][:, [0, 2, 1]]
    return PairMesh(source=pts, target=target, triangles=np.ascontiguousarray(tri), core=core)


def fold_over_fraction(mesh, t):
    """Fraction of the mesh's triangles inside the contour turned over at time t.

    Parameters
    ----------
    mesh : PairMesh
    t : float
        0 is the first image (no folds by construction), 1 the second.

    Returns
    -------
    float
        Over :attr:`PairMesh.core_triangles` (the band outside the contour
        carries only the soft edge).
    """
    tri = mesh.core_triangles
    if len(tri) == 0:
        return 0.0
    return float((_signed_areas(mesh.at(t), tri) < 0).mean())


def image_layer(image, mask, background=None):
    """An image as a layer: its object's colours, and its coverage as alpha.

    Parameters
    ----------
    image : ndarray, (H, W, 3) uint8
    mask : ndarray of bool, (H, W)
    background : array-like, (3,), optional
        The image's background colour (by default the median of the pixels
        outside the mask).

    Returns
    -------
    Layer
        Alpha 1 on the silhouette. Within :data:`EDGE` px outside it, where an
        image's edge is anti-aliased, each pixel is taken as the nearest
        silhouette pixel's colour laid over the background: its colour is
        that colour (the object's colour bled outwards) and its alpha the
        share of it the pixel shows (its projection on the line from the
        background to that colour), so that the layer laid over the
        background gives the image back; a hard-edged image keeps its hard
        edge. Carried and resampled along a chain of warps, the image's own
        edge pixels (part background) would show as a pale halo round the
        object.

    Examples
    --------
    >>> import numpy as np
    >>> mask = np.zeros((9, 9), bool)
    >>> mask[3:6, 3:6] = True
    >>> image = np.full((9, 9, 3), 255, np.uint8)
    >>> image[mask] = (15, 15, 255)
    >>> image[4, 6] = (195, 195, 255)  # a quarter covered
    >>> layer = image_layer(image, mask)
    >>> [round(float(a), 2) for a in layer.alpha[4, 4:]]
    [1.0, 1.0, 0.25, 0.0, 0.0]
    >>> layer.rgb[4, 6].tolist()
    [15.0, 15.0, 255.0]
    """
    mask = np.asarray(mask, bool)
    rgb = np.asarray(image, np.float32).copy()
    alpha = mask.astype(np.float32)
    if not mask.any():
        return Layer(np.dstack([rgb, alpha]), (0, 0, 0, 0))
    if background is None:
        background = np.median(rgb[~mask], axis=0) if (~mask).any() else np.full(3, 255.0)
    bg = np.asarray(background, np.float32).reshape(3)
    outside, nearest = cv2.distanceTransformWithLabels(
        (~mask).astype(np.uint8), cv2.DIST_L2, 5, labelType=cv2.DIST_LABEL_PIXEL
    )
    band = ~mask & (outside <= EDGE)
    if band.any():
        # Labels number the silhouette's pixels in row-major order.
        rows, cols = np.nonzero(mask)
        colour = rgb[rows[nearest[band] - 1], cols[nearest[band] - 1]]
        towards = colour - bg
        norm = (towards * towards).sum(1)
        share = np.divide(
            ((rgb[band] - bg) * towards).sum(1),
            norm,
            out=np.zeros(len(norm), np.float32),
            where=norm > 1.0,
        )
        rgb[band] = colour
        alpha[band] = np.clip(share, 0.0, 1.0)
    rgba = np.dstack([rgb, alpha])
    return Layer(rgba, _box_of(alpha > 0))


def _affines(dst, src):
    """Per-triangle 2 x 3 maps taking the (T, 3, 2) ``dst`` corners onto ``src``.

    The inverse of each corner matrix in closed form; a triangle collapsed
    to a line or a point at ``dst`` (no pixel inside it) takes the
    pseudo-inverse.
    """
    ones = np.ones(dst.shape[:2] + (1,))
    d = np.concatenate([dst, ones], -1)  # (T, 3, 3): rows are corners
    s = np.concatenate([src, ones], -1)
    det = np.linalg.det(d)
    flat = np.abs(det) < 1e-9
    inv = np.empty_like(d)
    if (~flat).any():
        inv[~flat] = np.linalg.inv(d[~flat])
    if flat.any():
        inv[flat] = np.linalg.pinv(d[flat])
    # Solve d @ X = s for X (3 x 3); the map is X^T's first two rows.
    x = inv @ s
    return np.transpose(x, (0, 2, 1))[:, :2]


def _labels(v, tri, shape):
    label = np.full(shape, -1, np.int32)
    fixed = np.rint(v * 16).astype(np.int32)
    for i, t in enumerate(tri):
        cv2.fillPoly(label, [fixed[t]], int(i), lineType=cv2.LINE_8, shift=4)
    return label


def _remap_points(image, mx, my, width=1024):
    """Bilinear samples of ``image`` at K points (remap needs maps under 32767 wide)."""
    k = len(mx)
    rows = -(-k // width)
    pad = rows * width - k
    grid_x = np.pad(mx, (0, pad)).reshape(rows, width)
    grid_y = np.pad(my, (0, pad)).reshape(rows, width)
    out = cv2.remap(image, grid_x, grid_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return out.reshape(rows * width, -1)[:k]


def render_side(mesh, t, layer):
    """One side of a frame: ``layer`` (on the mesh's source) warped to the mesh at time t.

    Parameters
    ----------
    mesh : PairMesh
    t : float
        Geometry: the vertices sit at ``(1 - t) source + t target``.
    layer : Layer
        Colours and coverage at the mesh's source.

    Returns
    -------
    Layer
        Alpha 0 wherever the warped mesh does not reach.
    """
    h, w = layer.alpha.shape
    rgba = np.zeros((h, w, 4), np.float32)
    v = mesh.at(t)
    tri = _drawn_triangles(mesh, v)
    if len(tri) == 0:
        return Layer(rgba, (0, 0, 0, 0))
    lo = np.clip(np.floor(v.min(0)).astype(int) - 1, 0, [w - 1, h - 1])
    hi = np.clip(np.ceil(v.max(0)).astype(int) + 2, 1, [w, h])
    label = _labels(v - lo, tri, (hi[1] - lo[1], hi[0] - lo[0]))
    rows, cols = np.nonzero(label >= 0)
    if len(rows) == 0:
        return Layer(rgba, (0, 0, 0, 0))
    idx = label[rows, cols]
    xs, ys = (cols + lo[0]).astype(np.float64), (rows + lo[1]).astype(np.float64)
    m = _affines(v[tri], mesh.source[tri])[idx]
    mx = (m[:, 0, 0] * xs + m[:, 0, 1] * ys + m[:, 0, 2]).astype(np.float32)
    my = (m[:, 1, 0] * xs + m[:, 1, 1] * ys + m[:, 1, 2]).astype(np.float32)
    rgba[ys.astype(int), xs.astype(int)] = _remap_points(layer.rgba, mx, my)
    return Layer(rgba, (int(lo[0]), int(lo[1]), int(hi[0]), int(hi[1])))


def _longest_edges(v, tri):
    corners = v[tri]
    return np.max(np.hypot(*(corners - np.roll(corners, 1, 1)).transpose(2, 0, 1)), 1)


def _drawn_triangles(mesh, v):
    """The triangles a side draws at vertex positions v.

    Those of the band outside the contour carry only the soft edge; one
    stretched to more than :data:`RIM_STRETCH` times its longest side at the
    source (where the outline of a part is pulled along, or the band bridges
    two limbs that move apart) would smear that edge into a faint streak,
    and is left out.
    """
    tri = mesh.triangles
    if mesh.core is None or mesh.core.all():
        return tri
    rim = ~mesh.core
    stretched = np.zeros(len(tri), bool)
    stretched[rim] = _longest_edges(v, tri[rim]) > RIM_STRETCH * _longest_edges(
        mesh.source, tri[rim]
    )
    return tri[~stretched]


def blend_layers(layer_a, layer_b, w):
    """Premultiplied-alpha mix of two layers with weights ``(1 - w, w)``.

    ``alpha = (1 - w) alpha_a + w alpha_b``; where both cover, the colours mix
    in LCh (``_appearance.mix_rgb``) with the share ``w alpha_b / alpha`` of
    b, so that complementary colours do not grey out; where one covers, its
    colour is kept as is and its coverage weighed.

    Returns
    -------
    Layer
    """
    x0, y0, x1, y1 = box = _union(layer_a.box, layer_b.box)
    out = np.zeros_like(layer_a.rgba)
    a, b = layer_a.rgba[y0:y1, x0:x1], layer_b.rgba[y0:y1, x0:x1]
    wa, wb = (1.0 - w) * a[..., 3], w * b[..., 3]
    alpha = wa + wb
    share = np.divide(wb, alpha, out=np.zeros_like(alpha), where=alpha > 0)
    crop = out[y0:y1, x0:x1]
    crop[..., :3] = np.where((share >= 1.0)[..., None], b[..., :3], a[..., :3])
    both = (share > 0.0) & (share < 1.0)
    if both.any():
        crop[both, :3] = mix_rgb(a[both, :3], b[both, :3], share[both])
    crop[..., 3] = alpha
    return Layer(out, box)


def over_background(layer, background, *, rgba=False):
    """The layer laid over a flat background colour, as uint8 RGB (or RGBA, alpha kept)."""
    h, w = layer.alpha.shape
    x0, y0, x1, y1 = layer.box
    out = np.empty((h, w, 4 if rgba else 3), np.uint8)
    out[..., :3] = levels_to_uint8(np.asarray(background, np.float64))
    if rgba:
        out[..., 3] = 0
    crop = layer.rgba[y0:y1, x0:x1]
    a = crop[..., 3:]
    bg = np.asarray(background, np.float32).reshape(1, 1, 3)
    out[y0:y1, x0:x1, :3] = levels_to_uint8(a * crop[..., :3] + (1.0 - a) * bg)
    if rgba:
        out[y0:y1, x0:x1, 3] = levels_to_uint8(255.0 * crop[..., 3])
    return out


def _with_alpha(rgb, alpha):
    return np.dstack([rgb, levels_to_uint8(255.0 * alpha)])


def render(meshes, t, layer_a, layer_b, background, *, rgba=False):
    """One frame between two images: both sides warped to time t and composited.

    Parameters
    ----------
    meshes : (PairMesh, PairMesh)
        The pair's forward mesh (on image a's shape towards b) and backward
        mesh (on b's shape towards a).
    t : float
        Time in [0, 1]: the geometry, and the weight of b.
    layer_a, layer_b : Layer
        The two images' colours and coverage (:func:`image_layer`).
    background : array-like, (3,)
        Colour where neither side covers.
    rgba : bool
        Also return the frame's coverage as a fourth channel (0-255).

    Returns
    -------
    ndarray of uint8, (H, W, 3) or (H, W, 4)

    References
    ----------
    .. [1] Smooth image sequences paper, section 7.1 ("a simple
       triangulation-based linear morph").
    """
    forward, backward = meshes
    side_a = render_side(forward, t, layer_a)
    side_b = render_side(backward, 1.0 - t, layer_b)
    return over_background(blend_layers(side_a, side_b, t), background, rgba=rgba)


def texture_anchors(textures, n):
    """The images whose textures a morph carries: ``"all"``, ``"ends"`` or a count.

    Returns
    -------
    ndarray of int
        Sorted indices, always including 0 and n - 1.
    """
    if isinstance(textures, str):
        if textures == "all":
            return np.arange(n)
        if textures == "ends":
            return np.array([0, n - 1])
        raise InputError(f"textures must be 'all', 'ends' or an int >= 2; got {textures!r}")
    count = check_int(textures, "textures", low=2, high=n)
    return np.unique(np.rint(np.linspace(0, n - 1, count)).astype(int))


def _segment_layers(layers, meshes, lo, hi):
    """Layers of images lo..hi: the anchors' carried along the pair warps from both sides."""
    ahead = [layers[lo]]
    for k in range(lo, hi):
        ahead.append(render_side(meshes(k)[0], 1.0, ahead[-1]))
    behind = [layers[hi]]
    for k in range(hi - 1, lo - 1, -1):
        behind.append(render_side(meshes(k)[1], 1.0, behind[-1]))
    behind = behind[::-1]
    out = [
        blend_layers(ahead[k - lo], behind[k - lo], (k - lo) / (hi - lo))
        for k in range(lo, hi + 1)
    ]
    # The anchors themselves keep their own pixels.
    out[0], out[-1] = layers[lo], layers[hi]
    return out


def iter_morph(images, masks, meshes, backgrounds, *, steps=8, textures="all", rgba=False):
    """Frames of the morph through a sequence, generated one at a time.

    Parameters
    ----------
    images : list of ndarray, (H, W, 3) uint8
    masks : list of ndarray of bool, (H, W)
        The images' silhouettes (their alpha, :func:`image_layer`).
    meshes : callable
        ``meshes(k) -> (forward, backward)``, the two PairMesh of pair
        (k, k + 1) (built once, cached by the caller).
    backgrounds : array-like, (N, 3)
    steps : int
        Frames per pair; frame ``k * steps`` is image k itself when its
        texture is shown (always for the anchors of ``textures``).
    textures : "all", "ends" or int

    Yields
    ------
    ndarray of uint8, (H, W, 3)
        ``(N - 1) * steps + 1`` frames.

    References
    ----------
    .. [1] Smooth image sequences paper, section 7.1 (N-step and direct morphs).
    """
    steps = check_int(steps, "steps", low=1)
    n = len(images)
    anchors = texture_anchors(textures, n)
    layers = {}

    def layer(k):
        if k not in layers:
            layers[k] = image_layer(images[k], masks[k], backgrounds[k])
        return layers[k]

    for lo, hi in zip(anchors[:-1], anchors[1:], strict=True):
        if hi - lo == 1:
            tex = [layer(lo), layer(hi)]
        else:
            tex = _segment_layers({k: layer(k) for k in (lo, hi)}, meshes, lo, hi)
        for k in range(lo, hi):
            pair = meshes(k)
            a, b = tex[k - lo], tex[k + 1 - lo]
            if k == lo:
                yield _with_alpha(images[k], a.alpha) if rgba else images[k]
            else:
                yield over_background(a, backgrounds[k], rgba=rgba)
            for i in range(1, steps):
                t = i / steps
                bg = (1 - t) * np.asarray(backgrounds[k], float) + t * np.asarray(
                    backgrounds[k + 1], float
                )
                yield render(pair, t, a, b, bg, rgba=rgba)
        layers.pop(lo, None)
    yield _with_alpha(images[-1], layer(n - 1).alpha) if rgba else images[-1]
