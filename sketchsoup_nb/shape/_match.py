"""Matching two shape contexts: chi-square costs and circular dynamic programming.

Ling and Jacobs (PAMI 2007, section 4) match the contour points of two
shapes in order, around the contour, allowing points to stay unmatched at a
fixed cost, and search over every start point; their code
(``DPMatching_C.cpp``, ``dist_bw_sc_C.c``) is the reference for every
constant here. Section 4.2 of the smooth-sequences paper gives the rule that
hands the unmatched points a correspondence by arc length.
"""

import math
from dataclasses import dataclass

import numpy as np

from .._parallel import Runner
from .._validate import check_int, check_number
from ..errors import InputError
from . import _kernels
from ._descriptors import Descriptor

__all__ = ["Match", "cost_matrix", "distances", "full_correspondence", "match"]

#: Ling's demo: "thre = .6", charged once per skipped point on either contour.
#: (The comment in DPMatching_C.cpp says "average*thre", but the code adds
#: thre itself, and that is what produced the published numbers.)
OCCLUSION = 0.6


@dataclass(frozen=True, eq=False)
class Match:
    """The result of matching two descriptors.

    Attributes
    ----------
    distance : float
        The dynamic programming's total cost: the chi-square costs of the
        matched pairs plus ``occlusion`` for every unmatched point of either
        shape (Ling and Jacobs' shape distance; no bending term).
    pairs : ndarray of int, (K, 2)
        Matched indices (index on a, index on b), in order along a.
    unmatched : tuple of two ndarrays of int
        Indices of a, and of b, that have no partner.
    mirror : bool
        True when b was matched as its mirror image (``match(mirror=True)``
        found the reflection cheaper); ``pairs`` still index b's own contour.
    start : int
        The start point on b of the best alignment (in the mirror's order
        when ``mirror``).
    contour_a, contour_b : ndarray of float64, (M, 2) and (N, 2)
        The two contours the indices refer to.
    """

    distance: float
    pairs: np.ndarray
    unmatched: tuple
    mirror: bool
    start: int
    contour_a: np.ndarray
    contour_b: np.ndarray

    def full_correspondence(self):
        """A partner on b for every point of a; see :func:`full_correspondence`."""
        return full_correspondence(self)


def _check_pair(desc_a, desc_b):
    for name, d in (("desc_a", desc_a), ("desc_b", desc_b)):
        if not isinstance(d, Descriptor):
            raise InputError(
                f"{name} must be a Descriptor from descriptor(), got {type(d).__name__}"
            )
    if desc_a.kind != desc_b.kind or desc_a.histograms.shape[1] != desc_b.histograms.shape[1]:
        raise InputError(
            f"desc_a and desc_b are different descriptors ({desc_a.kind} with "
            f"{desc_a.histograms.shape[1]} bins, {desc_b.kind} with "
            f"{desc_b.histograms.shape[1]} bins); compute both with the same settings"
        )


def cost_matrix(desc_a, desc_b):
    """Chi-square cost between every point of a and every point of b.

    ``C[i, j] = sum_k (h_i(k) - g_j(k))**2 / (h_i(k) + g_j(k))``, without the
    1/2 factor of Belongie et al., as Ling's ``dist_bw_sc_C.c``; values lie
    in [0, 2] because every histogram sums to 1.

    Returns
    -------
    ndarray of float32, (M, N)

    References
    ----------
    .. [1] Belongie, Malik and Puzicha, PAMI 2002, eq. (1); Ling and Jacobs,
       PAMI 2007, section 4.
    """
    _check_pair(desc_a, desc_b)
    return _cost(desc_a.histograms, desc_b.histograms)


#: Costs and DP run in float32: twice the SIMD lanes of float64 (the batch
#: distances are 1.4x faster) and 1e-6 relative precision, far below any
#: difference between shapes. ``match`` and ``distances`` use the same
#: kernels, so they agree bit for bit.
_DTYPE = np.float32


def _cost(ha, hb):
    out = np.empty((ha.shape[0], hb.shape[0]), _DTYPE)
    _kernels.chi2_cost(np.ascontiguousarray(ha, _DTYPE), np.ascontiguousarray(hb.T, _DTYPE), out)
    return out


def _best_alignment(ha, hb, occlusion):
    cost = _cost(ha, hb)
    cost2 = np.concatenate([cost, cost], axis=1)
    n = hb.shape[0]
    totals = np.empty(n, _DTYPE)
    occlusion = _DTYPE(occlusion)
    _kernels.dp_all_starts(cost2, occlusion, np.empty((2, n + 1, n), _DTYPE), totals)
    start = int(np.argmin(totals))
    partner = np.empty(ha.shape[0], np.int64)
    total = _kernels.dp_align(cost2, start, occlusion, partner)
    return float(total), start, partner


def match(desc_a, desc_b, *, mirror=False, occlusion=OCCLUSION):
    """Match two shapes: distance, order-preserving correspondence, unmatched points.

    The points of a are matched in order to the points of b by dynamic
    programming over the chi-square cost matrix; a point may stay unmatched
    at cost ``occlusion``, and every start point on b is tried, so the result
    does not depend on where either contour starts. With ``mirror=True`` the
    mirror image of b is tried too and the cheaper is kept (reflection is
    part of the smooth-sequences paper's search space).

    Parameters
    ----------
    desc_a, desc_b : Descriptor
        From :func:`descriptor`, with the same kind and bins.
    mirror : bool
        Also match a against the reflection of b.
    occlusion : float
        Cost of leaving one point unmatched (Ling's demo: 0.6; a match costs
        between 0 and 2).

    Returns
    -------
    Match

    References
    ----------
    .. [1] Ling and Jacobs, PAMI 2007, section 4 (dynamic programming
       matching); code ``DPMatching_C.cpp`` with ``n_start = 100``.
    .. [2] Smooth image sequences paper, section 4.1.

    Examples
    --------
    >>> import numpy as np
    >>> from sketchsoup_nb.shape import descriptor
    >>> t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    >>> d = descriptor(np.column_stack([20 * np.cos(t), -12 * np.sin(t)]))
    >>> m = match(d, d)
    >>> m.distance, len(m.pairs)
    (0.0, 40)
    """
    _check_pair(desc_a, desc_b)
    occlusion = check_number(occlusion, "occlusion", low=0.0)
    total, start, partner = _best_alignment(desc_a.histograms, desc_b.histograms, occlusion)
    flipped = False
    if mirror:
        alt = _best_alignment(desc_a.histograms, desc_b.reflected, occlusion)
        if alt[0] < total:
            (total, start, partner), flipped = alt, True
    n = len(desc_b)
    matched = np.flatnonzero(partner >= 0)
    partners = partner[matched]
    if flipped:
        partners = n - 1 - partners
    pairs = np.column_stack([matched, partners]).astype(np.int64)
    unmatched_b = np.setdiff1d(np.arange(n), partners)
    return Match(
        distance=total,
        pairs=pairs,
        unmatched=(np.flatnonzero(partner < 0), unmatched_b),
        mirror=flipped,
        start=start,
        contour_a=desc_a.contour,
        contour_b=desc_b.contour,
    )


def _arc_positions(xy):
    seg = np.linalg.norm(np.roll(xy, -1, axis=0) - xy, axis=1)
    return np.concatenate([[0.0], np.cumsum(seg)[:-1]]), float(seg.sum())


def _point_at(xy, s, length, where):
    closed = np.vstack([xy, xy[:1]])
    knots = np.concatenate([s, [length]])
    where = np.mod(where, length)
    return np.column_stack(
        [np.interp(where, knots, closed[:, 0]), np.interp(where, knots, closed[:, 1])]
    )


def full_correspondence(m):
    """A corresponding point on b for every point of a (the arc-length rule).

    Matched points take their partner. An unmatched point p of a lies
    between its nearest matched neighbours along a, at arc lengths
    alpha (back) and beta (forward); it is sent to the point of b between
    their partners whose arc lengths alpha' and beta' satisfy
    alpha' / beta' = alpha / beta (smooth-sequences paper, section 4.2).
    With a single matched pair the arc runs once round b; with none, a is
    mapped onto b by arc length from both start points (a documented
    fallback: the DP only leaves everything unmatched for unrelated shapes).

    Parameters
    ----------
    m : Match

    Returns
    -------
    ndarray of float64, (M, 2)
        For point i of a, its corresponding x, y on b's contour.

    References
    ----------
    .. [1] Smooth image sequences paper, section 4.2, first paragraph.
    """
    if not isinstance(m, Match):
        raise InputError(f"full_correspondence needs a Match from match(), got {type(m).__name__}")
    a, b = m.contour_a, m.contour_b
    pairs = m.pairs
    # Along a, the partners on b advance counter-clockwise, or clockwise when
    # b was matched as its mirror; walk b in that order.
    b_walk = b[::-1] if m.mirror else b
    partner_walk = len(b) - 1 - pairs[:, 1] if m.mirror else pairs[:, 1]
    sa, la = _arc_positions(a)
    sb, lb = _arc_positions(b_walk)
    if len(pairs) == 0:
        return _point_at(b_walk, sb, lb, sa / la * lb)
    i = np.arange(len(a))
    matched_a = pairs[:, 0]
    k = np.searchsorted(matched_a, i, side="right") - 1
    prev = k % len(pairs)
    nxt = np.where(matched_a[prev] == i, prev, (k + 1) % len(pairs))
    alpha = np.mod(sa - sa[matched_a[prev]], la)
    beta = np.mod(sa[matched_a[nxt]] - sa, la)
    b0, b1 = sb[partner_walk[prev]], sb[partner_walk[nxt]]
    span = np.mod(b1 - b0, lb)
    span = np.where((span == 0) & (prev == nxt) & (alpha > 0), lb, span)
    whole = alpha + beta
    frac = np.divide(alpha, whole, out=np.zeros_like(alpha), where=whole > 0)
    return _point_at(b_walk, sb, lb, b0 + frac * span)


def _distance_chunk(hists, reflected, pairs, occlusion, mirror):
    out = np.empty(len(pairs))
    _kernels.batch_distances(hists, reflected, pairs, _DTYPE(occlusion), mirror, out)
    return out


def distances(
    descs,
    pairs=None,
    *,
    n_jobs=-1,
    mirror=False,
    occlusion=OCCLUSION,
    chunk_size=None,
    progress=None,
):
    """Shape distances of many pairs at once, in parallel.

    Equal to ``match(descs[i], descs[j], mirror=mirror).distance`` for every
    pair, without the correspondences. The pairs are cut into chunks of a
    few thousand, each chunk one joblib (loky) task over all the cores; the
    stacked histograms are shared with the workers as a memory map.

    Parameters
    ----------
    descs : sequence of Descriptor
        All of the same kind, number of points and bins.
    pairs : array-like of int, (P, 2), optional
        Indices into ``descs``; by default every pair i < j.
    n_jobs : int
        Worker processes (joblib convention: -1 is every core); 1 runs here.
    mirror, occlusion
        As in :func:`match`.
    chunk_size : int, optional
        Pairs per task; by default about eight tasks per worker, at most
        20,000 pairs each.
    progress : callable, tqdm or True, optional
        Called as ``progress(done, total)`` after each chunk, or
        ``progress.update(n)`` when it has an ``update`` method.

    Returns
    -------
    ndarray of float64, (P,)

    Raises
    ------
    InputError
        Descriptors of different sizes or kinds, or pair indices out of range.
    """
    descs = list(descs)
    if not descs:
        raise InputError("descs is empty: pass at least one Descriptor")
    for k, d in enumerate(descs):
        if not isinstance(d, Descriptor):
            raise InputError(f"descs[{k}] must be a Descriptor, got {type(d).__name__}")
        if d.histograms.shape != descs[0].histograms.shape or d.kind != descs[0].kind:
            raise InputError(
                f"descs[{k}] has {d.kind} histograms of shape {d.histograms.shape} but descs[0] "
                f"has {descs[0].kind} {descs[0].histograms.shape}; batch distances need "
                "descriptors computed with the same M and bins (use match() for mixed ones)"
            )
    n = len(descs)
    if pairs is None:
        pairs = np.column_stack(np.triu_indices(n, 1))
    pairs = np.asarray(pairs)
    if pairs.size == 0:
        return np.empty(0)
    if pairs.ndim != 2 or pairs.shape[1] != 2 or pairs.dtype.kind not in "iu":
        raise InputError(f"pairs must be a (P, 2) integer array, got {pairs.dtype} {pairs.shape}")
    if pairs.min() < 0 or pairs.max() >= n:
        raise InputError(f"pairs holds indices outside 0 .. {n - 1}")
    pairs = np.ascontiguousarray(pairs, dtype=np.int64)
    occlusion = check_number(occlusion, "occlusion", low=0.0)
    hists = np.stack([d.histograms for d in descs]).astype(_DTYPE)
    reflected = np.stack([d.reflected for d in descs]).astype(_DTYPE) if mirror else hists
    total = len(pairs)
    out = np.empty(total)
    with Runner(n_jobs) as runner:
        if chunk_size is None:
            chunk_size = min(20_000, max(200, math.ceil(total / (8 * runner.workers))))
        chunk_size = check_int(chunk_size, "chunk_size", low=1)
        starts = range(0, total, chunk_size)
        tasks = [
            (hists, reflected, pairs[s : s + chunk_size], occlusion, bool(mirror)) for s in starts
        ]
        weights = [len(t[2]) for t in tasks]
        for t, r in runner.run(
            _distance_chunk, tasks, weights=weights, progress=progress, stage="distances"
        ):
            out[starts[t] : starts[t] + len(r)] = r
    return out
