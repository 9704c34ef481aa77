"""Compiled kernels for the hot loops of shape matching (numba, cached to disk).

Every kernel has a plain-numpy twin in ``tests/shape/test_kernels.py`` that
it is checked against on tiny inputs. The kernels take preallocated buffers
so that a batch of pairs runs without allocating per pair.
"""

import numba as nb
import numpy as np

__all__ = [
    "chi2_cost",
    "dp_all_starts",
    "dp_align",
    "batch_distances",
]

#: Ling's ``dist_bw_sc_C.c`` skips a bin when both histograms are (nearly) empty.
_EMPTY_BIN = np.float32(1e-6)
#: A float32 zero: with float32 histograms every operation stays in float32.
_ZERO = np.float32(0.0)


@nb.njit(cache=True, nogil=True, fastmath=True)
def chi2_cost(ha, hbt, out):
    """Chi-square cost of every histogram of a against every histogram of b.

    ``out[i, j] = sum_k (ha[i, k] - hb[j, k])**2 / (ha[i, k] + hb[j, k])``
    over the bins where the sum exceeds 1e-6, without the usual 1/2 factor,
    as Ling's ``dist_bw_sc_C.c``. ``hbt`` is hb transposed, (B, N), so that
    the innermost loop runs over j contiguously and vectorises. A bin empty
    in ha[i] (most are: 99 points over 60 bins) contributes hb[j, k] itself,
    an add instead of a division.
    """
    m, nbins = ha.shape
    n = hbt.shape[1]
    # A private accumulator: LLVM cannot prove that rows of ``out`` do not
    # alias ``hbt``, and would not vectorise the updates in place.
    acc = np.empty(n, out.dtype)
    for i in range(m):
        for j in range(n):
            acc[j] = 0.0
        for k in range(nbins):
            h = ha[i, k]
            if h == 0.0:
                for j in range(n):
                    g = hbt[k, j]
                    acc[j] += g if g > _EMPTY_BIN else _ZERO
            elif h > _EMPTY_BIN:
                for j in range(n):
                    g = hbt[k, j]
                    d = h - g
                    acc[j] += d * d / (h + g)
            else:
                for j in range(n):
                    g = hbt[k, j]
                    t = h + g
                    d = h - g
                    acc[j] += d * d / t if t > _EMPTY_BIN else _ZERO
        for j in range(n):
            out[i, j] = acc[j]


@nb.njit(cache=True, nogil=True, fastmath=True)
def dp_all_starts(cost2, penalty, rows, totals):
    """Order-preserving DP matching cost for every start point on contour b.

    ``cost2`` is the (M, 2N) cost matrix with its columns repeated, so that
    start point s sees columns s .. s+N-1. For each s this is Ling's
    ``DPMatchingFixStartPoint``: D[i, j] = min(D[i-1, j-1] + C[i, j],
    D[i-1, j] + penalty, D[i, j-1] + penalty), with D[-1, j] = (j+1) penalty
    and D[i, -1] = (i+1) penalty, i.e. every skipped point on either contour
    costs ``penalty``. The innermost loop runs over the start points, which
    are independent, so it vectorises; ``rows`` is a (2, N+1, N) buffer
    (previous and current DP row, one column per start) and ``totals`` (N,)
    receives D[M-1, N-1] for each start.
    """
    m = cost2.shape[0]
    n = cost2.shape[1] // 2
    prev = rows[1]
    cur = rows[0]
    for j in range(n + 1):
        pj = prev[j]
        for s in range(n):
            pj[s] = j * penalty
    for i in range(m):
        prev = rows[(i + 1) % 2]
        cur = rows[i % 2]
        c0 = cur[0]
        for s in range(n):
            c0[s] = (i + 1) * penalty
        ci = cost2[i]
        for j in range(n):
            pj = prev[j]
            pj1 = prev[j + 1]
            cj = cur[j]
            cj1 = cur[j + 1]
            cc = ci[j : j + n]
            for s in range(n):
                cj1[s] = min(pj[s] + cc[s], min(pj1[s], cj[s]) + penalty)
    last = cur[n]
    for s in range(n):
        totals[s] = last[s]


@nb.njit(cache=True, nogil=True)
def dp_align(cost2, start, penalty, partner):
    """The optimal alignment for one start point, with its traceback.

    Same recurrence as :func:`dp_all_starts` (so the same total, bit for
    bit); ties prefer a match, then skipping a point of a, as Ling's code.
    ``partner[i]`` receives the index on b matched to point i of a, or -1.
    Returns the total cost.
    """
    m = cost2.shape[0]
    n = cost2.shape[1] // 2
    d = np.empty((m + 1, n + 1), cost2.dtype)
    step = np.empty((m + 1, n + 1), np.int8)
    for j in range(n + 1):
        d[0, j] = j * penalty
        step[0, j] = 2
    for i in range(1, m + 1):
        d[i, 0] = i * penalty
        step[i, 0] = 1
        for j in range(1, n + 1):
            a = d[i - 1, j - 1] + cost2[i - 1, j - 1 + start]
            b = min(d[i - 1, j], d[i, j - 1]) + penalty
            if a <= b:
                d[i, j] = a
                step[i, j] = 0
            else:
                d[i, j] = b
                step[i, j] = 1 if d[i - 1, j] <= d[i, j - 1] else 2
    for i in range(m):
        partner[i] = -1
    i, j = m, n
    while i > 0 and j > 0:
        k = step[i, j]
        if k == 0:
            partner[i - 1] = (j - 1 + start) % n
            i -= 1
            j -= 1
        elif k == 1:
            i -= 1
        else:
            j -= 1
    return d[m, n]


@nb.njit(cache=True, nogil=True)
def _pair_distance(ha, hb, penalty, hbt, cost2, rows, totals):
    n = hb.shape[0]
    for j in range(n):
        for k in range(hb.shape[1]):
            hbt[k, j] = hb[j, k]
    cost = cost2[:, :n]
    chi2_cost(ha, hbt, cost)
    cost2[:, n:] = cost
    dp_all_starts(cost2, penalty, rows, totals)
    return totals.min()


@nb.njit(cache=True, nogil=True)
def batch_distances(hists, reflected, pairs, penalty, mirror, out):
    """DP matching cost of many pairs of equally sized descriptors.

    ``hists`` and ``reflected`` are (n_shapes, M, B); ``pairs`` (P, 2) int;
    ``out`` (P,) receives, per pair, the minimum over start points (and over
    the mirror image of b when ``mirror``) of :func:`dp_all_starts`.
    """
    m, nbins = hists.shape[1], hists.shape[2]
    hbt = np.empty((nbins, m), hists.dtype)
    cost2 = np.empty((m, 2 * m), hists.dtype)
    rows = np.empty((2, m + 1, m), hists.dtype)
    totals = np.empty(m, hists.dtype)
    for p in range(pairs.shape[0]):
        a, b = pairs[p, 0], pairs[p, 1]
        best = _pair_distance(hists[a], hists[b], penalty, hbt, cost2, rows, totals)
        if mirror:
            alt = _pair_distance(hists[a], reflected[b], penalty, hbt, cost2, rows, totals)
            best = min(best, alt)
        out[p] = best


@nb.njit(cache=True, nogil=True)
def segments_inside(xs, ys, i, j, steps, flat, h, w, visible):
    """For each segment (i[k], j[k]) not yet visible: are all its samples in the mask?

    Segment k is sampled at ``t = s / steps[k]`` for s = 1 .. steps[k] - 1,
    each sample rounded to the nearest pixel (half to even, as ``np.round``);
    a sample off the image or on a False pixel of ``flat`` (the mask, row
    major, ``h`` x ``w``) makes the segment invisible, and the walk stops
    there. ``visible`` is updated in place.
    """
    for k in range(len(i)):
        if visible[k]:
            continue
        n = steps[k]
        x0, y0 = xs[i[k]], ys[i[k]]
        dx, dy = xs[j[k]] - x0, ys[j[k]] - y0
        ok = True
        for s in range(1, n):
            t = s / n
            ix = int(np.rint(x0 + t * dx))
            iy = int(np.rint(y0 + t * dy))
            if ix < 0 or ix >= w or iy < 0 or iy >= h or not flat[iy * w + ix]:
                ok = False
                break
        visible[k] = ok
