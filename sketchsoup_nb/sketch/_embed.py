"""The 2D design space of a set of sketches (SketchSoup section 4.3).

The sketches are laid out on a plane by metric multi-dimensional scaling of
the average distance ``d_ij`` that registration moves their samples; a
Delaunay triangulation of that layout turns any point of the plane into
blending weights: the barycentric coordinates of the point in the triangle
under it, zero for every other sketch.

This module is pure geometry on numpy arrays: it knows nothing of images or
of :class:`~sketchsoup_nb.sketch.SketchSpace`, which stores a
:class:`DesignSpace` through :meth:`DesignSpace.to_dict`.

References
----------
.. [1] R. Arora, I. Darolia, V. P. Namboodiri, K. Singh, A. Bousseau,
   "SketchSoup: Exploratory Ideation using Design Sketches", Computer
   Graphics Forum 36(8), 2017, section 4.3.
.. [2] T. F. Cox, M. A. A. Cox, "Multidimensional Scaling", 2nd ed.,
   Chapman & Hall/CRC, 2000 ([CC00] in [1]).
"""

import math
import numbers
from collections.abc import Mapping

import numpy as np
from scipy.spatial import Delaunay
from sklearn.manifold import MDS

from .._validate import check_finite, check_int
from ..errors import FormatError, InputError

__all__ = ["DesignSpace", "design_distances"]

#: An embedding whose extent across its principal axis is below this fraction
#: of its extent along it is treated as a line: on a canvas 1000 pixels wide
#: its hull would be under one pixel thick, too thin to point inside, and its
#: triangles so flat that their barycentric weights jump as the pointer moves.
COLLINEAR_ASPECT = 1e-3

#: Relative tolerance on the symmetry and on the zero diagonal of a distance
#: matrix (relative to its largest entry, or absolute below 1).
SYMMETRY_TOL = 1e-6

# Barycentric coordinates down to -_INSIDE_TOL still count as inside a
# triangle, so points on an edge, up to rounding, use the triangulation.
_INSIDE_TOL = 1e-9

# Rows of query points handled at once: bounds the (rows, triangles)
# temporaries to about half a megabyte each for any grid size.
_CHUNK = 1 << 16

#: Query points farther than 2**FAR_EXPONENT radii of the layout from its
#: centre are first moved along the ray from the centre to that distance
#: (by a power of two, exactly): every product of the projection on the
#: hull then stays below the largest float. Up to there the weights are
#: those of the point given, which is how a point at 1e300 gets them.
FAR_EXPONENT = 1016


def design_distances(displacements):
    """Average spatial distance between every pair of registered sketches.

    Parameters
    ----------
    displacements : mapping
        ``{(i, j): array}`` for every ordered pair ``i != j`` of sketches
        ``0 .. N-1``. The array holds, for every sample ``p`` of sketch ``i``,
        either the length ``|W_ij(p) - p|`` (shape ``(K_ij,)``) or the vector
        ``W_ij(p) - p`` itself (shape ``(K_ij, 2)``), where ``W_ij`` is the
        warp from sketch ``i`` to sketch ``j``.

    Returns
    -------
    distances : ndarray of float64, shape (N, N)
        Symmetric with a zero diagonal,
        ``d_ij = (mean_p |W_ij(p) - p| + mean_q |W_ji(q) - q|) / 2``.

    Raises
    ------
    InputError
        If a key is not a pair of distinct non-negative integers, an ordered
        pair is missing, or an array is empty, negative, NaN or of another
        shape.

    References
    ----------
    .. [1] Arora et al., SketchSoup, 2017, section 4.3 (the equation of d_ij).

    Examples
    --------
    >>> import numpy as np
    >>> d = design_distances({(0, 1): np.array([1.0, 3.0]), (1, 0): np.array([4.0])})
    >>> d.tolist()
    [[0.0, 3.0], [3.0, 0.0]]
    """
    if not isinstance(displacements, Mapping):
        raise InputError(
            "displacements must be a dict {(i, j): array of |W_ij(p) - p|}, "
            f"got {type(displacements).__name__}"
        )
    pairs = {}
    for key, value in displacements.items():
        pairs[_check_pair(key)] = value
    n = 1 + max((max(key) for key in pairs), default=-1)
    if n < 2:
        raise InputError("displacements must cover at least 2 sketches, got none")
    missing = [(i, j) for i in range(n) for j in range(n) if i != j and (i, j) not in pairs]
    if missing:
        shown = ", ".join(str(p) for p in missing[:5])
        more = f" and {len(missing) - 5} more" if len(missing) > 5 else ""
        raise InputError(
            f"displacements covers sketches 0 to {n - 1} but lacks the pair(s) {shown}{more}: "
            "the distance needs the warp both ways between every two sketches"
        )
    means = np.zeros((n, n))
    for (i, j), value in pairs.items():
        means[i, j] = _mean_length(value, f"displacements[({i}, {j})]")
    # The paper averages the two directions, so d_ij is symmetric by construction.
    return (means + means.T) / 2.0


def _check_pair(key):
    if (
        not isinstance(key, tuple)
        or len(key) != 2
        or not all(isinstance(k, numbers.Integral) and not isinstance(k, bool) for k in key)
    ):
        raise InputError(f"displacements keys must be pairs (i, j) of sketch indices, got {key!r}")
    i, j = int(key[0]), int(key[1])
    if i < 0 or j < 0:
        raise InputError(f"displacements key {key!r} has a negative sketch index")
    if i == j:
        raise InputError(
            f"displacements key {key!r} pairs a sketch with itself: give only pairs i != j"
        )
    return i, j


def _mean_length(value, name):
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be a numeric array: {exc}") from None
    if a.ndim == 2 and a.shape[1] == 2:
        check_finite(a, name)
        a = np.hypot(a[:, 0], a[:, 1])
    elif a.ndim != 1:
        raise InputError(
            f"{name} must have shape (K,) of lengths |W_ij(p) - p| or (K, 2) of vectors, "
            f"got {a.shape}"
        )
    if a.size == 0:
        raise InputError(f"{name} is empty: sketch i has no samples to measure the warp on")
    check_finite(a, name)
    if (a < 0).any():
        raise InputError(f"{name} holds negative lengths; |W_ij(p) - p| is never negative")
    return float(a.mean())


def _check_distances(distances):
    try:
        d = np.array(distances, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"distances must be a numeric (N, N) matrix: {exc}") from None
    if d.ndim != 2 or d.shape[0] != d.shape[1]:
        raise InputError(f"distances must be a square (N, N) matrix, got shape {d.shape}")
    if d.shape[0] < 2:
        raise InputError(
            f"distances describes {d.shape[0]} sketch(es): a design space needs at least 2"
        )
    check_finite(d, "distances")
    if (d < 0).any():
        i, j = (int(k) for k in np.argwhere(d < 0)[0])
        raise InputError(f"distances[{i}, {j}] is negative ({d[i, j]:g}); distances are >= 0")
    tol = SYMMETRY_TOL * max(1.0, float(d.max()))
    gap = np.abs(d - d.T)
    if gap.max() > tol:
        i, j = (int(k) for k in np.unravel_index(np.argmax(gap), gap.shape))
        raise InputError(
            f"distances is not symmetric: distances[{i}, {j}] = {d[i, j]:g} but "
            f"distances[{j}, {i}] = {d[j, i]:g}"
        )
    if np.abs(np.diag(d)).max() > tol:
        i = int(np.argmax(np.abs(np.diag(d))))
        raise InputError(f"distances[{i}, {i}] is {d[i, i]:g}; the diagonal must be zero")
    if d.max() == 0.0:
        raise InputError(
            "distances are all zero: the sketches have the same shape, so there is no "
            "space to lay out"
        )
    # Symmetrise exactly: scikit-learn refuses matrices asymmetric by 1e-10.
    d = (d + d.T) / 2.0
    np.fill_diagonal(d, 0.0)
    return d


def _classical_mds(d):
    # Torgerson's classical scaling [CC00, ch. 2]: the best start for SMACOF
    # when the distances are (nearly) Euclidean, exact on a plane or a line.
    # Negative eigenvalues (non-Euclidean distances) give a zero axis rather
    # than the NaN that sklearn's ClassicalMDS warns about.
    n = len(d)
    centring = np.eye(n) - 1.0 / n
    gram = -0.5 * centring @ (d * d) @ centring
    values, vectors = np.linalg.eigh(gram)
    top = np.argsort(values)[::-1][:2]
    return vectors[:, top] * np.sqrt(np.clip(values[top], 0.0, None))


def _smacof(d, seed, n_init):
    """Best of the classical start and ``n_init`` random starts, by Stress-1."""

    def mds(count):
        # Every option explicit: scikit-learn 1.8-1.9 warn about the defaults
        # of init, metric and dissimilarity, which change in 1.10.
        return MDS(
            n_components=2,
            metric_mds=True,
            metric="precomputed",
            init="random",
            n_init=count,
            random_state=seed,
            normalized_stress=True,
        )

    classical = mds(1)
    best = classical.fit_transform(d, init=_classical_mds(d))
    stress = classical.stress_
    if n_init > 0:
        random = mds(n_init)
        points = random.fit_transform(d)
        if random.stress_ < stress:
            best = points
    return np.asarray(best, dtype=np.float64)


def _canonical(points):
    """Centre, rotate onto the principal axes, fix the signs; flag a line."""
    points = points - points.mean(axis=0)
    _, _, axes = np.linalg.svd(points, full_matrices=False)
    points = points @ axes.T
    if points[0, 0] > 0:
        points[:, 0] = -points[:, 0]
    extent = np.ptp(points, axis=0)
    is_1d = bool(extent[1] <= COLLINEAR_ASPECT * extent[0])
    if is_1d:
        # The points are used as a line from now on: put them on it exactly.
        points[:, 1] = 0.0
    else:
        off_axis = np.flatnonzero(np.abs(points[:, 1]) > 1e-9 * extent[0])
        if points[off_axis[0], 1] > 0:
            points[:, 1] = -points[:, 1]
    return points + 0.0, is_1d


def _delaunay(points):
    """Counter-clockwise Delaunay triangles of ``points``, flat ones dropped."""
    tri = np.asarray(Delaunay(points).simplices, dtype=np.int64)
    return _orient(points, tri)


def _orient(points, tri):
    a, b, c = points[tri[:, 0]], points[tri[:, 1]], points[tri[:, 2]]
    area2 = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    scale = float(np.ptp(points, axis=0).max()) ** 2
    # Qhull's triangulation of co-circular or boundary-collinear points can
    # add zero-area triangles; they cover nothing and have no barycentrics.
    keep = np.abs(area2) > 1e-12 * scale
    tri, area2 = tri[keep], area2[keep]
    clockwise = area2 < 0
    tri[clockwise] = tri[clockwise][:, [0, 2, 1]]
    return tri


class DesignSpace:
    """A planar layout of sketches and the blending weights at any point of it.

    The layout is a metric MDS of ``distances`` [2]_, started from classical
    scaling and from ``n_init`` random configurations (the lowest Stress-1
    wins), then put in a canonical orientation so that it is stable: centred
    at the origin, rotated so that its first principal axis is x, and
    reflected so that sketch 0 has ``x <= 0`` and the first sketch off the
    x axis has ``y < 0``. Two sketches, or a layout whose width across its
    principal axis is under :data:`COLLINEAR_ASPECT` of its length, form a
    line (:attr:`is_1d`): the points are put on the x axis and weights
    interpolate between neighbours along it.

    Parameters
    ----------
    distances : array_like, shape (N, N)
        Symmetric (within 1e-6 of its largest entry), non-negative, zero
        diagonal, not all zero; ``N >= 2``. Usually :func:`design_distances`.
    seed : int, optional
        Seed of the random starts; the layout is bit-identical for a seed.
    n_init : int, optional
        Number of random starts besides the classical one (0 for none).

    Attributes
    ----------
    points : ndarray of float64, shape (N, 2)
        The current layout (after :meth:`flip` and :meth:`swap_axes`).
    triangles : ndarray of int64, shape (T, 3)
        Delaunay triangles, counter-clockwise; ``(0, 3)`` for a line.
    is_1d : bool
    distances : ndarray of float64, shape (N, N)
    seed, n_init : int

    Raises
    ------
    InputError
        If ``distances`` is not such a matrix, or ``seed`` or ``n_init`` is
        not a non-negative integer.

    Notes
    -----
    In the plane, a sketch placed on the same point as another (distance 0
    between them) is not a vertex of the triangulation and always gets
    weight 0; the other one stands for both.

    References
    ----------
    .. [1] Arora et al., SketchSoup, 2017, section 4.3.
    .. [2] Cox and Cox, Multidimensional Scaling, 2000.

    Examples
    --------
    >>> space = DesignSpace([[0, 3, 4], [3, 0, 5], [4, 5, 0]])
    >>> space.triangles.shape
    (1, 3)
    >>> w = space.weights_at(space.points[1])
    >>> w.round(9).tolist()
    [0.0, 1.0, 0.0]
    """

    def __init__(self, distances, *, seed=0, n_init=8):
        d = _check_distances(distances)
        seed = check_int(seed, "seed", low=0, high=2**32 - 1)
        n_init = check_int(n_init, "n_init", low=0)
        if len(d) == 2:
            half = d[0, 1] / 2.0
            canonical, is_1d = np.array([[-half, 0.0], [half, 0.0]]), True
        else:
            canonical, is_1d = _canonical(_smacof(d, seed, n_init))
        triangles = np.zeros((0, 3), np.int64) if is_1d else _delaunay(canonical)
        self._setup(d, canonical, triangles, is_1d, np.eye(2), seed, n_init)

    def _setup(self, distances, canonical, triangles, is_1d, axes, seed, n_init):
        self._distances = _frozen(distances)
        self._canonical = canonical
        self._triangles = triangles
        self._is_1d = is_1d
        self._axes = axes
        self.seed = seed
        self.n_init = n_init
        if is_1d:
            self._order = np.argsort(canonical[:, 0], kind="stable")
            self._line = canonical[self._order, 0]
            # Sketches on the same spot make empty intervals: any split of the
            # weight between them is right, a zero inverse gives it all to the
            # left one.
            span = np.diff(self._line)
            self._inv_span = np.divide(1.0, span, out=np.zeros_like(span), where=span > 0)
        else:
            self._prepare_triangles()
        self._update_points()

    def _prepare_triangles(self):
        p = self._canonical
        a, b, c = (p[self._triangles[:, k]] for k in range(3))
        # Barycentrics are affine in the query point: (l0, l1, l2) of every
        # triangle come out of one product [x, y] @ rows + offsets, which
        # keeps a query to a handful of numpy calls (weights_at runs on every
        # mouse move). (l1, l2) are the coordinates of q - a in the basis
        # (b - a, c - a) and l0 = 1 - l1 - l2.
        e1, e2 = b - a, c - a
        det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
        i00, i01 = e2[:, 1] / det, -e2[:, 0] / det
        i10, i11 = -e1[:, 1] / det, e1[:, 0] / det
        c1 = -(i00 * a[:, 0] + i01 * a[:, 1])
        c2 = -(i10 * a[:, 0] + i11 * a[:, 1])
        # Columns are (l0 of every triangle, then l1, then l2).
        self._bary_linear = np.stack(
            [np.concatenate([-(i00 + i10), i00, i10]), np.concatenate([-(i01 + i11), i01, i11])]
        )
        self._bary_offset = np.concatenate([1.0 - c1 - c2, c1, c2])
        # The hull's boundary is made of the edges that only one triangle has.
        edges = np.sort(self._triangles[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
        unique, counts = np.unique(edges, axis=0, return_counts=True)
        self._edges = unique[counts == 1]
        # The projection on the boundary works in the unit frame: centred on
        # the layout's bounding box and scaled by a power of two into
        # [-1, 1], so that the far points it serves stay clear of overflow.
        self._centre = (p.min(axis=0) + p.max(axis=0)) / 2.0
        self._exponent = int(np.frexp(np.abs(p - self._centre).max())[1])
        # The boundary's vertices and, per edge, where its ends are among them.
        ring, ends = np.unique(self._edges, return_inverse=True)
        self._ring = self._to_unit(p[ring])
        self._ends = ends.reshape(-1, 2)
        start, end = self._ring[self._ends[:, 0]], self._ring[self._ends[:, 1]]
        self._edge_dir = end - start
        self._start_dot = (start * self._edge_dir).sum(axis=1)
        self._end_dot = (end * self._edge_dir).sum(axis=1)
        self._edge_norm2 = np.maximum((self._edge_dir**2).sum(axis=1), np.finfo(float).tiny)

    def _to_unit(self, q):
        """``(q - centre) / 2**exponent``, at most ``2**FAR_EXPONENT`` per coordinate.

        Halving first keeps ``q - centre`` finite for any finite ``q``, and
        scaling by powers of two rounds nothing, so the layout and a query
        make the same rounding errors.
        """
        half = q / 2.0 - self._centre / 2.0
        top = np.frexp(np.abs(half).max(axis=-1))[1]
        shift = np.minimum(1 - self._exponent, FAR_EXPONENT - top)
        return np.ldexp(half, shift[..., None])

    def _update_points(self):
        # Flips and swaps are exact in floating point, so the canonical layout
        # and every query mapped back to it are recovered bit for bit.
        self._points = _frozen(self._canonical @ self._axes.T + 0.0)

    @property
    def points(self):
        """float64 (N, 2): the current layout, read-only."""
        return self._points

    @property
    def triangles(self):
        """int64 (T, 3): counter-clockwise Delaunay triangles, (0, 3) for a line."""
        tri = self._triangles
        if np.linalg.det(self._axes) < 0:
            tri = tri[:, [0, 2, 1]]
        return _frozen(tri.copy())

    @property
    def is_1d(self):
        """bool: whether the layout is a line (two sketches, or nearly collinear)."""
        return self._is_1d

    @property
    def distances(self):
        """float64 (N, N): the symmetrised input distances, read-only."""
        return self._distances

    def __len__(self):
        return len(self._canonical)

    def __repr__(self):
        kind = "line" if self._is_1d else f"{len(self._triangles)} triangles"
        return f"DesignSpace({len(self)} sketches, {kind}, stress={self.stress():.3g})"

    def flip(self, axis):
        """Reflect the layout about an axis: ``axis=0`` negates x, ``1`` negates y.

        The triangles stay the same (a reflection keeps a triangulation
        Delaunay), so the weights move with the points: the weights at the
        reflected pointer are the old weights at the pointer.

        Raises
        ------
        InputError
            If ``axis`` is not 0 or 1.

        References
        ----------
        .. [1] Arora et al., SketchSoup, 2017, section 4.3 ("invert the
           embedding about either axis").
        """
        axis = check_int(axis, "axis", low=0, high=1)
        self._axes = self._axes.copy()
        self._axes[axis] = -self._axes[axis]
        self._update_points()

    def swap_axes(self):
        """Exchange x and y in the layout (the weights move with the points).

        References
        ----------
        .. [1] Arora et al., SketchSoup, 2017, section 4.3 ("switch the two
           axes with each other").
        """
        self._axes = self._axes[::-1].copy()
        self._update_points()

    def weights_at(self, xy):
        """Contribution of every sketch at a point of the plane.

        Inside the hull of the layout: the barycentric coordinates of ``xy`` in
        the Delaunay triangle under it. Outside: those of the nearest point
        of the hull's boundary (two sketches on an edge, one at a vertex). On
        a line: linear interpolation between the two neighbouring sketches at
        the projection of ``xy`` on the line, clamped to its ends. So the
        weights are continuous over the whole plane.

        Parameters
        ----------
        xy : array_like, shape (2,)
            A point in the coordinates of :attr:`points`.

        Returns
        -------
        weights : ndarray of float64, shape (N,)
            Non-negative, summing to 1, at most three nonzero.

        Raises
        ------
        InputError
            If ``xy`` is not two finite real numbers. Any finite point is
            fine: far away (up to the largest float) the weights are those
            of the nearest boundary point, computed so that its sketch is
            the right one (see :data:`FAR_EXPONENT`).

        References
        ----------
        .. [1] Arora et al., SketchSoup, 2017, section 4.3.
        """
        q = _real_array(xy, "xy", "a point (x, y) of two numbers")
        if q.shape != (2,):
            raise InputError(f"xy must be a point (x, y) of shape (2,), got shape {q.shape}")
        if not (math.isfinite(q[0]) and math.isfinite(q[1])):
            raise InputError(f"xy must be finite, got {q.tolist()}")
        return self._weights(q[None] @ self._axes)[0]

    def weights_grid(self, xs, ys):
        """Contributions of every sketch at many points, as :meth:`weights_at`.

        Parameters
        ----------
        xs, ys : array_like
            Coordinates of the points, broadcast against each other: equal
            shapes give one point per pair, and ``xs[None, :]`` with
            ``ys[:, None]`` give a whole grid.

        Returns
        -------
        weights : ndarray of float64, shape (M, N)
            One row per point, in the C order of the broadcast shape
            (``weights.reshape(*shape, N)`` recovers the grid).

        Raises
        ------
        InputError
            If ``xs`` or ``ys`` is not numeric and finite, or they do not
            broadcast.

        References
        ----------
        .. [1] Arora et al., SketchSoup, 2017, section 4.3.
        """
        arrays = []
        for value, name in ((xs, "xs"), (ys, "ys")):
            arrays.append(check_finite(_real_array(value, name, "an array of numbers"), name))
        try:
            x, y = np.broadcast_arrays(*arrays)
        except ValueError:
            raise InputError(
                f"xs and ys must broadcast together, got shapes {arrays[0].shape} and "
                f"{arrays[1].shape}"
            ) from None
        return self._weights(np.column_stack([x.ravel(), y.ravel()]) @ self._axes)

    def _weights(self, q):
        """Weights at ``q`` (M, 2), given in the canonical frame."""
        out = np.zeros((len(q), len(self)))
        if self._is_1d:
            self._line_weights(q[:, 0], out)
            return out
        unit = self._to_unit(q)
        # Out of the unit frame's square [-1, 1]**2, which holds the layout,
        # is out of its hull: the nearest boundary point, without
        # barycentrics that could overflow.
        boxed = np.abs(unit).max(axis=1) <= 1.0
        far = np.flatnonzero(~boxed)
        self._boundary_weights(unit[far], far, out)
        near = np.flatnonzero(boxed)
        step = max(1, _CHUNK // len(self._triangles))
        for start in range(0, len(near), step):
            rows = near[start : start + step]
            self._plane_weights(q[rows], unit[rows], rows, out)
        return out

    def _line_weights(self, t, out):
        line = self._line
        t = np.minimum(np.maximum(t, line[0]), line[-1])
        # The interval [line[k], line[k + 1]] holding t, k in 0 .. N-2.
        k = np.searchsorted(line[1:-1], t, side="right")
        alpha = (t - line[k]) * self._inv_span[k]
        rows = np.arange(len(t))
        out[rows, self._order[k]] = 1.0 - alpha
        out[rows, self._order[k + 1]] = alpha

    def _plane_weights(self, q, unit, rows, out):
        """Weights at ``q`` (canonical frame; ``unit`` in the unit frame) into ``out[rows]``."""
        n_tri = len(self._triangles)
        # Elementwise rather than q @ linear, whose kernel (and so its last
        # bit) depends on how many rows come at once.
        linear = self._bary_linear
        bary = q[:, 0:1] * linear[0] + q[:, 1:2] * linear[1] + self._bary_offset
        bary = bary.reshape(len(q), 3, n_tri)
        # The triangle whose smallest barycentric is largest contains q if
        # any does; which of two triangles sharing an edge wins does not
        # matter, both give the same weights on it.
        low = np.minimum(np.minimum(bary[:, 0], bary[:, 1]), bary[:, 2])
        best = low.argmax(axis=1)
        index = np.arange(len(q))
        inside = low[index, best] >= -_INSIDE_TOL
        outside = ~inside
        self._boundary_weights(unit[outside], rows[outside], out)
        r, t = index[inside], best[inside]
        if len(r):
            w = np.maximum(bary[r, :, t], 0.0)
            out[rows[r][:, None], self._triangles[t]] = w / w.sum(axis=1, keepdims=True)

    def _boundary_weights(self, u, rows, out):
        """Weights of the nearest hull boundary point to ``u`` (unit frame) into ``out[rows]``.

        The nearest point of edge ``a + s (b - a)`` has ``s`` the projection
        ``t / |b - a|**2``, ``t = (u - a).(b - a)``, clamped to [0, 1]; its
        squared distance is ``|u - a|**2 - s (2 t - s |b - a|**2)``, counted
        from the end nearer to it (``a`` if ``s <= 1/2``, else ``b`` the same
        way). Far away every ``|u - v|**2`` is ``|u|**2`` to the last bit, so
        the vertices are ranked by ``|v|**2 - 2 u.v`` first, then by their
        difference from the first's winner ``v0``,
        ``|v|**2 - |v0|**2 - 2 u.(v - v0)``, which rounds only by the
        distances between vertices, not by ``|u|``. The result is then the
        exact one for a point within a few units in the last place of
        ``u``: a point straight out from an edge keeps its place along it.
        """
        if not len(u):
            return
        ring, ends, d, n2 = self._ring, self._ends, self._edge_dir, self._edge_norm2
        vx, vy = ring[:, 0], ring[:, 1]
        size = vx * vx + vy * vy
        step = max(1, _CHUNK // len(self._edges))
        for start in range(0, len(u), step):
            # Elementwise, not matrix products: the same bits for a point
            # whether it comes alone or in a grid.
            qx, qy = u[start : start + step, 0:1], u[start : start + step, 1:2]
            r = rows[start : start + step]
            v0 = (size - 2.0 * (qx * vx + qy * vy)).argmin(axis=1)[:, None]
            vertex = size - size[v0] - 2.0 * (qx * (vx - vx[v0]) + qy * (vy - vy[v0]))
            ud = qx * d[:, 0] + qy * d[:, 1]
            t_start, t_end = ud - self._start_dot, self._end_dot - ud
            s = np.clip(t_start / n2, 0.0, 1.0)
            rest = 1.0 - s
            gap = np.where(
                s <= 0.5,
                vertex[:, ends[:, 0]] - s * (2.0 * t_start - s * n2),
                vertex[:, ends[:, 1]] - rest * (2.0 * t_end - rest * n2),
            )
            e = gap.argmin(axis=1)
            s = s[np.arange(len(r)), e]
            out[r, self._edges[e, 0]] = 1.0 - s
            out[r, self._edges[e, 1]] = s

    def stress(self):
        """Kruskal's Stress-1 of the layout against :attr:`distances`.

        ``sqrt(sum (|x_i - x_j| - d_ij)^2 / sum d_ij^2)`` over pairs ``i < j``:
        0 is a perfect fit, 0.05 good, 0.2 poor [2]_ (the normalisation of
        ``sklearn.manifold.MDS(normalized_stress=True)``).

        Returns
        -------
        float

        References
        ----------
        .. [1] Cox and Cox, Multidimensional Scaling, 2000.
        """
        i, j = np.triu_indices(len(self), k=1)
        d = self._distances[i, j]
        fit = np.linalg.norm(self._points[i] - self._points[j], axis=1)
        return float(np.sqrt(((fit - d) ** 2).sum() / (d**2).sum()))

    def to_dict(self):
        """Plain arrays that :meth:`from_dict` turns back into this space.

        Returns
        -------
        dict
            ``points`` float64 (N, 2) and ``triangles`` int64 (T, 3) as the
            attributes; ``distances`` float64 (N, N); ``seed`` and ``n_init``
            int64 scalars; ``is_1d`` bool scalar; ``axes`` int8 (2, 2), the
            signed permutation of the flips and swaps made since the MDS
            (``points = canonical @ axes.T``). Suitable for ``np.savez``.
        """
        return {
            "points": np.array(self._points),
            "triangles": np.array(self.triangles),
            "distances": np.array(self._distances),
            "seed": np.int64(self.seed),
            "n_init": np.int64(self.n_init),
            "is_1d": np.bool_(self._is_1d),
            "axes": self._axes.astype(np.int8),
        }

    @classmethod
    def from_dict(cls, d):
        """Rebuild a :class:`DesignSpace` from :meth:`to_dict`, without rerunning MDS.

        Parameters
        ----------
        d : mapping
            As returned by :meth:`to_dict`, or the same keys read back from an
            ``.npz`` file (0-d arrays are accepted for the scalars).

        Raises
        ------
        FormatError
            If a key is missing or an array has the wrong shape or values.
        """
        keys = ("points", "triangles", "distances", "seed", "n_init", "is_1d", "axes")
        missing = [k for k in keys if k not in d]
        if missing:
            raise FormatError(f"design space data lacks {', '.join(missing)}")
        points = np.array(d["points"], dtype=np.float64)
        distances = np.array(d["distances"], dtype=np.float64)
        triangles = np.array(d["triangles"])
        axes = np.asarray(d["axes"])
        n = len(points)
        if points.shape != (n, 2) or n < 2 or not np.isfinite(points).all():
            raise FormatError(f"design space points must be finite (N, 2), got {points.shape}")
        if distances.shape != (n, n) or not np.isfinite(distances).all():
            raise FormatError(
                f"design space distances must be ({n}, {n}) and finite, got {distances.shape}"
            )
        if (
            triangles.ndim != 2
            or triangles.shape[1] != 3
            or triangles.dtype.kind not in "iu"
            or (triangles.size and (triangles.min() < 0 or triangles.max() >= n))
        ):
            raise FormatError(
                f"design space triangles must be (T, 3) indices below {n}, got "
                f"{triangles.shape} {triangles.dtype}"
            )
        if (
            axes.shape != (2, 2)
            or not np.isin(axes, (-1, 0, 1)).all()
            or not (np.abs(axes).sum(axis=0) == 1).all()
            or not (np.abs(axes).sum(axis=1) == 1).all()
        ):
            raise FormatError(f"design space axes must be a signed permutation, got {axes}")
        axes = axes.astype(np.float64)
        is_1d = bool(d["is_1d"])
        if is_1d != (len(triangles) == 0):
            raise FormatError("design space is_1d must be true exactly when it has no triangles")
        canonical = points @ axes
        triangles = triangles.astype(np.int64)
        if not is_1d:
            triangles = _orient(canonical, triangles)
            if len(triangles) == 0:
                raise FormatError("design space triangles are all flat")
        space = cls.__new__(cls)
        space._setup(
            distances, canonical, triangles, is_1d, axes, int(d["seed"]), int(d["n_init"])
        )
        return space


def _real_array(value, name, what):
    """``value`` as float64, refused unless it holds real numbers (no complex, text, bool)."""
    try:
        raw = np.asarray(value)
        if raw.dtype.kind in "bcmMSUV":
            raise TypeError(f"got {raw.dtype} values")
        if raw.dtype.kind == "O":
            # float(None) is NaN to numpy: name what is there instead.
            for v in raw.ravel():
                if isinstance(v, bool) or not isinstance(v, numbers.Real):
                    raise TypeError(f"got {type(v).__name__} {v!r}")
        return np.asarray(raw, dtype=np.float64)
    except (TypeError, ValueError, OverflowError) as exc:
        raise InputError(f"{name} must be {what}: {exc}") from None


def _frozen(a):
    a = np.asarray(a)
    a.setflags(write=False)
    return a


def line_direction(points):
    """Unit direction of the principal axis of (N, 2) points (for 1D layouts)."""
    p = np.asarray(points, np.float64)
    _, _, vt = np.linalg.svd(p - p.mean(0), full_matrices=False)
    return vt[0]
