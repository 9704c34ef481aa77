"""Initial matches between the samples of two sketches (SketchSoup section 3.2).

Shape context [BMP02] of each sample among all samples of its sketch (log-
polar histograms, distances normalised by the mean pairwise distance), a
Gaussian-weighted 9 x 9 patch appearance cost, combined linearly, then a
bipartite (Hungarian) assignment that keeps only spatially local matches.
The shape contexts, their chi-square cost and the assignment are the shape
core's (:mod:`sketchsoup_nb.shape`); the patches and the combination are
SketchSoup's.
"""

from dataclasses import dataclass

import cv2
import numpy as np

from ..shape import chi2_cost, hungarian_match, shape_contexts
from ._preprocess import scale_of

# shape_contexts and chi2_cost live in the shape core; named here too because
# registration (and ``sketchsoup_nb.sketch``) take them with the rest of 3.2.
__all__ = [
    "PairMatch",
    "chi2_cost",
    "match_points",
    "patch_cost",
    "patch_descriptors",
    "shape_contexts",
]


def patch_descriptors(image, points, *, size=9, sigma=None):
    """Gaussian-weighted patches around points (section 3.2), flattened.

    The patch side is ``size`` pixels at 500 px, scaled to the image; each
    patch is sampled on a ``size x size`` grid so descriptors of sketches of
    one canvas are comparable. Returns float32 (K, size*size) already
    multiplied by the square root of the Gaussian weights, so that the
    squared Euclidean distance of two rows is the weighted SSD.
    """
    half = (size - 1) / 2.0
    step = max(1.0, scale_of(image.shape))
    offs = (np.arange(size) - half) * step
    ox, oy = np.meshgrid(offs, offs)
    sigma = sigma or half / 1.5
    g = np.exp(-(((ox / step) ** 2 + (oy / step) ** 2) / (2 * sigma**2)))
    g = (g / g.sum()).astype(np.float32)
    p = np.asarray(points, np.float32)
    mx = (p[:, 0, None] + ox.ravel()[None, :]).astype(np.float32)
    my = (p[:, 1, None] + oy.ravel()[None, :]).astype(np.float32)
    vals = cv2.remap(
        np.ascontiguousarray(image, np.float32),
        mx,
        my,
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=1.0,
    )
    return vals * np.sqrt(g.ravel())[None, :]


def patch_cost(pa, pb):
    """Weighted SSD between every pair of patch descriptors, (Ka, Kb)."""
    aa = (pa * pa).sum(1)[:, None]
    bb = (pb * pb).sum(1)[None, :]
    return np.maximum(aa + bb - 2.0 * pa @ pb.T, 0.0)


@dataclass
class PairMatch:
    """Matches from the samples of sketch i to those of sketch j.

    ``target[p]`` is the index of the sample of j matched to sample p of i,
    or -1; ``cost[p]`` its combined matching cost normalised to [0, 1]
    (0 = best).
    """

    target: np.ndarray
    cost: np.ndarray


def match_points(
    pos_a,
    hist_a,
    patch_a,
    pos_b,
    hist_b,
    patch_b,
    *,
    max_dist,
    appearance_weight=0.1,
    outlier_cost=0.6,
    distance_weight=0.0,
    rows=None,
    cols=None,
):
    """Hungarian matching of two sample sets, kept spatially local.

    Parameters
    ----------
    pos_a, pos_b : (Ka, 2), (Kb, 2)
        Current positions (for a warped sketch, the warped positions).
    hist_a, hist_b : shape contexts; patch_a, patch_b : patch descriptors.
    max_dist : float
        Matches farther than this are not allowed (paper: ceil(min(h, w)/10)).
    appearance_weight : float
        Weight of the patch cost in the linear combination (Belongie et al.
        weight appearance by 0.1).
    outlier_cost : float
        Cost of leaving a point unmatched (a dummy assignment); matches
        costlier than this are dropped.
    distance_weight : float
        Weight of ``(|p - q| / max_dist)^2`` in the cost: among candidates
        that shape context cannot tell apart (points sliding along one smooth
        stroke), the nearest wins. 0 is the paper's cost.
    rows, cols : index arrays, optional
        Restrict the assignment to these points of a and b (re-matching the
        low-quality points only); others get -1.

    Returns
    -------
    PairMatch over all points of a.
    """
    ka = len(pos_a)
    rows = np.arange(ka) if rows is None else np.asarray(rows)
    cols = np.arange(len(pos_b)) if cols is None else np.asarray(cols)
    target = np.full(ka, -1, np.int64)
    cost_out = np.ones(ka, np.float32)
    if len(rows) == 0 or len(cols) == 0:
        return PairMatch(target, cost_out)
    c_sc = chi2_cost(hist_a[rows], hist_b[cols])
    c_app = patch_cost(patch_a[rows], patch_b[cols])
    c_app = c_app / max(float(np.percentile(c_app, 95)), 1e-6)
    cost = (1.0 - appearance_weight) * c_sc + appearance_weight * np.minimum(c_app, 1.0)
    d = pos_a[rows][:, None, :] - pos_b[cols][None, :, :]
    d2 = d[..., 0] ** 2 + d[..., 1] ** 2
    far = d2 > max_dist**2
    if distance_weight:
        cost = cost + distance_weight * (d2 / max_dist**2)
    big = 1e6
    cost = np.where(far, big, cost)
    r, c = hungarian_match(cost, outlier_cost=outlier_cost)
    target[rows[r]] = cols[c]
    cost_out[rows[r]] = np.clip(cost[r, c] / outlier_cost, 0.0, 1.0)
    return PairMatch(target, cost_out)
