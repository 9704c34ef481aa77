"""The shape-preserving mesh warp (SketchSoup section 3.4, after [LGJA09]).

A triangle mesh over the point samples of a sketch, plus a coarse grid of
free vertices so that the mesh covers the whole canvas and the warp extends
smoothly past the strokes. The warp minimises ``w_c E_c + w_s E_s`` (eq. 2):
correspondence constraints on matched samples (eq. 3) and, for every
triangle, the distance of its warped shape from a similarity of its rest
shape (eq. 4). All terms are linear in the warped vertex positions, so one
sparse least-squares solve gives the warp.

References
----------
.. [1] R. Arora, I. Darolia, V. P. Namboodiri, K. Singh, A. Bousseau,
   "SketchSoup: Exploratory Ideation using Design Sketches", Computer
   Graphics Forum 36(8), 2017, section 3.4, eqs. (2)-(4).
.. [2] F. Liu, M. Gleicher, H. Jin, A. Agarwala, "Content-Preserving Warps
   for 3D Video Stabilization", SIGGRAPH 2009 ([LGJA09] in [1]).
"""

from dataclasses import dataclass

import cv2
import numpy as np
import scipy.sparse as sp
from scipy.interpolate import RBFInterpolator
from scipy.sparse.linalg import spsolve
from scipy.spatial import Delaunay

from ..errors import InputError, RegistrationError

#: A faint pull of every vertex toward its rest position, far weaker than
#: any real term: it fixes the similarity gauge when there are fewer than
#: two constraints and never moves a constrained solution measurably.
GAUGE_WEIGHT = 1e-6


@dataclass
class Mesh:
    """A triangle mesh over one sketch's canvas.

    Attributes
    ----------
    vertices : float64 (V, 2)
        Rest positions; the first ``n_samples`` are the sketch's samples.
    triangles : int64 (T, 3)
    n_samples : int
    frames : float64 (T, 3, 2)
        For each triangle and each of its three vertex orders, the
        coordinates (a, b) of the third vertex in the frame of the first
        two (eq. 4).
    shape : (H, W)
        The canvas.

    References
    ----------
    .. [1] Arora et al., SketchSoup, 2017, section 3.4, eq. (4).
    """

    vertices: np.ndarray
    triangles: np.ndarray
    n_samples: int
    frames: np.ndarray
    shape: tuple

    @classmethod
    def from_triangles(cls, vertices, triangles, n_samples, shape):
        """A mesh of given vertices and triangles, with its frames computed.

        Examples
        --------
        >>> import numpy as np
        >>> v, t = np.array([[0.0, 0.0], [2.0, 0.0], [0.0, 1.0]]), np.array([[0, 1, 2]])
        >>> Mesh.from_triangles(v, t, 3, (4, 4)).frames[0, 0].tolist()
        [0.0, 0.5]
        """
        vertices = np.asarray(vertices, np.float64)
        triangles = np.asarray(triangles, np.int64)
        return cls(vertices, triangles, int(n_samples), _frames(vertices, triangles), tuple(shape))


def build_mesh(samples, shape, *, grid=None):
    """Triangulate the samples plus a coarse grid covering the canvas.

    Parameters
    ----------
    samples : (K, 2)
        The sketch's point samples (x, y).
    shape : (H, W)
        The canvas.
    grid : float, optional
        Spacing of the free grid vertices (default: 1/12 of the longer side);
        grid vertices closer than half a spacing to a sample are dropped.

    Returns
    -------
    Mesh
        Delaunay triangles of the samples (first) and the grid vertices,
        zero-area ones dropped.

    Raises
    ------
    RegistrationError
        Fewer than 3 samples, or samples that cannot be triangulated.

    References
    ----------
    .. [1] Arora et al., SketchSoup, 2017, section 3.4 ("embed the point
       samples of the first sketch into a triangular warping mesh").

    Examples
    --------
    >>> mesh = build_mesh([(10, 10), (50, 12), (30, 40)], (60, 60))
    >>> mesh.n_samples, mesh.vertices[:3].tolist()
    (3, [[10.0, 10.0], [50.0, 12.0], [30.0, 40.0]])
    """
    samples = np.asarray(samples, np.float64)
    h, w = shape
    if len(samples) < 3:
        raise RegistrationError(f"need at least 3 samples to build a mesh, got {len(samples)}")
    g = grid or max(h, w) / 12.0
    xs = np.linspace(-0.5, w - 0.5, max(2, int(round(w / g)) + 1))
    ys = np.linspace(-0.5, h - 0.5, max(2, int(round(h / g)) + 1))
    gx, gy = np.meshgrid(xs, ys)
    grid_pts = np.stack([gx.ravel(), gy.ravel()], 1)
    on_border = (
        (grid_pts[:, 0] <= -0.5) | (grid_pts[:, 0] >= w - 0.5) | (grid_pts[:, 1] <= -0.5)
    ) | (grid_pts[:, 1] >= h - 0.5)
    d2 = ((grid_pts[:, None, :] - samples[None, :, :]) ** 2).sum(-1).min(1)
    grid_pts = grid_pts[on_border | (d2 > (0.5 * g) ** 2)]
    vertices = np.concatenate([samples, grid_pts], 0)
    try:
        tri = Delaunay(vertices)
    except Exception as exc:  # scipy raises QhullError for degenerate input
        raise RegistrationError(f"could not triangulate the samples: {exc}") from None
    triangles = tri.simplices.astype(np.int64)
    p = vertices[triangles]
    area2 = (p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1]) - (p[:, 1, 1] - p[:, 0, 1]) * (
        p[:, 2, 0] - p[:, 0, 0]
    )
    triangles = triangles[np.abs(area2) > 1e-9]
    return Mesh.from_triangles(vertices, triangles, len(samples), (h, w))


#: Up to this many point pairs, :func:`fit_points` fits an affine map; beyond,
#: a thin-plate spline (which passes through every pair).
AFFINE_UP_TO = 4


def _similarity(src, dst):
    """Least-squares rotation, uniform scale and translation (a 2 x 3 matrix)."""
    cs, cd = src.mean(0), dst.mean(0)
    a, b = src - cs, dst - cd
    den = max(float((a**2).sum()), 1e-12)
    c = float((a * b).sum()) / den
    s = float((a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]).sum()) / den
    m = np.array([[c, -s], [s, c]])
    return np.c_[m, cd - m @ cs]


def fit_points(src, dst, points):
    """The smooth map of a few point pairs ``src -> dst``, applied to ``points``.

    One pair gives a translation, two a similarity, three to
    :data:`AFFINE_UP_TO` an affine map (least squares), more a thin-plate
    spline with an affine part, which passes through every pair. Pairs that
    do not fix an affine map (all on one line) give the similarity.

    Parameters
    ----------
    src, dst : (K, 2) arrays
        The pairs (x, y), K >= 1.
    points : (N, 2) array
        Where to evaluate the map.

    Returns
    -------
    float64 (N, 2)

    Raises
    ------
    InputError
        No pairs, or not as many targets as sources.

    References
    ----------
    .. [1] F. L. Bookstein, "Principal Warps: Thin-Plate Splines and the
       Decomposition of Deformations", IEEE TPAMI 11(6), 1989.

    Examples
    --------
    >>> import numpy as np
    >>> src = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]])
    >>> fit_points(src, src * 2 + 1, [[5.0, 5.0]]).round(6).tolist()
    [[11.0, 11.0]]
    """
    src = np.asarray(src, np.float64).reshape(-1, 2)
    dst = np.asarray(dst, np.float64).reshape(-1, 2)
    points = np.asarray(points, np.float64).reshape(-1, 2)
    if len(src) != len(dst) or len(src) == 0:
        raise InputError(
            f"fit_points needs one target per source and at least one pair; got {len(src)} "
            f"sources and {len(dst)} targets"
        )
    if len(src) == 1:
        return points + (dst[0] - src[0])
    m = _similarity(src, dst)
    spread = src - src.mean(0)
    tol = 1e-6 * max(1.0, float(np.abs(spread).max()))
    if len(src) >= 3 and np.linalg.matrix_rank(spread, tol=tol) == 2:
        if len(src) > AFFINE_UP_TO:
            spline = RBFInterpolator(src, dst, kernel="thin_plate_spline", degree=1)
            return spline(points)
        m = np.linalg.lstsq(np.c_[src, np.ones(len(src))], dst, rcond=None)[0].T
    return points @ m[:, :2].T + m[:, 2]


def _rot90(v):
    return np.stack([-v[..., 1], v[..., 0]], -1)


def _frames(vertices, triangles):
    """(a, b) of w in the frame {v - u, R90(v - u)} for the 3 vertex orders."""
    out = np.empty((len(triangles), 3, 2))
    for k in range(3):
        u = vertices[triangles[:, k]]
        v = vertices[triangles[:, (k + 1) % 3]]
        w = vertices[triangles[:, (k + 2) % 3]]
        e = v - u
        n2 = (e**2).sum(1)
        d = w - u
        out[:, k, 0] = (d * e).sum(1) / n2
        out[:, k, 1] = (d * _rot90(e)).sum(1) / n2
    return out


def _shape_rows(mesh):
    """Sparse rows of E_s (eq. 4) over unknowns [x_0..x_V-1, y_0..y_V-1]."""
    nv = len(mesh.vertices)
    tri = mesh.triangles
    rows, cols, vals = [], [], []
    r = 0
    for k in range(3):
        iu, iv, iw = tri[:, k], tri[:, (k + 1) % 3], tri[:, (k + 2) % 3]
        a, b = mesh.frames[:, k, 0], mesh.frames[:, k, 1]
        t = len(tri)
        idx = np.arange(t)
        # x row: w'x - u'x - a (v'x - u'x) + b (v'y - u'y) = 0
        # y row: w'y - u'y - a (v'y - u'y) - b (v'x - u'x) = 0
        # (R90 (x, y) = (-y, x)).
        rx = r + idx
        ry = r + t + idx
        for rr, cc, vv in (
            (rx, iw, 1.0),
            (rx, iu, a - 1.0),
            (rx, iv, -a),
            (rx, iv + nv, b),
            (rx, iu + nv, -b),
            (ry, iw + nv, 1.0),
            (ry, iu + nv, a - 1.0),
            (ry, iv + nv, -a),
            (ry, iv, -b),
            (ry, iu, b),
        ):
            rows.append(rr)
            cols.append(cc)
            vals.append(np.broadcast_to(vv, rr.shape))
        r += 2 * t
    return sp.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
        shape=(r, 2 * nv),
    )


class MeshWarper:
    """Solves eq. 2 repeatedly on one mesh with different constraints.

    The triangle-shape part of the normal equations depends only on the
    mesh, so it is built once per sketch and reused for every partner
    sketch and iteration.

    Parameters
    ----------
    mesh : Mesh
    w_c, w_s : float
        Weights of the correspondence and triangle-shape terms (eq. 2;
        paper: 5 and 6).

    References
    ----------
    .. [1] Arora et al., SketchSoup, 2017, section 3.4, eqs. (2)-(4).

    Examples
    --------
    A warp pinned to a translation of every vertex is that translation:

    >>> import numpy as np
    >>> mesh = build_mesh([(10, 10), (50, 12), (30, 40), (20, 30)], (60, 60))
    >>> ids = np.arange(len(mesh.vertices))
    >>> moved = MeshWarper(mesh).solve(ids, mesh.vertices + (3, -2), np.ones(len(ids)))
    >>> bool(np.allclose(moved, mesh.vertices + (3, -2), atol=1e-4))
    True
    """

    def __init__(self, mesh, *, w_c=5.0, w_s=6.0):
        self.mesh = mesh
        self.w_c = float(w_c)
        self.w_s = float(w_s)
        s = _shape_rows(mesh)
        nv = len(mesh.vertices)
        self._shape_normal = (self.w_s * (s.T @ s)).tocsr()
        self._gauge = GAUGE_WEIGHT * sp.identity(2 * nv, format="csr")
        # The constant part of the normal matrix; its diagonal is full, so
        # the constraints can be added in place with setdiag.
        self._base = (self._shape_normal + self._gauge).tocsr()
        self._rest = np.concatenate([mesh.vertices[:, 0], mesh.vertices[:, 1]])

    def solve(self, vertex_ids, targets, weights, *, extra=None):
        """Warped vertex positions for constraints ``vertex -> target``.

        Parameters
        ----------
        vertex_ids : (C,) int
            Constrained vertices (samples are vertices, so the barycentric
            coordinates of eq. 3 are one-hot).
        targets : (C, 2)
            Where each should go.
        weights : (C,)
            Per-constraint weights (consistency score, or normalised matching
            confidence for low-quality matches).
        extra : tuple (M, b), optional
            A further quadratic term ``x^T M x - 2 b^T x`` over the unknowns
            ``[x_0..x_V-1, y_0..y_V-1]`` (the linearised image term of
            :func:`refine_dense`), added to the normal equations.

        Returns
        -------
        float64 (V, 2)

        Raises
        ------
        RegistrationError
            The solve gave a non-finite result.

        References
        ----------
        .. [1] Arora et al., SketchSoup, 2017, section 3.4, eqs. (2)-(4).
        """
        nv = len(self.mesh.vertices)
        ids = np.asarray(vertex_ids, np.int64)
        t = np.asarray(targets, np.float64).reshape(-1, 2)
        wgt = self.w_c * np.asarray(weights, np.float64)
        diag = np.zeros(2 * nv)
        rhs = GAUGE_WEIGHT * self._rest.copy()
        np.add.at(diag, ids, wgt)
        np.add.at(diag, ids + nv, wgt)
        np.add.at(rhs, ids, wgt * t[:, 0])
        np.add.at(rhs, ids + nv, wgt * t[:, 1])
        a = self._base
        if extra is not None:
            a = a + extra[0]
            rhs = rhs + extra[1]
        a = a.copy() if a is self._base else a
        a.setdiag(a.diagonal() + diag)
        # The system is symmetric: a minimum-degree ordering on A^T + A is ~20 %
        # faster than the default column ordering here.
        x = spsolve(a.tocsc(), rhs, permc_spec="MMD_AT_PLUS_A")
        if not np.isfinite(x).all():
            raise RegistrationError("the mesh warp solve did not converge (non-finite result)")
        return np.stack([x[:nv], x[nv:]], 1)

    def energy(self, warped, vertex_ids=(), targets=(), weights=()):
        """``w_c E_c + w_s E_s`` (eq. 2) of a warped vertex set.

        References
        ----------
        .. [1] Arora et al., SketchSoup, 2017, section 3.4, eqs. (2)-(4).
        """
        x = np.concatenate([warped[:, 0], warped[:, 1]])
        e_s = float(x @ (self._shape_normal @ x))
        ids = np.asarray(vertex_ids, np.int64)
        e_c = 0.0
        if len(ids):
            d = warped[ids] - np.asarray(targets, np.float64)
            e_c = float(self.w_c * (np.asarray(weights) * (d**2).sum(1)).sum())
        return e_c + e_s


class DenseInterpolator:
    """Barycentric coordinates of every canvas pixel in a mesh, computed once.

    ``field(warped)`` then gives the dense displacement ``W(p) - p`` for
    every pixel as a weighted sum of vertex displacements: piecewise linear
    inside each triangle, and smooth across the canvas because the free grid
    vertices follow the shape-preserving energy.

    Parameters
    ----------
    mesh : Mesh

    Attributes
    ----------
    vertex_index : int32 (H * W, 3)
        The vertices of the triangle under each pixel (row-major).
    weights : float32 (H * W, 3)
        The pixel's barycentric coordinates in that triangle.

    References
    ----------
    .. [1] Arora et al., SketchSoup, 2017, sections 3.4 and 4.1 (the dense
       warp W_ij of every pixel).
    """

    def __init__(self, mesh):
        h, w = mesh.shape
        tri = mesh.triangles
        v = mesh.vertices
        # Rasterise triangle ids (fillPoly works in 1/16 px fixed point).
        ids = np.full((h, w), -1, np.int32)
        shift = 4
        pts = np.rint(v[tri] * (1 << shift)).astype(np.int32)
        for k in range(len(tri)):
            cv2.fillPoly(ids, [pts[k]], int(k), lineType=cv2.LINE_8, shift=shift)
        missing = ids < 0
        if missing.any():
            # Pixels on a hull edge that no fill reached take a neighbour's triangle.
            _, lab = cv2.distanceTransformWithLabels(
                missing.astype(np.uint8), cv2.DIST_L2, 3, labelType=cv2.DIST_LABEL_PIXEL
            )
            src_y, src_x = np.nonzero(~missing)
            lut = np.zeros(int(lab.max()) + 1, np.int32)
            lut[lab[src_y, src_x]] = ids[src_y, src_x]
            ids[missing] = lut[lab[missing]]
        flat = ids.ravel()
        ys, xs = np.mgrid[0:h, 0:w]
        p = np.stack([xs.ravel(), ys.ravel()], 1).astype(np.float64)
        a, b, c = v[tri[flat, 0]], v[tri[flat, 1]], v[tri[flat, 2]]
        e1, e2, d = b - a, c - a, p - a
        det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
        beta = (d[:, 0] * e2[:, 1] - d[:, 1] * e2[:, 0]) / det
        gamma = (e1[:, 0] * d[:, 1] - e1[:, 1] * d[:, 0]) / det
        vertex_index = tri[flat].astype(np.int32)
        weights = np.stack([1.0 - beta - gamma, beta, gamma], 1)
        # Rasterisation puts a few pixels on a triangle's edge into its
        # neighbour: for those, take the best of the triangles around the
        # assigned triangle's vertices.
        off = np.flatnonzero((weights < -1e-6).any(1))
        if len(off):
            cand = _one_ring(tri, len(v))[tri[flat[off]]].reshape(len(off), -1)
            valid = cand >= 0
            cand = np.where(valid, cand, 0)
            pa, pb, pc = v[tri[cand, 0]], v[tri[cand, 1]], v[tri[cand, 2]]
            e1, e2, d = pb - pa, pc - pa, p[off][:, None, :] - pa
            det = e1[..., 0] * e2[..., 1] - e1[..., 1] * e2[..., 0]
            cb = (d[..., 0] * e2[..., 1] - d[..., 1] * e2[..., 0]) / det
            cg = (e1[..., 0] * d[..., 1] - e1[..., 1] * d[..., 0]) / det
            ca = 1.0 - cb - cg
            worst = np.where(valid, np.minimum(np.minimum(ca, cb), cg), -np.inf)
            best = worst.argmax(1)
            rows = np.arange(len(off))
            weights[off] = np.stack([ca[rows, best], cb[rows, best], cg[rows, best]], 1)
            vertex_index[off] = tri[cand[rows, best]]
        self.vertex_index = vertex_index
        self.weights = weights.astype(np.float32)
        self.shape = (h, w)
        self.rest = mesh.vertices

    def field(self, warped):
        """float32 (H, W, 2) displacement ``W(p) - p`` for warped vertex positions.

        Examples
        --------
        >>> import numpy as np
        >>> mesh = build_mesh([(2, 2), (12, 3), (7, 12)], (16, 16))
        >>> f = DenseInterpolator(mesh).field(mesh.vertices + (1.5, 0.0))
        >>> f.shape, bool(np.allclose(f, (1.5, 0.0)))
        ((16, 16, 2), True)
        """
        disp = (np.asarray(warped) - self.rest).astype(np.float32)
        out = np.einsum("nk,nkc->nc", self.weights, disp[self.vertex_index])
        return out.reshape(self.shape[0], self.shape[1], 2)


def _one_ring(triangles, n_vertices):
    """(V, L) triangle ids around each vertex, padded with -1."""
    t = np.repeat(np.arange(len(triangles)), 3)
    vtx = triangles.ravel()
    order = np.argsort(vtx, kind="stable")
    vtx, t = vtx[order], t[order]
    counts = np.bincount(vtx, minlength=n_vertices)
    width = int(counts.max())
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    slot = np.arange(len(vtx)) - start[vtx]
    out = np.full((n_vertices, width), -1, np.int64)
    out[vtx, slot] = t
    return out


def compose_fields(first, then):
    """The dense warp ``then o first``: where ``first`` sends p, ``then`` sends on.

    ``out(p) = first(p) + then(p + first(p))``, with ``then`` sampled
    bilinearly (replicated past the border).

    Parameters
    ----------
    first, then : float32 (H, W, 2)
        Forward displacements ``W(p) - p`` (:meth:`DenseInterpolator.field`).

    Returns
    -------
    float32 (H, W, 2)

    References
    ----------
    .. [1] Arora et al., SketchSoup, 2017, figure 10 (a far pair registered
       through an in-between sketch).

    Examples
    --------
    >>> import numpy as np
    >>> a = np.zeros((8, 8, 2), np.float32); a[..., 0] = 1.0
    >>> b = np.zeros((8, 8, 2), np.float32); b[..., 1] = 2.0
    >>> compose_fields(a, b)[3, 3].tolist()
    [1.0, 2.0]
    """
    first = np.asarray(first, np.float32)
    then = np.asarray(then, np.float32)
    h, w = first.shape[:2]
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    mx, my = xs + first[..., 0], ys + first[..., 1]
    moved = cv2.remap(then, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return first + moved
