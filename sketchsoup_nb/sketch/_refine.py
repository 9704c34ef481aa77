"""Sub-pixel refinement of a mesh warp on the strokes themselves.

Samples are a grid cell apart, so sample-to-sample matches (section 3.2) leave
errors of a few pixels along and across the strokes. This step, which goes
beyond the paper, aligns the ink of sketch i, warped by the mesh, with the ink
of sketch j, under the same shape-preserving energy (eq. 4) and the same
high-quality match constraints (eq. 3): Gauss-Newton on
``sum_p rho(J(W(p)) - I(p))^2`` over the ink pixels p of i, coarse to fine
on blurred ink images, with robust (Cauchy) weights so that strokes drawn in
one sketch only do not pull.

References
----------
.. [1] R. Arora, I. Darolia, V. P. Namboodiri, K. Singh, A. Bousseau,
   "SketchSoup: Exploratory Ideation using Design Sketches", Computer
   Graphics Forum 36(8), 2017, section 3.4, eqs. (2)-(4): the energy this
   adds an image term to.
.. [2] S. Baker, I. Matthews, "Lucas-Kanade 20 Years On: A Unifying
   Framework", IJCV 56(3), 2004: Gauss-Newton image alignment.
"""

import heapq
import weakref

import cv2
import numpy as np
import scipy.sparse as sp

#: The image-term patterns of each interpolator, dropped with it.
_PATTERNS = weakref.WeakKeyDictionary()


def ink_pyramid(filtered, sigmas):
    """Blurred ink (1 - intensity) of a filtered sketch at each sigma, with gradients.

    Returns
    -------
    list of (ink, gx, gy), float32 (H, W) each
        Per sigma, coarse to fine as given: the blurred ink divided by its
        99.5th percentile, and its x and y derivatives.

    Examples
    --------
    >>> import numpy as np
    >>> img = np.ones((32, 32), np.float32)
    >>> img[16, 4:28] = 0.0
    >>> [level[0].shape for level in ink_pyramid(img, [4.0, 1.0])]
    [(32, 32), (32, 32)]
    """
    ink = 1.0 - np.asarray(filtered, np.float32)
    levels = []
    for s in sigmas:
        b = cv2.GaussianBlur(ink, (0, 0), float(s))
        # Strokes blur to lower peaks at coarser levels; normalise so that
        # residuals (and the robust scale) mean the same at every level.
        peak = float(np.percentile(b, 99.5))
        b = b / max(peak, 1e-3)
        gx = cv2.Sobel(b, cv2.CV_32F, 1, 0, ksize=3, scale=1 / 8)
        gy = cv2.Sobel(b, cv2.CV_32F, 0, 1, ksize=3, scale=1 / 8)
        levels.append((b, gx, gy))
    return levels


def _sample(img, x, y):
    """Bilinear samples of img at (x, y); maps are folded into rows because
    cv2.remap takes at most 32767 columns."""
    n = len(x)
    cols = 1024
    rows = -(-n // cols)
    mx = np.zeros(rows * cols, np.float32)
    my = np.zeros(rows * cols, np.float32)
    mx[:n], my[:n] = x, y
    out = cv2.remap(
        img,
        mx.reshape(rows, cols),
        my.reshape(rows, cols),
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_REPLICATE,
    )
    return out.ravel()[:n]


class _Pattern:
    """What one image term needs that does not change between Gauss-Newton
    steps: the ink pixels of sketch i at one level, their triangles'
    vertices and barycentric weights, and where each pixel's 3 x 3 vertex
    products land in the sparse normal matrix."""

    def __init__(self, interp, ink_i, support, step):
        flat = _ink_pixels(ink_i, support, step)
        self.ink = ink_i
        self.value = ink_i.ravel()[flat].astype(np.float64)
        self.n = len(flat)
        vi = interp.vertex_index[flat].astype(np.int64)
        wt = interp.weights[flat].astype(np.float64)
        self.vi, self.wt = vi, wt
        nv = len(interp.rest)
        self.nv = nv
        # Products of barycentric weights per pixel, and the slot of each
        # (vertex a, vertex b) pair among the unique pairs.
        self.prod = (wt[:, :, None] * wt[:, None, :]).reshape(len(flat), 9)
        pair = (vi[:, :, None] * nv + vi[:, None, :]).reshape(len(flat), 9)
        # Every diagonal entry is in the pattern (for the damping, in place).
        uniq = np.unique(np.concatenate([pair.ravel(), np.arange(nv) * (nv + 1)]))
        self.slot = np.searchsorted(uniq, pair.ravel())
        self.n_pairs = len(uniq)
        ra, cb = np.divmod(uniq, nv)
        # The (2 nv)^2 matrix as four blocks xx, xy, yx, yy over the same
        # pairs; the CSR layout is computed once and refilled by permutation.
        rows = np.concatenate([ra, ra, ra + nv, ra + nv])
        cols = np.concatenate([cb, cb + nv, cb, cb + nv])
        order = np.lexsort((cols, rows))
        self.order = order
        counts = np.bincount(rows, minlength=2 * nv)
        self.indptr = np.concatenate([[0], np.cumsum(counts)])
        self.indices = cols[order].astype(np.int32)

    def matrix(self, cxx, cxy, cyy):
        """sum over pixels of c * (w_a w_b) in each block, as CSR."""

        def block(c):
            return np.bincount(
                self.slot, weights=(self.prod * c[:, None]).ravel(), minlength=self.n_pairs
            )

        qxy = block(cxy)
        data = np.concatenate([block(cxx), qxy, qxy, block(cyy)])[self.order]
        nv2 = 2 * self.nv
        return sp.csr_matrix((data, self.indices, self.indptr), shape=(nv2, nv2))

    def vector(self, cx, cy):
        """sum over pixels of c * w_a on each vertex, x then y."""
        vi = self.vi.ravel()
        bx = np.bincount(vi, weights=(self.wt * cx[:, None]).ravel(), minlength=self.nv)
        by = np.bincount(vi, weights=(self.wt * cy[:, None]).ravel(), minlength=self.nv)
        return np.concatenate([bx, by])


def _pattern(interp, ink_i, support, step):
    cache = _PATTERNS.setdefault(interp, {})
    key = (id(ink_i), float(support), int(step))
    pat = cache.get(key)
    if pat is None or pat.ink is not ink_i:
        pat = cache[key] = _Pattern(interp, ink_i, support, step)
    return pat


def image_term(
    interp, warped, level_i, level_j, sigma, *, weight=1.0, support=0.05, step=1, damping=0.5
):
    """The linearised image term of one Gauss-Newton step, as (M, b).

    Parameters
    ----------
    interp : DenseInterpolator of sketch i's mesh.
    warped : (V, 2) current warped vertices.
    level_i, level_j : (ink, gx, gy) of sketches i and j at this sigma.
    sigma : float
        The blur of this level; residuals are scaled by it so that every level
        weighs the same against the shape term.
    weight : float
        Weight of the image term.
    support : float
        Pixels of i with blurred ink above this take part.
    step : int
        Use every ``step``-th pixel in each direction (speed).
    damping : float
        Levenberg-Marquardt damping, as a fraction of the mean diagonal.

    Returns
    -------
    M : scipy.sparse.csr_matrix (2V, 2V)
    b : float64 (2V,)
        Over the unknowns ``[x_0..x_V-1, y_0..y_V-1]``, for
        :meth:`MeshWarper.solve` (``extra=(M, b)``).

    Notes
    -----
    With J the Jacobian of the sampled ink of j with respect to the vertex
    coordinates (each pixel's row has the barycentric weights of its
    triangle's three vertices times the ink gradient), M = J^T R J and
    b = J^T R (J x - r) for the robust weights R; both are summed per pixel
    into a sparsity pattern that is computed once per sketch and level.

    References
    ----------
    .. [1] Baker and Matthews, Lucas-Kanade 20 Years On, 2004 (Gauss-Newton
       and Levenberg-Marquardt steps of image alignment).
    """
    ink_j, gx_j, gy_j = level_j
    pat = _pattern(interp, level_i[0], support, step)
    nv = len(warped)
    pos = np.einsum("nk,nkc->nc", pat.wt, warped[pat.vi])
    px, py = pos[:, 0].astype(np.float32), pos[:, 1].astype(np.float32)
    val = _sample(ink_j, px, py).astype(np.float64)
    gx = _sample(gx_j, px, py).astype(np.float64)
    gy = _sample(gy_j, px, py).astype(np.float64)
    r = val - pat.value
    # Cauchy weights on the residual: ink that has no counterpart in j
    # (an erased or extra stroke) stops pulling.
    c = 0.15
    # Normalised per pixel and by the mesh size, so that blurrier levels (more
    # pixels in support) and finer meshes weigh the same against the shape term.
    scale = weight * sigma**2 * nv / max(1, pat.n)
    rw = scale / (1.0 + (r / c) ** 2)
    m = pat.matrix(rw * gx * gx, rw * gx * gy, rw * gy * gy)
    # J x0 per pixel is the gradient dotted with the current position.
    e = rw * (gx * pos[:, 0] + gy * pos[:, 1] - r)
    b = pat.vector(e * gx, e * gy)
    # Levenberg-Marquardt damping toward the current estimate keeps a
    # Gauss-Newton step from overshooting where the linearisation is poor.
    x0 = np.concatenate([warped[:, 0], warped[:, 1]])
    diagonal = m.diagonal()
    mu = damping * float(diagonal.mean())
    m.setdiag(diagonal + mu)
    b = b + mu * x0
    return m, b


def refine_dense(
    warper,
    interp,
    warped,
    levels_i,
    levels_j,
    sigmas,
    constraints,
    *,
    steps=3,
    weight=1.0,
    support=0.05,
    pixel_step=None,
    relax=1.0,
    damping=0.5,
    first_level=0,
):
    """Coarse-to-fine Gauss-Newton refinement of one pair's warp.

    Parameters
    ----------
    warper : MeshWarper of sketch i.
    interp : DenseInterpolator of sketch i.
    warped : (V, 2) start (the match-warp result).
    levels_i, levels_j : outputs of :func:`ink_pyramid` for the same sigmas.
    sigmas : sequence of float, coarse to fine.
    constraints : (ids, targets, weights)
        Point constraints kept during refinement (high-quality and user
        matches).
    steps : int
        Gauss-Newton steps per level.
    weight : float
        Weight of the image term at the coarsest level.
    support, pixel_step
        As ``support`` and ``step`` of :func:`image_term` (``pixel_step``
        default: half the level's sigma).
    relax : float
        The image term weighs ``relax`` times more at the finest level than
        at the coarsest, geometrically in between.
    damping : float
        Levenberg-Marquardt damping (:func:`image_term`).
    first_level : int
        Start at this level (0, the coarsest, by default), with the weight
        the schedule gives it: for a start that is already coarsely aligned
        (by user correspondences), whose blurriest level would only let
        strokes drawn in one sketch pull it away.

    Returns
    -------
    (V, 2) refined warped vertices.

    References
    ----------
    .. [1] Arora et al., SketchSoup, 2017, section 3.4, eqs. (2)-(4) (the
       shape term and the point constraints kept here).
    """
    ids, targets, weights = constraints
    nl = len(sigmas)
    for li, (level_i, level_j, sigma) in enumerate(zip(levels_i, levels_j, sigmas, strict=True)):
        if li < min(first_level, nl - 1):
            continue
        gain = relax ** (li / max(1, nl - 1))
        for _ in range(steps):
            term = image_term(
                interp,
                warped,
                level_i,
                level_j,
                sigma,
                weight=weight * gain,
                support=support,
                step=pixel_step or max(1, int(sigma / 2.0)),
                damping=damping,
            )
            warped = warper.solve(ids, targets, weights, extra=term)
    return warped


def image_energy(interp, warped, level_i, level_j, *, support=0.05, c=0.15):
    """Robust misalignment of the ink of i, warped, against the ink of j.

    The mean Cauchy loss ``log(1 + (r / c)^2)`` of the residuals that the
    Gauss-Newton steps minimise, over the ink pixels of i at one level; used
    to choose between refinements from different starts.

    Returns
    -------
    float
        0 when i has no ink above ``support``.
    """
    ink_i, ink_j = level_i[0], level_j[0]
    flat = np.flatnonzero(ink_i.ravel() > support)
    if len(flat) == 0:
        return 0.0
    vi = interp.vertex_index[flat]
    pos = (interp.weights[flat].astype(np.float64)[:, :, None] * warped[vi]).sum(1)
    val = _sample(ink_j, pos[:, 0].astype(np.float32), pos[:, 1].astype(np.float32))
    r = val - ink_i.ravel()[flat]
    return float(np.mean(np.log1p((r / c) ** 2)))


def _ink_pixels(ink, support, step):
    """Flat indices of the pixels with ink over ``support``, every ``step``-th row and column."""
    mask = ink > support
    if step > 1:
        sub = np.zeros_like(mask)
        sub[::step, ::step] = True
        mask &= sub
    return np.flatnonzero(mask)


def chain_energy(fields, level_first, level_last, *, support=0.05, c=0.15, step=1):
    """:func:`image_energy` of a chain of dense warps, composed at the ink of the first sketch.

    The ink pixels p of the first sketch are carried through each warp in
    turn (``x <- x + field(x)``, sampled bilinearly), then the ink of the
    last sketch is read where they land: the robust misalignment of the
    composed warp, without building its dense field.

    Parameters
    ----------
    fields : sequence of float32 (H, W, 2)
        Forward displacements ``W(p) - p`` of each step, first to last
        (one field: the direct warp).
    level_first, level_last : (ink, gx, gy)
        :func:`ink_pyramid` levels of the first and the last sketch.
    support, c : float
        As for :func:`image_energy`.
    step : int
        Use every ``step``-th pixel in each direction (speed, on blurred ink).

    Returns
    -------
    float
        The mean Cauchy loss ``log(1 + (r / c)^2)``; 0 when the first sketch
        has no ink above ``support``.

    References
    ----------
    .. [1] Arora et al., SketchSoup, 2017, section 3.4 and figure 10 (far
       pairs registered through in-between sketches).

    Examples
    --------
    >>> import numpy as np
    >>> img = np.ones((32, 32), np.float32)
    >>> img[16, 4:28] = 0.0
    >>> level = ink_pyramid(img, [1.0])[0]
    >>> still = np.zeros((32, 32, 2), np.float32)
    >>> chain_energy([still, still], level, level)
    0.0
    """
    ink_i, ink_j = level_first[0], level_last[0]
    flat = _ink_pixels(ink_i, support, step)
    if len(flat) == 0:
        return 0.0
    w = ink_i.shape[1]
    x = (flat % w).astype(np.float32)
    y = (flat // w).astype(np.float32)
    for f in fields:
        fx = _sample(np.ascontiguousarray(f[..., 0]), x, y)
        fy = _sample(np.ascontiguousarray(f[..., 1]), x, y)
        x, y = x + fx, y + fy
    r = _sample(ink_j, x, y) - ink_i.ravel()[flat]
    return float(np.mean(np.log1p((r / c) ** 2)))


#: The optical flows :func:`flow_field` computes (``RegistrationParams.flow_start``).
FLOWS = ("none", "dis", "deepflow")


def flow_field(filtered_i, filtered_j, method):
    """Dense optical flow from one filtered sketch to another, as a warp start.

    Parameters
    ----------
    filtered_i, filtered_j : float (H, W) in [0, 1]
        The filtered sketches (dark ink on white).
    method : {"dis", "deepflow"}
        OpenCV's DIS flow (medium preset) or DeepFlow (opencv-contrib).

    Returns
    -------
    float32 (H, W, 2)
        Forward displacement of every pixel of i into j.

    References
    ----------
    .. [1] T. Kroeger, R. Timofte, D. Dai, L. Van Gool, "Fast Optical Flow
       using Dense Inverse Search", ECCV 2016.
    .. [2] P. Weinzaepfel, J. Revaud, Z. Harchaoui, C. Schmid, "DeepFlow:
       Large displacement optical flow with deep matching", ICCV 2013.

    Examples
    --------
    >>> import numpy as np
    >>> img = np.ones((64, 64), np.float32)
    >>> img[20:44, 30] = 0.0
    >>> flow_field(img, img, "dis").shape
    (64, 64, 2)
    """
    a = np.clip(np.asarray(filtered_i, np.float32) * 255.0, 0, 255).astype(np.uint8)
    b = np.clip(np.asarray(filtered_j, np.float32) * 255.0, 0, 255).astype(np.uint8)
    if method == "dis":
        flow = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM).calc(a, b, None)
    elif method == "deepflow":
        flow = cv2.optflow.createOptFlow_DeepFlow().calc(a, b, None)
    else:
        raise ValueError(f"unknown flow {method!r}; the flows are {', '.join(FLOWS[1:])}")
    return np.asarray(flow, np.float32)


def sample_field(field, points):
    """A dense displacement field sampled bilinearly at points (x, y), float64 (K, 2)."""
    p = np.asarray(points, np.float64)
    x, y = p[:, 0].astype(np.float32), p[:, 1].astype(np.float32)
    fx = _sample(np.ascontiguousarray(field[..., 0]), x, y)
    fy = _sample(np.ascontiguousarray(field[..., 1]), x, y)
    return np.stack([fx, fy], 1).astype(np.float64)


def chain_candidates(n, i, j, edges):
    """The chains from sketch i to sketch j worth comparing with the direct warp.

    Every chain through one other sketch, and the path of least summed
    direct energy (Dijkstra's algorithm).

    Parameters
    ----------
    n : int
        Number of sketches.
    i, j : int
    edges : dict
        ``{(a, b): energy}`` of the direct warp of every ordered pair.

    Returns
    -------
    list of tuple
        Paths ``(i, ..., j)`` of three or more sketches, sorted.

    References
    ----------
    .. [1] Arora et al., SketchSoup, 2017, figure 10.

    Examples
    --------
    >>> e = {(a, b): abs(a - b) ** 2 for a in range(4) for b in range(4) if a != b}
    >>> chain_candidates(4, 0, 3, e)
    [(0, 1, 2, 3), (0, 1, 3), (0, 2, 3)]
    """
    out = {(i, k, j) for k in range(n) if k not in (i, j)}
    dist, prev, heap, done = {i: 0.0}, {}, [(0.0, i)], set()
    while heap:
        d, a = heapq.heappop(heap)
        if a in done:
            continue
        done.add(a)
        if a == j:
            break
        for b in range(n):
            if b != a and b not in done and d + edges[(a, b)] < dist.get(b, np.inf):
                dist[b] = d + edges[(a, b)]
                prev[b] = a
                heapq.heappush(heap, (dist[b], b))
    path = [j]
    while path[-1] != i:
        path.append(prev[path[-1]])
    out.add(tuple(reversed(path)))
    out.discard((i, j))
    return sorted(out)
