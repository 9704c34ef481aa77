"""The numba kernels against plain numpy references on tiny inputs."""

import itertools

import numpy as np
import pytest

from sketchsoup_nb.shape import _kernels


def chi2_reference(ha, hb):
    s = ha[:, None, :] + hb[None, :, :]
    d = (ha[:, None, :] - hb[None, :, :]) ** 2
    return np.where(s > 1e-6, d / np.where(s > 1e-6, s, 1.0), 0.0).sum(axis=2)


def dp_reference(cost, start, penalty):
    """Ling's fixed-start DP, one cell at a time."""
    m, n = cost.shape
    c = np.roll(cost, -start, axis=1)
    d = np.zeros((m + 1, n + 1))
    d[0, :] = np.arange(n + 1) * penalty
    d[:, 0] = np.arange(m + 1) * penalty
    for i in range(1, m + 1):
        for j in range(1, n + 1):
            d[i, j] = min(
                d[i - 1, j - 1] + c[i - 1, j - 1], d[i - 1, j] + penalty, d[i, j - 1] + penalty
            )
    return d[m, n]


def brute_force(cost, penalty):
    """Minimum over every start point on b and every monotone partial matching."""
    m, n = cost.shape
    best = np.inf
    for start in range(n):
        c = np.roll(cost, -start, axis=1)
        for k in range(min(m, n) + 1):
            for rows in itertools.combinations(range(m), k):
                for cols in itertools.combinations(range(n), k):
                    total = c[rows, cols].sum() + penalty * (m + n - 2 * k)
                    best = min(best, total)
    return best


def _hists(rng, m, bins=12, points=9):
    h = np.zeros((m, bins))
    for i in range(m):
        np.add.at(h[i], rng.integers(0, bins, points), 1.0 / points)
    return h


@pytest.mark.parametrize("seed", range(5))
def test_chi2_cost(seed):
    rng = np.random.default_rng(seed)
    ha, hb = _hists(rng, 5), _hists(rng, 7)
    ha[0, :3] = [1e-8, 0.0, 2e-7]  # below the empty-bin threshold
    out = np.empty((5, 7))
    _kernels.chi2_cost(ha, np.ascontiguousarray(hb.T), out)
    np.testing.assert_allclose(out, chi2_reference(ha, hb), rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("m, n", [(4, 4), (3, 5), (5, 3), (1, 4)])
@pytest.mark.parametrize("penalty", [0.0, 0.3, 0.6, 5.0])
def test_dp_against_brute_force(m, n, penalty):
    rng = np.random.default_rng(m * 10 + n)
    cost = rng.uniform(0, 2, (m, n))
    cost2 = np.concatenate([cost, cost], axis=1)
    totals = np.empty(n)
    _kernels.dp_all_starts(cost2, penalty, np.empty((2, n + 1, n)), totals)
    expected = [dp_reference(cost, s, penalty) for s in range(n)]
    np.testing.assert_allclose(totals, expected, rtol=1e-12)
    assert totals.min() == pytest.approx(brute_force(cost, penalty), rel=1e-12)
    for s in range(n):
        partner = np.empty(m, np.int64)
        total = _kernels.dp_align(cost2, s, penalty, partner)
        assert total == totals[s]
        matched = np.flatnonzero(partner >= 0)
        rebuilt = cost[matched, partner[matched]].sum() + penalty * (m + n - 2 * len(matched))
        assert rebuilt == pytest.approx(total, rel=1e-12, abs=1e-12)
        order = (partner[matched] - s) % n  # monotone once b starts at s
        assert (np.diff(order) > 0).all()


def test_batch_distances_is_the_composition():
    rng = np.random.default_rng(3)
    hists = np.stack([_hists(rng, 6) for _ in range(4)])
    reflected = hists[:, ::-1].copy()
    pairs = np.array([[0, 1], [2, 3], [1, 1], [3, 0]])
    for mirror in (False, True):
        out = np.empty(len(pairs))
        _kernels.batch_distances(hists, reflected, pairs, 0.6, mirror, out)
        for (a, b), got in zip(pairs, out, strict=True):
            want = min(dp_reference(chi2_reference(hists[a], hists[b]), s, 0.6) for s in range(6))
            if mirror:
                alt = chi2_reference(hists[a], reflected[b])
                want = min(want, min(dp_reference(alt, s, 0.6) for s in range(6)))
            assert got == pytest.approx(want, rel=1e-12)


def segments_inside_reference(xy, i, j, mask):
    """Every inner pixel sample of each segment, checked one at a time."""
    h, w = mask.shape
    out = []
    for a, b in zip(i, j, strict=True):
        n = int(np.ceil(np.abs(xy[b] - xy[a]).max()))
        ok = True
        for s in range(1, n):
            x, y = np.round(xy[a] + s / n * (xy[b] - xy[a])).astype(int)
            ok &= bool(0 <= x < w and 0 <= y < h and mask[y, x])
        out.append(ok)
    return np.array(out)


@pytest.mark.parametrize("seed", range(5))
def test_segments_inside_matches_the_reference(seed):
    rng = np.random.default_rng(seed)
    mask = np.zeros((24, 30), bool)
    mask[3:20, 4:26] = True
    mask[8:14, 10:30] = rng.random() < 0.5  # a notch, or not
    mask[rng.integers(0, 24, 15), rng.integers(0, 30, 15)] = False  # holes
    xy = rng.uniform([-2, -2], [32, 26], size=(14, 2))
    i, j = np.triu_indices(len(xy), 1)
    steps = np.ceil(np.abs(xy[j] - xy[i]).max(axis=1)).astype(np.int64)
    visible = np.zeros(len(i), bool)
    visible[::7] = True  # already known visible: left alone
    expected = segments_inside_reference(xy, i, j, mask) | visible
    _kernels.segments_inside(
        xy[:, 0].copy(), xy[:, 1].copy(), i, j, steps, mask.ravel(), 24, 30, visible
    )
    np.testing.assert_array_equal(visible, expected)
    assert 0 < expected.sum() < len(expected)


def test_float32_kernels_agree_with_float64():
    """The matching runs in float32 (twice the SIMD lanes); the same kernels
    on float64 input are the reference, and the DP traceback's total is the
    batch total bit for bit in either precision."""
    rng = np.random.default_rng(4)
    hists = np.stack([_hists(rng, 7) for _ in range(4)])
    reflected = hists[:, ::-1].copy()
    pairs = np.array([[0, 1], [2, 3], [1, 1], [3, 0]])
    out64, out32 = np.empty(len(pairs)), np.empty(len(pairs))
    _kernels.batch_distances(hists, reflected, pairs, 0.6, True, out64)
    h32, r32 = hists.astype(np.float32), reflected.astype(np.float32)
    _kernels.batch_distances(h32, r32, pairs, np.float32(0.6), True, out32)
    np.testing.assert_allclose(out32, out64, rtol=1e-5)
    assert out32[2] == 0.0  # a shape against itself
    cost = np.empty((7, 7), np.float32)
    _kernels.chi2_cost(h32[0], np.ascontiguousarray(h32[1].T), cost)
    cost2 = np.concatenate([cost, cost], 1)
    totals = np.empty(7, np.float32)
    _kernels.dp_all_starts(cost2, np.float32(0.6), np.empty((2, 8, 7), np.float32), totals)
    for s in range(7):
        partner = np.empty(7, np.int64)
        assert _kernels.dp_align(cost2, s, np.float32(0.6), partner) == totals[s]
