"""Residual geometric wobble (smooth-sequences paper, section 6.1).

The trajectories of the contour samples along the sequence are low-passed
with the 3-tap 1:2:1 kernel, 10 times; after each pass the M points of every
contour are resampled evenly by arc length and the correspondence between
consecutive contours is recomputed (section 4), since correspondences
between shapes further apart are unreliable. The end images stay fixed, so a
morph still starts and ends on them. Then each image's interior follows its
smoothed contour by a moving-least-squares warp (Schaefer, McPhail and
Warren, "Image deformation using moving least squares", SIGGRAPH 2006).

On short paths with large pose changes the smoothed contour can be far from
the image's own (the paper's figure 9): a warp all the way there bends legs
and pulls tails into spikes. So the warp is bounded (issue 15): each image
moves only so far towards its smoothed contour that the warp's local stretch
(:func:`warp_stretch`) stays at most :data:`MAX_STRETCH` and its mask keeps
an IoU of at least :data:`MIN_IOU` with the mask before
(:func:`bounded_targets`), and among fractions of that move, towards where
the filter's first pass or all its passes take the contour, each image takes
the one that makes the trajectories smoothest (:func:`settle`). Measured on
the Weizmann horses and UCI leaves in ``benchmarks/dewobble.py``: the first
pass, which follows the stage's own correspondences, lowers the energy most
within the bounds. A limit of each displacement by the local thickness of the
shape was tried there too and lowered the energy less, for no gain in IoU or
stretch.
"""

import cv2
import numpy as np

from .._validate import check_choice, check_finite, check_int, check_number
from ..errors import InputError

__all__ = [
    "bounded_targets",
    "candidate_contours",
    "dewobble_contours",
    "lowpass_121",
    "mask_iou",
    "mls_map",
    "mls_warp",
    "resample_closed",
    "settle",
    "warp_mask",
    "warp_stretch",
    "within_bounds",
]

#: Paper: "10 iterations with a 3-tap 1:2:1 kernel".
ITERATIONS = 10

#: Squared pixels added to every MLS distance, so that a point on a control
#: point gets a large, finite weight instead of a division by zero.
EPS = 1e-3

#: Largest local stretch of the de-wobbling warp (issue 15).
MAX_STRETCH = 1.5

#: Smallest IoU of a de-wobbled mask with the mask before (issue 15).
MIN_IOU = 0.95

#: How far each image may go towards its bounded de-wobbled contour: the
#: candidates :func:`settle` chooses among.
FRACTIONS = (0.0, 0.25, 0.5, 0.75, 1.0)

#: Coordinate-descent passes of :func:`settle`.
SWEEPS = 3


def lowpass_121(trajectories, *, iterations=1):
    """Filter point trajectories along the sequence with the 1:2:1 kernel, ends fixed.

    Parameters
    ----------
    trajectories : array-like, (N, M, 2)
        ``trajectories[k, i]``: where trajectory i is on shape k.
    iterations : int
        Passes of the kernel.

    Returns
    -------
    ndarray of float64, (N, M, 2)
        ``q[k] = (p[k - 1] + 2 p[k] + p[k + 1]) / 4`` for inner k, repeated;
        the first and last shape are kept.

    References
    ----------
    .. [1] Smooth image sequences paper, section 6.1.

    Examples
    --------
    >>> import numpy as np
    >>> line = np.linspace(0, 1, 5)[:, None, None] * np.array([3.0, -1.0])
    >>> bool(np.allclose(lowpass_121(line, iterations=10), line))
    True
    """
    p = check_finite(np.asarray(trajectories, np.float64), "trajectories")
    if p.ndim != 3 or p.shape[-1] != 2:
        raise InputError(f"trajectories must be (N, M, 2), got shape {p.shape}")
    iterations = check_int(iterations, "iterations", low=0)
    p = p.copy()
    for _ in range(iterations):
        p[1:-1] = 0.25 * (p[:-2] + 2 * p[1:-1] + p[2:])
    return p


def smoothing_step(contours, forward, backward):
    """One 1:2:1 pass over correspondence-linked contours (inner shapes only).

    ``forward[k][i]`` is the partner on shape k + 1 of point i of shape k and
    ``backward[k][i]`` the partner on shape k of point i of shape k + 1, so
    shape k's neighbours along trajectory i are ``backward[k - 1][i]`` and
    ``forward[k][i]``.
    """
    out = np.array(contours, np.float64, copy=True)
    out[1:-1] = 0.25 * (backward[:-1] + 2 * out[1:-1] + forward[1:])
    return out


def _arc(poly):
    seg = np.linalg.norm(np.roll(poly, -1, axis=0) - poly, axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    return seg, cum


def _locate(poly, fractions):
    """Segment index and position along it of points at arc-length fractions."""
    seg, cum = _arc(poly)
    where = np.mod(fractions, 1.0) * cum[-1]
    j = np.clip(np.searchsorted(cum, where, side="right") - 1, 0, len(poly) - 1)
    u = np.divide(where - cum[j], seg[j], out=np.zeros_like(where), where=seg[j] > 0)
    return j, u


def _point(poly, j, u):
    nxt = np.roll(poly, -1, axis=0)
    return poly[j] + u[:, None] * (nxt[j] - poly[j])


def _fraction(poly, j, u):
    seg, cum = _arc(poly)
    return (cum[j] + u * seg[j]) / cum[-1] if cum[-1] > 0 else np.zeros_like(u)


def resample_closed(poly, m):
    """M points evenly spaced by arc length along a closed polygon, from its first vertex."""
    poly = np.asarray(poly, np.float64)
    j, u = _locate(poly, np.arange(m) / m)
    return _point(poly, j, u)


def dewobble_contours(contours, forward, backward, rematch, *, iterations=ITERATIONS):
    """Low-pass the contour trajectories, resampling and re-matching after each pass.

    Parameters
    ----------
    contours : ndarray, (N, M, 2)
    forward, backward : ndarray, (N - 1, M, 2)
        The correspondence of consecutive contours (see :func:`smoothing_step`).
    rematch : callable
        ``rematch(contours) -> (forward, backward, distances)`` recomputes the
        correspondence of new contours (section 4.1's matching).
    iterations : int
        Passes of the 1:2:1 kernel (paper: 10).

    Returns
    -------
    contours : ndarray, (N, M, 2)
        The smoothed, resampled contours.
    tracked : ndarray, (N, M, 2)
        Where each original contour point went: the MLS targets for the
        original points (the MLS sources).
    forward, backward, distances
        The correspondence of the smoothed contours.

    References
    ----------
    .. [1] Smooth image sequences paper, section 6.1.
    """
    iterations = check_int(iterations, "iterations", low=0)
    c = np.array(contours, np.float64, copy=True)
    n, m = c.shape[:2]
    # Each original point is followed as an arc-length fraction of its contour:
    # a pass moves the polygon's vertices, and the point with them; resampling
    # from the first vertex keeps the fractions.
    fractions = np.stack([_fraction(ck, np.arange(m), np.zeros(m)) for ck in c])
    distances = None
    for _ in range(iterations):
        moved = smoothing_step(c, forward, backward)
        for k in range(1, n - 1):
            j, u = _locate(c[k], fractions[k])
            fractions[k] = _fraction(moved[k], j, u)
            moved[k] = resample_closed(moved[k], m)
        c = moved
        forward, backward, distances = rematch(c)
    tracked = np.stack([_point(ck, *_locate(ck, fk)) for ck, fk in zip(c, fractions, strict=True)])
    tracked[0], tracked[-1] = contours[0], contours[-1]
    return c, tracked, forward, backward, distances


def mls_map(points, source, target, *, kind="similarity", alpha=1.0, eps=EPS, chunk=4096):
    """Moving-least-squares deformation taking ``source`` control points to ``target``.

    For each point v, with weights ``w_i = 1 / (|p_i - v|^2 + eps)^alpha``
    and weighted centroids p*, q*, the best similarity (or rotation) of the
    centred control points gives, in complex numbers,
    ``f(v) = r (v - p*) + q*`` with ``r = sum w conj(p^) q^ / sum w |p^|^2``
    (Schaefer et al., eqs. 5-6 and 7-8); the rigid variant uses ``r / |r|``.

    Parameters
    ----------
    points : array-like, (K, 2)
        Where to evaluate f.
    source, target : array-like, (C, 2)
        Control points p_i and their images q_i.
    kind : {"similarity", "rigid"}
    alpha : float
        Fall-off exponent of the weights (Schaefer et al.: 1).
    eps : float
        Added to every squared distance (no division by zero on a control point).
    chunk : int
        Points evaluated at once (memory is ``chunk * C`` complex numbers).

    Returns
    -------
    ndarray of float64, (K, 2)

    References
    ----------
    .. [1] Schaefer, McPhail and Warren, "Image deformation using moving least
       squares", ACM SIGGRAPH 2006, section 2.2-2.3.
    """
    check_choice(kind, "kind", ("similarity", "rigid"))
    alpha = check_number(alpha, "alpha", low=0.0)
    eps = check_number(eps, "eps", low=0.0)
    v = np.asarray(points, np.float64).reshape(-1, 2)
    p = np.asarray(source, np.float64)
    q = np.asarray(target, np.float64)
    if p.shape != q.shape or p.ndim != 2 or p.shape[1] != 2 or len(p) < 2:
        raise InputError(
            f"source and target must be alike (C, 2), C >= 2; got {p.shape}, {q.shape}"
        )
    zp, zq = p[:, 0] + 1j * p[:, 1], q[:, 0] + 1j * q[:, 1]
    out = np.empty_like(v)
    for s in range(0, len(v), chunk):
        zv = v[s : s + chunk, 0] + 1j * v[s : s + chunk, 1]
        w = 1.0 / (np.abs(zp[None] - zv[:, None]) ** 2 + eps) ** alpha
        ws = w.sum(1, keepdims=True)
        ps = (w * zp).sum(1, keepdims=True) / ws
        qs = (w * zq).sum(1, keepdims=True) / ws
        ph, qh = zp[None] - ps, zq[None] - qs
        mu = (w * np.abs(ph) ** 2).sum(1)
        num = (w * ph.conj() * qh).sum(1)
        r = np.divide(num, mu, out=np.ones_like(num), where=mu > 0)
        if kind == "rigid":
            r = np.divide(r, np.abs(r), out=np.ones_like(r), where=np.abs(r) > 0)
        f = r * (zv - ps[:, 0]) + qs[:, 0]
        out[s : s + chunk] = np.column_stack([f.real, f.imag])
    return out


def _inverse_grid(shape, source, target, kind, grid, eps):
    """The inverse MLS map (output pixel -> input pixel) on a coarse grid of nodes."""
    h, w = shape
    ny, nx = -(-(h - 1) // grid) + 1, -(-(w - 1) // grid) + 1
    gy, gx = np.linspace(0, h - 1, ny), np.linspace(0, w - 1, nx)
    xx, yy = np.meshgrid(gx, gy)
    pts = np.column_stack([xx.ravel(), yy.ravel()])
    back = mls_map(pts, target, source, kind=kind, eps=eps).reshape(ny, nx, 2)
    return gx, gy, back


def mls_warp(image, source, target, *, kind="similarity", grid=8, border_value=0, eps=EPS):
    """Warp an image so that ``source`` points move to ``target`` (inverse MLS mapping).

    The inverse map (output pixel -> input pixel) is the MLS deformation with
    the roles of the control points swapped, evaluated on a coarse grid of
    spacing ``grid`` pixels and interpolated bilinearly to every pixel, so
    memory stays ``O(H W)`` with a small constant and the cost
    ``O(H W C / grid^2)``.

    Parameters
    ----------
    image : ndarray, (H, W) or (H, W, 3)
    source, target : array-like, (C, 2)
    kind : {"similarity", "rigid"}
    grid : int
        Spacing of the coarse grid the map is evaluated on.
    border_value : number or tuple
        Fill for pixels mapped from outside the image.
    eps : float
        See :func:`mls_map`.

    Returns
    -------
    ndarray
        Same shape and dtype as ``image``.

    References
    ----------
    .. [1] Schaefer, McPhail and Warren, SIGGRAPH 2006; smooth image
       sequences paper, section 6.1.
    """
    grid = check_int(grid, "grid", low=1)
    return _remap(
        image, *_inverse_grid(image.shape[:2], source, target, kind, grid, eps), border_value
    )


def _linear(n_out, n_in):
    """(n_out, n_in) linear interpolation weights: sample i at node i (n_in - 1) / (n_out - 1)."""
    at = np.arange(n_out) * ((n_in - 1) / max(n_out - 1, 1))
    lo = np.minimum(np.floor(at).astype(int), max(n_in - 2, 0))
    u = at - lo
    out = np.zeros((n_out, n_in))
    out[np.arange(n_out), lo] = 1.0 - u
    if n_in > 1:
        out[np.arange(n_out), lo + 1] += u
    return out


def _remap(image, gx, gy, back, border_value=0):
    """``image`` through the inverse map ``back`` given on the grid nodes ``gx`` x ``gy``."""
    h, w = image.shape[:2]
    ny, nx = back.shape[:2]
    xx, yy = np.meshgrid(gx, gy)
    shift = back - np.stack([xx, yy], axis=-1)
    # Bilinear from the nodes, the corner nodes on the corner pixels, as two
    # products with the small linear interpolation matrices.
    wy, wx = _linear(h, ny), _linear(w, nx)
    fields = [wy @ shift[..., c] @ wx.T for c in range(2)]
    jx, jy = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    map_x = (jx + fields[0]).astype(np.float32)
    map_y = (jy + fields[1]).astype(np.float32)
    return cv2.remap(
        image,
        map_x,
        map_y,
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=border_value,
    )


def warp_mask(mask, source, target, *, kind="similarity", grid=8):
    """A boolean mask through :func:`mls_warp` (warped as 0/255, kept above 127)."""
    m = np.asarray(mask).astype(np.uint8) * 255
    return mls_warp(m, source, target, kind=kind, grid=grid) > 127


def mask_iou(a, b):
    """Intersection over union of two boolean masks (1.0 when both are empty)."""
    a, b = np.asarray(a, bool), np.asarray(b, bool)
    union = np.logical_or(a, b).sum()
    return float(np.logical_and(a, b).sum() / union) if union else 1.0


def warp_stretch(mask, source, target, *, kind="similarity", grid=8, eps=EPS):
    """Largest local stretch of the MLS warp of :func:`mls_warp` over a shape.

    On every cell of the coarse grid the inverse map is evaluated on (the
    warp is bilinear in between), the Jacobian J of the map is the mean of
    its finite differences along the cell's edges; with singular values
    ``s1 >= s2``, the cell's stretch is ``max(s1, 1 / s2)``: how much the warp
    lengthens or shortens a little segment at worst (1 for a rigid motion,
    infinite for a fold). The measure is the same for the forward and the
    inverse map, whose Jacobians are each other's inverses.

    Parameters
    ----------
    mask : ndarray of bool, (H, W)
        The warped shape: the cells touching one of its pixels count.
    source, target : array-like, (C, 2)
    kind : {"similarity", "rigid"}
    grid : int
    eps : float

    Returns
    -------
    float
        The largest stretch over the cells touching ``mask``; 1.0 for an
        empty mask.

    References
    ----------
    .. [1] Schaefer, McPhail and Warren, SIGGRAPH 2006.

    Examples
    --------
    >>> import numpy as np
    >>> mask = np.zeros((40, 40), bool)
    >>> mask[10:30, 10:30] = True
    >>> square = np.array([[10, 10], [30, 10], [30, 30], [10, 30]], float)
    >>> round(warp_stretch(mask, square, 1.2 * square, grid=4), 6)
    1.2
    """
    grid = check_int(grid, "grid", low=1)
    mask = np.asarray(mask, bool)
    if not mask.any():
        return 1.0
    return _stretch(mask, *_inverse_grid(mask.shape, source, target, kind, grid, eps))


def _stretch(mask, gx, gy, back):
    """:func:`warp_stretch` of the inverse map ``back`` given on the grid nodes."""
    ys, xs = np.nonzero(mask)
    if len(ys) == 0 or len(gx) < 2 or len(gy) < 2:
        return 1.0
    sx, sy = gx[1] - gx[0], gy[1] - gy[0]
    ddx = (back[:-1, 1:] - back[:-1, :-1] + back[1:, 1:] - back[1:, :-1]) / (2 * sx)
    ddy = (back[1:, :-1] - back[:-1, :-1] + back[1:, 1:] - back[:-1, 1:]) / (2 * sy)
    s = np.linalg.svd(np.stack([ddx, ddy], axis=-1), compute_uv=False)
    cell = np.maximum(s[..., 0], 1.0 / np.maximum(s[..., 1], 1e-12))
    cy = np.clip(np.searchsorted(gy, ys, side="right") - 1, 0, len(gy) - 2)
    cx = np.clip(np.searchsorted(gx, xs, side="right") - 1, 0, len(gx) - 2)
    return float(cell[cy, cx].max())


def bounded_targets(
    mask,
    source,
    target,
    *,
    kind="rigid",
    grid=8,
    max_stretch=MAX_STRETCH,
    min_iou=MIN_IOU,
    steps=8,
):
    """How far one image's contour may move towards ``target`` without breaking its shape.

    All the displacements ``target - source`` are scaled by the largest
    factor s in [0, 1] (bisection, ``steps`` halvings) for which the MLS warp
    of ``mask`` keeps :func:`warp_stretch` at most ``max_stretch`` and the
    IoU of the warped mask with ``mask`` at least ``min_iou``
    (:func:`within_bounds`); s = 0 is the identity, which always qualifies.
    A leg bent into the body, or a tail pulled into a spike, stretches the
    warp far beyond 1.5 where it folds or thins (smooth-sequences paper,
    figure 9): the bound keeps such an image close to where it was.

    Parameters
    ----------
    mask : ndarray of bool, (H, W)
        The image's shape before the warp.
    source, target : array-like, (M, 2)
        Its contour and where the trajectory filter would take each point.
    kind, grid
        The MLS warp (see :func:`mls_warp`).
    max_stretch : float
        Largest allowed :func:`warp_stretch` (>= 1).
    min_iou : float
        Smallest allowed IoU of the warped mask with ``mask``.
    steps : int
        Bisection steps when the full displacement breaks a bound.

    Returns
    -------
    targets : ndarray of float64, (M, 2)
        ``source + s (target - source)``.
    scale : float
        The factor s.

    References
    ----------
    .. [1] Smooth image sequences paper, section 6.1 and figure 9;
       Schaefer et al., SIGGRAPH 2006.

    Examples
    --------
    >>> import numpy as np
    >>> mask = np.zeros((60, 60), bool)
    >>> mask[20:40, 20:40] = True
    >>> square = np.array([[20, 20], [40, 20], [40, 40], [20, 40]], float)
    >>> _, s = bounded_targets(mask, square, 2.0 * square - 30, grid=4)
    >>> 0.0 < s < 1.0
    True
    """
    max_stretch = check_number(max_stretch, "max_stretch", low=1.0)
    min_iou = check_number(min_iou, "min_iou", low=0.0, high=1.0)
    steps = check_int(steps, "steps", low=0)
    mask = np.asarray(mask, bool)
    p = np.asarray(source, np.float64)
    d = np.asarray(target, np.float64) - p

    def ok(s):
        return within_bounds(
            mask, p, p + s * d, kind=kind, grid=grid, max_stretch=max_stretch, min_iou=min_iou
        )

    if ok(1.0):
        return p + d, 1.0
    lo, hi = 0.0, 1.0
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return p + lo * d, lo


def within_bounds(mask, source, target, *, kind, grid, max_stretch, min_iou):
    """Whether the MLS warp of ``mask`` from ``source`` to ``target`` keeps both bounds.

    True when the warped mask's IoU with ``mask`` is at least ``min_iou`` and
    :func:`warp_stretch` over the warped mask is at most ``max_stretch``.
    """
    mask = np.asarray(mask, bool)
    inverse = _inverse_grid(mask.shape, source, target, kind, check_int(grid, "grid", low=1), EPS)
    warped = _remap(mask.astype(np.uint8) * 255, *inverse) > 127
    return mask_iou(warped, mask) >= min_iou and _stretch(warped, *inverse) <= max_stretch


def settle(contours, forward, backward, candidates, *, kind="rigid", sweeps=SWEEPS):
    """Choose for every image one candidate contour so that the trajectories are smoothest.

    Image k's warp takes its contour ``contours[k]`` to one of
    ``candidates[k]`` (for de-wobbling: fractions 0 to 1 of the bounded
    displacement, each within the distortion bounds; the first candidate is
    the contour itself). The correspondences are carried through the warps:
    a partner point on image k moves with image k's MLS map, as
    ``Sequence.align`` carries them through its similarities. The choice
    minimises the mean smoothness energy (eq. 5) of all triplets by
    coordinate descent (``sweeps`` passes over the inner images, each image
    taking its best candidate given the others), started from the first
    candidates and from the last; the better of the two is kept. Starting
    from the first candidates, the energy can only fall, so the result is
    never rougher than the input.

    Parameters
    ----------
    contours : ndarray, (N, M, 2)
    forward, backward : ndarray, (N - 1, M, 2)
        As in :func:`smoothing_step`.
    candidates : sequence of ndarray, each (F_k, M, 2)
        Candidate contours of image k, ``candidates[k][0]`` = ``contours[k]``.
    kind : {"similarity", "rigid"}
        The MLS deformation that carries the correspondences.
    sweeps : int

    Returns
    -------
    choice : ndarray of int, (N,)
    contours, forward, backward : ndarray
        The chosen contours and the carried correspondences.

    References
    ----------
    .. [1] Smooth image sequences paper, sections 4.2 (eq. 5) and 6.1.
    """
    sweeps = check_int(sweeps, "sweeps", low=0)
    c = np.asarray(contours, np.float64)
    fwd, bwd = np.asarray(forward, np.float64), np.asarray(backward, np.float64)
    n = len(c)
    if len(candidates) != n:
        raise InputError(f"candidates has {len(candidates)} entries for {n} contours")
    # For image j and candidate f: its contour, its points of pair j (bwd[j],
    # the b of triplet j + 1) and of pair j - 1 (fwd[j - 1], the f of triplet j - 1).
    opts = []
    for j in range(n):
        entry = []
        for q in candidates[j]:
            q = np.asarray(q, np.float64)
            same = np.array_equal(q, c[j])

            def move(points, q=q, same=same, j=j):
                return points.copy() if same else mls_map(points, c[j], q, kind=kind)

            entry.append(
                (q, move(bwd[j]) if j < n - 1 else None, move(fwd[j - 1]) if j > 0 else None)
            )
        opts.append(entry)

    def triplet(k, ch):
        if k < 1 or k > n - 2:
            return 0.0
        b = opts[k - 1][ch[k - 1]][1]
        f = opts[k + 1][ch[k + 1]][2]
        mid = opts[k][ch[k]][0]
        return float(((b - 2 * mid + f) ** 2).sum())

    def total(ch):
        return sum(triplet(k, ch) for k in range(1, n - 1))

    def descend(ch):
        ch = list(ch)
        for _ in range(sweeps):
            for j in range(1, n - 1):
                costs = []
                for f in range(len(opts[j])):
                    ch[j] = f
                    costs.append(sum(triplet(k, ch) for k in (j - 1, j, j + 1)))
                # ties go to the further candidate (closer to the filter's contour)
                ch[j] = int(len(costs) - 1 - np.argmin(costs[::-1]))
        return ch

    low = descend([0] * n)
    high = descend([len(o) - 1 for o in opts])
    ch = high if total(high) < total(low) else low
    out_c = np.stack([opts[j][ch[j]][0] for j in range(n)])
    out_b = np.stack([opts[j][ch[j]][1] for j in range(n - 1)])
    out_f = np.stack([opts[j][ch[j]][2] for j in range(1, n)])
    return np.array(ch), out_c, out_f, out_b


def candidate_contours(
    mask,
    source,
    target,
    *,
    kind="rigid",
    grid=8,
    max_stretch=MAX_STRETCH,
    min_iou=MIN_IOU,
    fractions=FRACTIONS,
):
    """The contours one image may be warped to, each within the distortion bounds.

    For each target, with ``b`` its bounded target (:func:`bounded_targets`),
    the candidates are ``source + f (b - source)`` for f in ``fractions``,
    kept when :func:`within_bounds` holds (f = 0 and f = 1 always do).

    Parameters
    ----------
    mask, source, kind, grid, max_stretch, min_iou
        As in :func:`bounded_targets`.
    target : array-like, (M, 2) or (T, M, 2)
        One or several goals of the contour points.
    fractions : sequence of float
        In [0, 1], increasing, the first 0.

    Returns
    -------
    ndarray of float64, (F, M, 2)
        The first candidate is ``source`` itself.

    References
    ----------
    .. [1] Smooth image sequences paper, section 6.1.
    """
    p = np.asarray(source, np.float64)
    targets = np.asarray(target, np.float64)
    out = [p]
    for t in targets.reshape(-1, *p.shape):
        bounded, _ = bounded_targets(
            mask, p, t, kind=kind, grid=grid, max_stretch=max_stretch, min_iou=min_iou
        )
        d = bounded - p
        for f in fractions[1:]:
            q = p + f * d
            if f == 1.0 or within_bounds(
                mask, p, q, kind=kind, grid=grid, max_stretch=max_stretch, min_iou=min_iou
            ):
                out.append(q)
    return np.stack(out)
