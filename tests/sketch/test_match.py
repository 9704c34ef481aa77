"""Initial matches between sketch samples (section 3.2): patches, their cost and
the local Hungarian matching, against plain references and brute force."""

import itertools

import numpy as np
import pytest

import sketchsoup_nb as ss
from sketchsoup_nb.sketch import chi2_cost, match_points, patch_descriptors, shape_contexts
from sketchsoup_nb.sketch._match import PairMatch, patch_cost


def patches_reference(image, points, size, step):
    """Each grid sample read off the image one at a time (white beyond the border)."""
    h, w = image.shape
    half = (size - 1) / 2.0
    offs = (np.arange(size) - half) * step
    sigma = half / 1.5
    g = np.exp(-((offs[None, :] / step) ** 2 + (offs[:, None] / step) ** 2) / (2 * sigma**2))
    g = g / g.sum()
    out = np.empty((len(points), size * size))
    for k, (x, y) in enumerate(points):
        for a, oy in enumerate(offs):
            for b, ox in enumerate(offs):
                ix, iy = int(x + ox), int(y + oy)
                inside = 0 <= ix < w and 0 <= iy < h
                out[k, a * size + b] = (image[iy, ix] if inside else 1.0) * np.sqrt(g[a, b])
    return out


@pytest.mark.parametrize("size", [9, 5])
@pytest.mark.parametrize("shape, step", [((60, 80), 1), ((300, 1000), 2)])
def test_patch_descriptors_sample_a_gaussian_weighted_grid(size, shape, step):
    rng = np.random.default_rng(size)
    image = rng.uniform(0, 1, shape).astype(np.float32)
    h, w = shape
    # Integer positions (grid samples on pixel centres, so exact), some by the border.
    points = np.array([[0, 0], [w - 1, h - 1], [3, h // 2], [w // 2, 2], [w // 3, h // 3]])
    got = patch_descriptors(image, points, size=size)
    assert got.dtype == np.float32 and got.shape == (len(points), size * size)
    np.testing.assert_allclose(got, patches_reference(image, points, size, step), atol=1e-6)


def test_patch_cost_is_the_squared_distance_of_descriptors():
    rng = np.random.default_rng(1)
    image = rng.uniform(0, 1, (50, 50)).astype(np.float32)
    pa = patch_descriptors(image, rng.uniform(5, 45, (6, 2)))
    pb = patch_descriptors(image, rng.uniform(5, 45, (8, 2)))
    got = patch_cost(pa, pb)
    want = ((pa[:, None, :].astype(np.float64) - pb[None, :, :]) ** 2).sum(-1)
    assert got.shape == (6, 8) and (got >= 0).all()
    np.testing.assert_allclose(got, want, atol=1e-5)
    assert np.abs(np.diag(patch_cost(pa, pa))).max() < 1e-5


def test_the_shape_context_functions_are_the_shape_cores():
    assert shape_contexts is ss.shape.shape_contexts
    assert chi2_cost is ss.shape.chi2_cost


def _sample_set(seed, k=30):
    rng = np.random.default_rng(seed)
    image = np.ones((120, 120), np.float32)
    image[rng.integers(0, 120, 600), rng.integers(0, 120, 600)] = 0.0
    points = rng.uniform(10, 110, (k, 2))
    hist, mean_dist = shape_contexts(points)
    return image, points, hist, mean_dist


def test_a_point_set_matches_itself_in_any_order():
    image, points, _, _ = _sample_set(0)
    order = np.random.default_rng(1).permutation(len(points))
    ha, mean_dist = shape_contexts(points)
    hb, _ = shape_contexts(points[order], mean_dist=mean_dist)
    pa = patch_descriptors(image, points)
    pb = patch_descriptors(image, points[order])
    m = match_points(points, ha, pa, points[order], hb, pb, max_dist=200.0)
    assert isinstance(m, PairMatch)
    np.testing.assert_array_equal(order[m.target], np.arange(len(points)))
    assert m.cost.max() < 1e-5


def test_matches_farther_than_max_dist_are_not_made():
    image, points, hist, _ = _sample_set(2)
    patches = patch_descriptors(image, points)
    moved = points + [25.0, 0.0]
    m = match_points(points, hist, patches, moved, hist, patches, max_dist=20.0)
    matched = np.flatnonzero(m.target >= 0)
    assert 0 < len(matched) < len(points)
    assert (np.hypot(*(moved[m.target[matched]] - points[matched]).T) <= 20.0).all()
    assert (m.target != np.arange(len(points))).all()
    assert (m.cost[m.target == -1] == 1.0).all()
    m = match_points(points, hist, patches, points + [15.0, 0.0], hist, patches, max_dist=20.0)
    np.testing.assert_array_equal(m.target, np.arange(len(points)))


def test_rows_and_cols_restrict_the_assignment():
    image, points, hist, _ = _sample_set(3)
    patches = patch_descriptors(image, points)
    rows, cols = np.arange(0, 30, 3), np.arange(0, 30, 2)
    args = (points, hist, patches, points, hist, patches)
    m = match_points(*args, max_dist=200.0, rows=rows, cols=cols)
    others = np.setdiff1d(np.arange(30), rows)
    assert (m.target[others] == -1).all() and (m.cost[others] == 1.0).all()
    assert np.isin(m.target[rows][m.target[rows] >= 0], cols).all()
    both = np.intersect1d(rows, cols)
    np.testing.assert_array_equal(m.target[both], both)
    empty = match_points(*args, max_dist=200.0, rows=[])
    assert (empty.target == -1).all() and (empty.cost == 1.0).all()


def _brute_force_total(cost, outlier_cost):
    m, n = cost.shape
    best = m * outlier_cost
    for k in range(1, min(m, n) + 1):
        for rows in itertools.combinations(range(m), k):
            for cols in itertools.permutations(range(n), k):
                best = min(best, cost[list(rows), list(cols)].sum() + (m - k) * outlier_cost)
    return best


@pytest.mark.parametrize("seed", range(3))
def test_match_points_minimises_the_combined_cost(seed):
    """Section 3.2's cost, assembled by hand, against brute force on five points."""
    rng = np.random.default_rng(seed)
    image = rng.uniform(0, 1, (60, 60)).astype(np.float32)
    pos_a, pos_b = rng.uniform(10, 50, (5, 2)), rng.uniform(10, 50, (5, 2))
    ha, mean_dist = shape_contexts(pos_a)
    hb, _ = shape_contexts(pos_b, mean_dist=mean_dist)
    pa, pb = patch_descriptors(image, pos_a), patch_descriptors(image, pos_b)
    max_dist, w_app, outlier, w_dist = 25.0, 0.1, 0.6, 0.5
    app = patch_cost(pa, pb).astype(np.float64)
    app = np.minimum(app / max(np.percentile(app, 95), 1e-6), 1.0)
    d2 = ((pos_a[:, None] - pos_b[None]) ** 2).sum(-1)
    cost = (1 - w_app) * chi2_cost(ha, hb) + w_app * app + w_dist * d2 / max_dist**2
    cost[d2 > max_dist**2] = np.inf
    m = match_points(
        pos_a,
        ha,
        pa,
        pos_b,
        hb,
        pb,
        max_dist=max_dist,
        appearance_weight=w_app,
        outlier_cost=outlier,
        distance_weight=w_dist,
    )
    matched = np.flatnonzero(m.target >= 0)
    assert len(set(m.target[matched])) == len(matched)
    total = cost[matched, m.target[matched]].sum() + (5 - len(matched)) * outlier
    assert total == pytest.approx(_brute_force_total(cost, outlier), rel=1e-5)
    np.testing.assert_allclose(
        m.cost[matched], cost[matched, m.target[matched]] / outlier, rtol=1e-5
    )
