"""Point-set shape contexts, chi-square costs and Hungarian matching against
plain references: a per-point loop, the chi-square formula in numpy, and
brute force over every partial one-to-one matching of tiny inputs."""

import itertools
import math

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from sketchsoup_nb import shape
from sketchsoup_nb.shape import (
    N_DIST,
    N_THETA,
    chi2_cost,
    descriptor,
    hungarian_match,
    shape_contexts,
)
from sketchsoup_nb.shape._context import R_INNER, R_OUTER


def shape_contexts_reference(points, n_r, n_theta, mean_dist):
    """One point pair at a time: log-polar bin of q - p, counts normalised."""
    k = len(points)
    edges = [
        math.exp(math.log(R_INNER) + s * (math.log(R_OUTER) - math.log(R_INNER)) / n_r)
        for s in range(n_r + 1)
    ]
    hist = np.zeros((k, n_r * n_theta))
    for i, p in enumerate(points):
        for j, q in enumerate(points):
            if i == j:
                continue
            dx, dy = q[0] - p[0], q[1] - p[1]
            r = math.hypot(dx, dy) / mean_dist
            if not edges[0] <= r < edges[-1]:
                continue
            r_bin = max(s for s in range(n_r) if edges[s] <= r)
            t_bin = min(
                int(math.atan2(dy, dx) % (2 * math.pi) / (2 * math.pi) * n_theta), n_theta - 1
            )
            hist[i, r_bin * n_theta + t_bin] += 1
    total = hist.sum(axis=1, keepdims=True)
    return np.divide(hist, total, out=np.zeros_like(hist), where=total > 0)


def chi2_reference(ha, hb):
    """0.5 sum_k (a_k - b_k)^2 / (a_k + b_k) over the bins that are not both empty."""
    s = ha[:, None, :] + hb[None, :, :]
    d = (ha[:, None, :] - hb[None, :, :]) ** 2
    return 0.5 * np.where(s > 1e-6, d / np.where(s > 1e-6, s, 1.0), 0.0).sum(axis=2)


def brute_force_total(cost, outlier_cost):
    """Least total over every partial one-to-one matching, each unmatched row at outlier_cost."""
    m, n = cost.shape
    best = m * outlier_cost
    for k in range(1, min(m, n) + 1):
        for rows in itertools.combinations(range(m), k):
            for cols in itertools.permutations(range(n), k):
                total = cost[list(rows), list(cols)].sum() + (m - k) * outlier_cost
                best = min(best, total)
    return best


def test_the_bins_are_one_definition():
    hist, _ = shape_contexts(np.random.default_rng(0).uniform(0, 1, (10, 2)))
    t = np.linspace(0, 2 * np.pi, 20, endpoint=False)
    d = descriptor(np.column_stack([20 * np.cos(t), -10 * np.sin(t)]))
    assert hist.shape[1] == d.histograms.shape[1] == N_DIST * N_THETA
    assert (d.n_dist, d.n_theta, d.log_base) == (N_DIST, N_THETA, shape.LOG_BASE)


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("n_r, n_theta", [(N_DIST, N_THETA), (3, 8)])
def test_shape_contexts_against_a_per_pair_loop(seed, n_r, n_theta):
    rng = np.random.default_rng(seed)
    points = rng.uniform(0, 50, (12, 2))
    hist, mean_dist = shape_contexts(points, n_r=n_r, n_theta=n_theta)
    pairs = [math.dist(p, q) for p, q in itertools.permutations(points, 2)]
    assert mean_dist == pytest.approx(sum(pairs) / len(pairs), rel=1e-12)
    assert hist.dtype == np.float32 and hist.shape == (12, n_r * n_theta)
    want = shape_contexts_reference(points, n_r, n_theta, mean_dist)
    np.testing.assert_allclose(hist, want, rtol=1e-6)


def test_shape_contexts_with_a_given_mean_distance():
    points = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [5.0, 5.0]])
    hist, mean_dist = shape_contexts(points, mean_dist=1.0)
    assert mean_dist == 1.0
    np.testing.assert_allclose(hist, shape_contexts_reference(points, N_DIST, N_THETA, 1.0))
    # (5, 5) is more than R_OUTER mean distances from everything: an empty row.
    assert hist[3].sum() == 0 and np.allclose(hist[:3].sum(axis=1), 1.0)


def test_shape_contexts_are_invariant_to_scale_and_translation():
    rng = np.random.default_rng(5)
    points = rng.uniform(0, 1, (15, 2))
    a, da = shape_contexts(points)
    b, db = shape_contexts(4.0 * points + [30.0, -7.0])
    assert db == pytest.approx(4.0 * da, rel=1e-12)
    np.testing.assert_allclose(a, b, atol=1e-6)


@pytest.mark.parametrize("seed", range(5))
def test_chi2_cost_against_the_numpy_formula(seed):
    rng = np.random.default_rng(seed)
    ha, _ = shape_contexts(rng.uniform(0, 10, (7, 2)))
    hb, _ = shape_contexts(rng.uniform(0, 10, (9, 2)))
    ha[0, :3] = [1e-8, 0.0, 2e-7]  # below the empty-bin threshold
    got = chi2_cost(ha, hb)
    assert got.dtype == np.float32 and got.shape == (7, 9)
    want = chi2_reference(ha.astype(np.float64), hb.astype(np.float64))
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-7)
    assert ((got >= 0) & (got <= 1 + 1e-6)).all()


def test_chi2_cost_is_half_the_contour_cost_matrix():
    t = np.linspace(0, 2 * np.pi, 30, endpoint=False)
    a = descriptor(np.column_stack([20 * np.cos(t), -10 * np.sin(t)]), kind="sc")
    b = descriptor(np.column_stack([15 * np.cos(t), -12 * np.sin(t)]), kind="sc")
    np.testing.assert_allclose(
        chi2_cost(a.histograms, b.histograms), 0.5 * shape.cost_matrix(a, b), rtol=1e-6
    )


@pytest.mark.parametrize("m, n", [(3, 3), (2, 4), (4, 2), (1, 3), (4, 4)])
@pytest.mark.parametrize("outlier_cost", [0.05, 0.4, 0.7, 10.0])
def test_hungarian_match_against_brute_force(m, n, outlier_cost):
    rng = np.random.default_rng(10 * m + n)
    cost = rng.uniform(0, 1, (m, n))
    rows, cols = hungarian_match(cost, outlier_cost=outlier_cost)
    assert len(set(rows)) == len(rows) and len(set(cols)) == len(cols)
    assert (np.diff(rows) > 0).all()
    assert (cost[rows, cols] < outlier_cost).all()
    total = cost[rows, cols].sum() + (m - len(rows)) * outlier_cost
    assert total == pytest.approx(brute_force_total(cost, outlier_cost), rel=1e-12)


def test_hungarian_match_without_outliers_is_linear_sum_assignment():
    rng = np.random.default_rng(2)
    cost = rng.uniform(0, 1, (6, 9))
    rows, cols = hungarian_match(cost, outlier_cost=100.0)
    want_rows, want_cols = linear_sum_assignment(cost)
    np.testing.assert_array_equal(rows, want_rows)
    np.testing.assert_array_equal(cols, want_cols)


def test_hungarian_match_leaves_forbidden_pairs_unmatched():
    cost = np.array([[0.1, 1e6], [1e6, 1e6]], np.float32)
    rows, cols = hungarian_match(cost, outlier_cost=0.6)
    assert rows.tolist() == [0] and cols.tolist() == [0]
    rows, cols = hungarian_match(np.empty((0, 3)), outlier_cost=0.6)
    assert len(rows) == len(cols) == 0
