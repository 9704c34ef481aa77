"""Data-driven morphs along a smooth sequence (smooth-sequences paper, section 7.1).

Each consecutive pair (k, k + 1) is triangulated once: the contour of image
k (the constraint) and a grid of interior points, with Delaunay
(``scipy.spatial``, BSD) and contour segments split until every one of them
is an edge of the triangulation (a conforming Delaunay triangulation; the
``triangle`` package is not used because its licence forbids commercial
use); triangles outside the shape are dropped. The contour points go to
their partners on image k + 1 and the interior points follow the membrane
interpolation of the contour displacement. Frames between the two images
move every vertex linearly and cross-dissolve the two textures, each
warped by one affine map per triangle (a vectorised backward barycentric
map and one ``cv2.remap``).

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

__all__ = [
    "PairMesh",
    "fold_over_fraction",
    "iter_morph",
    "pair_mesh",
    "render",
    "texture_anchors",
]

#: Interior vertices aimed at per pair mesh.
INTERIOR_POINTS = 200

#: Rounds of splitting contour segments missing from the triangulation.
CONFORM_ROUNDS = 6


@dataclass(frozen=True, eq=False)
class PairMesh:
    """A triangulated shape and where each vertex goes.

    Attributes
    ----------
    source, target : ndarray of float64, (V, 2)
        Vertex positions on the first and on the second image.
    triangles : ndarray of int, (T, 3)
        Counter-clockwise on screen at the source (positive shoelace area in
        image coordinates is not assumed; see :func:`fold_over_fraction`).
    """

    source: np.ndarray
    target: np.ndarray
    triangles: np.ndarray

    def at(self, t):
        """Vertex positions at time t in [0, 1] (linear motion)."""
        return (1.0 - t) * self.source + t * self.target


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


def pair_mesh(contour, partners, mask, field, *, interior=INTERIOR_POINTS):
    """Triangulate one shape, constrained by its contour, and map it onto the next.

    Parameters
    ----------
    contour : array-like, (M, 2)
        The shape's contour (pixels of the first image).
    partners : array-like, (M, 2)
        Each contour point's partner on the second image.
    mask : ndarray of bool, (H, W)
        The shape (for the interior points).
    field : callable
        ``field(xy) -> xy'``, where interior points go (the membrane map,
        ``_appearance.membrane_field``).
    interior : int
        Interior points aimed at (a square grid inside the shape, kept at
        least half a grid step from the contour).

    Returns
    -------
    PairMesh

    References
    ----------
    .. [1] Smooth image sequences paper, section 7.1 (a Delaunay triangulation
       with the shape contours as constraints).
    """
    interior = check_int(interior, "interior", low=0)
    poly = np.asarray(contour, np.float64)
    goal = np.asarray(partners, np.float64)
    area = float(mask.sum())
    inner = np.empty((0, 2))
    if interior > 0 and area > 0:
        step = max(2.0, np.sqrt(area / interior))
        dist = cv2.distanceTransform(np.pad(mask, 1).astype(np.uint8), cv2.DIST_L2, 3)[1:-1, 1:-1]
        ys = np.arange(step / 2, mask.shape[0], step)
        xs = np.arange(step / 2, mask.shape[1], step)
        gx, gy = np.meshgrid(xs, ys)
        cand = np.column_stack([gx.ravel(), gy.ravel()])
        ri, ci = np.rint(cand[:, 1]).astype(int), np.rint(cand[:, 0]).astype(int)
        keep = (
            dist[np.clip(ri, 0, mask.shape[0] - 1), np.clip(ci, 0, mask.shape[1] - 1)] >= step / 2
        )
        inner = cand[keep]
        inner = inner[_inside_polygon(inner, poly)]
    for _ in range(CONFORM_ROUNDS):
        pts = np.vstack([poly, inner])
        tri = Delaunay(pts).simplices
        n = len(poly)
        have = {tuple(e) for e in _edges(tri)}
        seg = np.column_stack([np.arange(n), (np.arange(n) + 1) % n])
        seg.sort(axis=1)
        missing = np.array([tuple(s) not in have for s in seg])
        if not missing.any():
            break
        # Split each missing segment at its midpoint (its partner: the midpoint
        # of the partners, as the arc-length rule would give).
        new_poly, new_goal = [], []
        for i in range(n):
            new_poly.append(poly[i])
            new_goal.append(goal[i])
            if missing[i]:
                j = (i + 1) % n
                new_poly.append(0.5 * (poly[i] + poly[j]))
                new_goal.append(0.5 * (goal[i] + goal[j]))
        poly, goal = np.array(new_poly), np.array(new_goal)
    pts = np.vstack([poly, inner])
    tri = Delaunay(pts).simplices
    centroids = pts[tri].mean(1)
    keep = _inside_polygon(centroids, poly) & (np.abs(_signed_areas(pts, tri)) > 1e-9)
    tri = tri[keep]
    target = np.vstack([goal, field(inner) if len(inner) else np.empty((0, 2))])
    # One orientation for every triangle at the source, so a fold is a sign change.
    flip = _signed_areas(pts, tri) < 0
    tri[flip] = tri[flip][:, [0, 2, 1]]
    return PairMesh(source=pts, target=target, triangles=np.ascontiguousarray(tri))


def fold_over_fraction(mesh, t):
    """Fraction of the mesh's triangles turned over (negative area) at time t.

    Parameters
    ----------
    mesh : PairMesh
    t : float
        0 is the first image (no folds by construction), 1 the second.

    Returns
    -------
    float
    """
    if len(mesh.triangles) == 0:
        return 0.0
    return float((_signed_areas(mesh.at(t), mesh.triangles) < 0).mean())


def _affines(dst, src):
    """Per-triangle 2 x 3 maps taking the (T, 3, 2) ``dst`` corners onto ``src``."""
    ones = np.ones(dst.shape[:2] + (1,))
    d = np.concatenate([dst, ones], -1)  # (T, 3, 3): rows are corners
    s = np.concatenate([src, ones], -1)
    # Solve d @ X = s for X (3 x 3); the map is X^T's first two rows.
    x = np.linalg.pinv(d) @ s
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


def render(mesh, t, texture_a, texture_b, weight_b, background):
    """One frame: both textures warped to the mesh at time t and cross-dissolved.

    Parameters
    ----------
    mesh : PairMesh
    t : float
        Geometry: the vertices sit at ``(1 - t) source + t target``.
    texture_a, texture_b : ndarray, (H, W, 3) uint8
        The images at the source and at the target of the mesh.
    weight_b : float
        Share of ``texture_b`` in the blend.
    background : array-like, (3,)
        Colour outside the shape.

    Returns
    -------
    ndarray of uint8, (H, W, 3)

    References
    ----------
    .. [1] Smooth image sequences paper, section 7.1 ("a simple
       triangulation-based linear morph").
    """
    h, w = texture_a.shape[:2]
    v = mesh.at(t)
    tri = mesh.triangles
    out = np.empty((h, w, 3), np.uint8)
    out[:] = levels_to_uint8(np.asarray(background, np.float64))
    if len(tri) == 0:
        return out
    lo = np.clip(np.floor(v.min(0)).astype(int) - 1, 0, [w - 1, h - 1])
    hi = np.clip(np.ceil(v.max(0)).astype(int) + 2, 1, [w, h])
    label = _labels(v - lo, tri, (hi[1] - lo[1], hi[0] - lo[0]))
    rows, cols = np.nonzero(label >= 0)
    if len(rows) == 0:
        return out
    idx = label[rows, cols]
    xs, ys = (cols + lo[0]).astype(np.float64), (rows + lo[1]).astype(np.float64)
    acc = np.zeros((len(rows), 3), np.float32)
    for tex, share, src in (
        (texture_a, 1.0 - weight_b, mesh.source),
        (texture_b, weight_b, mesh.target),
    ):
        if share <= 0:
            continue
        m = _affines(v[tri], src[tri])[idx]
        mx = (m[:, 0, 0] * xs + m[:, 0, 1] * ys + m[:, 0, 2]).astype(np.float32)
        my = (m[:, 1, 0] * xs + m[:, 1, 1] * ys + m[:, 1, 2]).astype(np.float32)
        warped = _remap_points(tex, mx, my)
        acc += share * warped.astype(np.float32)
    out[ys.astype(int), xs.astype(int)] = levels_to_uint8(acc)
    return out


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


def _blend(a, b, w):
    return levels_to_uint8((1 - w) * a.astype(np.float32) + w * b.astype(np.float32))


def _segment_textures(images, meshes, backgrounds, lo, hi):
    """Textures of images lo..hi carried from both anchors along the pair warps."""
    ahead = [images[lo]]
    for k in range(lo, hi):
        ahead.append(render(meshes(k), 1.0, ahead[-1], ahead[-1], 0.0, backgrounds[k + 1]))
    behind = [images[hi]]
    for k in range(hi - 1, lo - 1, -1):
        behind.append(render(meshes(k), 0.0, behind[-1], behind[-1], 1.0, backgrounds[k]))
    behind = behind[::-1]
    out = []
    for k in range(lo, hi + 1):
        w = (k - lo) / (hi - lo)
        out.append(_blend(ahead[k - lo], behind[k - lo], w))
    # The anchors themselves keep their own pixels.
    out[0], out[-1] = images[lo], images[hi]
    return out


def iter_morph(images, meshes, backgrounds, *, steps=8, textures="all"):
    """Frames of the morph through a sequence, generated one at a time.

    Parameters
    ----------
    images : list of ndarray, (H, W, 3) uint8
    meshes : callable
        ``meshes(k) -> PairMesh`` of pair (k, k + 1) (built once, cached by
        the caller).
    backgrounds : array-like, (N, 3)
    steps : int
        Frames per pair; frame ``k * steps`` is image k's texture.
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
    for lo, hi in zip(anchors[:-1], anchors[1:], strict=True):
        tex = (
            images[lo : hi + 1]
            if hi - lo == 1
            else _segment_textures(images, meshes, backgrounds, lo, hi)
        )
        for k in range(lo, hi):
            mesh = meshes(k)
            a, b = tex[k - lo], tex[k + 1 - lo]
            yield a
            for i in range(1, steps):
                t = i / steps
                bg = (1 - t) * np.asarray(backgrounds[k], float) + t * np.asarray(
                    backgrounds[k + 1], float
                )
                yield render(mesh, t, a, b, t, bg)
    yield images[-1]
