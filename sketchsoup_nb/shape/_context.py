"""Shape contexts of point sets, their chi-square costs, and Hungarian matching.

Belongie, Malik and Puzicha, "Shape matching and object recognition using
shape contexts", PAMI 24(4), 2002: the shape context of a point is the
log-polar histogram of the positions of all other points relative to it
(section 3.1), two shape contexts are compared by the chi-square statistic
(eq. 1), and two point sets are matched by a bipartite assignment of least
total cost in which dummy points let outliers stay unmatched (section 3.3).
Unlike :func:`descriptor`, the points need not lie on one closed contour
(SketchSoup matches the stroke samples of a sketch this way, section 3.2).
"""

import numpy as np
from scipy.optimize import linear_sum_assignment

from ._descriptors import N_DIST, N_THETA
from ._kernels import chi2_cost as _chi2_kernel

__all__ = ["R_INNER", "R_OUTER", "chi2_cost", "hungarian_match", "shape_contexts"]

#: Belongie et al.'s radial range of the distance bins, in mean distances.
R_INNER, R_OUTER = 0.125, 2.0


def shape_contexts(points, *, n_r=N_DIST, n_theta=N_THETA, mean_dist=None):
    """Log-polar shape context histograms of a point set (Belongie et al. 2002).

    Each point's histogram counts the other points by distance, in ``n_r``
    bins spaced evenly in log distance from ``R_INNER`` to ``R_OUTER`` mean
    distances (points nearer or farther are not counted), and by absolute
    direction, in ``n_theta`` bins from 0 (bin ``r * n_theta + t``).

    Parameters
    ----------
    points : (K, 2) array
        x, y positions.
    n_r, n_theta : int
        Number of distance and angle bins.
    mean_dist : float, optional
        Distance normalisation; default the mean over all point pairs
        (scale invariance, section 3.2).

    Returns
    -------
    hist : float32 (K, n_r * n_theta)
        Each row sums to 1 (or 0 for a point with no neighbours in range).
    mean_dist : float

    References
    ----------
    .. [1] Belongie, Malik and Puzicha, PAMI 2002, section 3.1.

    Examples
    --------
    >>> import numpy as np
    >>> square = np.array([[0, 0], [1, 0], [1, 1], [0, 1]])
    >>> hist, mean_dist = shape_contexts(square)
    >>> hist.shape, round(mean_dist, 4), hist.sum(axis=1).tolist()
    ((4, 60), 1.1381, [1.0, 1.0, 1.0, 1.0])
    """
    p = np.asarray(points, np.float64)
    k = len(p)
    d = p[None, :, :] - p[:, None, :]
    r = np.hypot(d[..., 0], d[..., 1])
    if mean_dist is None:
        mean_dist = float(r.sum() / max(1, k * (k - 1)))
    mean_dist = max(mean_dist, 1e-9)
    rn = r / mean_dist
    edges = np.logspace(np.log10(R_INNER), np.log10(R_OUTER), n_r + 1)
    r_bin = np.searchsorted(edges, rn, side="right") - 1
    theta = np.mod(np.arctan2(d[..., 1], d[..., 0]), 2 * np.pi)
    t_bin = np.minimum((theta / (2 * np.pi) * n_theta).astype(np.int64), n_theta - 1)
    ok = (r_bin >= 0) & (r_bin < n_r) & ~np.eye(k, dtype=bool)
    rows = np.broadcast_to(np.arange(k)[:, None], (k, k))[ok]
    flat = rows * (n_r * n_theta) + r_bin[ok] * n_theta + t_bin[ok]
    hist = np.bincount(flat, minlength=k * n_r * n_theta).reshape(k, n_r * n_theta)
    hist = hist.astype(np.float32)
    total = hist.sum(axis=1, keepdims=True)
    np.divide(hist, total, out=hist, where=total > 0)
    return hist, mean_dist


def chi2_cost(ha, hb):
    """Chi-square cost between every pair of histograms, 0.5 sum (a-b)^2/(a+b).

    Bins empty in both histograms (sum at most 1e-6) are skipped. The
    compiled kernel behind :func:`cost_matrix` does the work, in float64;
    unlike :func:`cost_matrix` the result keeps Belongie et al.'s factor 1/2,
    so it lies in [0, 1] for histograms that sum to 1.

    Parameters
    ----------
    ha, hb : array-like, (Ka, B) and (Kb, B)
        One histogram per row.

    Returns
    -------
    ndarray of float32, (Ka, Kb)

    References
    ----------
    .. [1] Belongie, Malik and Puzicha, PAMI 2002, eq. (1).

    Examples
    --------
    >>> chi2_cost([[1.0, 0.0], [0.0, 1.0]], [[0.0, 1.0]]).tolist()
    [[1.0], [0.0]]
    """
    ha = np.ascontiguousarray(ha, np.float64)
    hbt = np.ascontiguousarray(np.asarray(hb, np.float64).T)
    out = np.empty((len(ha), hbt.shape[1]))
    _chi2_kernel(ha, hbt, out)
    return (0.5 * out).astype(np.float32)


def hungarian_match(cost, *, outlier_cost):
    """Least-cost one-to-one matching in which any row may stay unmatched.

    Every row gets a dummy partner of its own at ``outlier_cost`` (the
    dummy nodes of Belongie et al.), the Hungarian algorithm
    (``scipy.optimize.linear_sum_assignment``) solves the padded problem,
    and the pairs costlier than ``outlier_cost`` are dropped, so the pairs
    returned minimise their total cost plus ``outlier_cost`` per unmatched
    row.

    Parameters
    ----------
    cost : ndarray, (Ka, Kb)
        Cost of matching row i to column j; a pair can be forbidden by a
        cost far above ``outlier_cost``.
    outlier_cost : float
        Cost of leaving a row unmatched.

    Returns
    -------
    rows, cols : ndarray of int, (K,)
        The matched pairs ``(rows[k], cols[k])``, each cheaper than
        ``outlier_cost``, rows increasing.

    References
    ----------
    .. [1] Belongie, Malik and Puzicha, PAMI 2002, section 3.3.

    Examples
    --------
    >>> import numpy as np
    >>> cost = np.array([[0.1, 0.9], [0.2, 0.3], [0.9, 0.8]])
    >>> rows, cols = hungarian_match(cost, outlier_cost=0.5)
    >>> rows.tolist(), cols.tolist()
    ([0, 1], [0, 1])
    """
    n = len(cost)
    full = np.concatenate([cost, np.full((n, n), outlier_cost, cost.dtype)], 1)
    r, c = linear_sum_assignment(full)
    real = c < cost.shape[1]
    r, c = r[real], c[real]
    keep = cost[r, c] < outlier_cost
    return r[keep], c[keep]
