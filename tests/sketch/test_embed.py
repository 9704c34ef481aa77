"""The 2D design space: MDS layout, Delaunay weights, flips (SketchSoup section 4.3)."""

import io
import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import ConvexHull, Delaunay
from scipy.spatial.distance import pdist, squareform
from scipy.stats import spearmanr

from sketchsoup_nb.errors import FormatError, InputError
from sketchsoup_nb.sketch._embed import DesignSpace, design_distances


def _layout_distances(n, seed, noise=0.05):
    """Distances between points of a random 2D layout, perturbed by ``noise`` (relative)."""
    rng = np.random.default_rng(seed)
    d = squareform(pdist(rng.uniform(0.0, 100.0, (n, 2))))
    d = d * (1.0 + noise * rng.uniform(-1.0, 1.0, d.shape))
    return (d + d.T) / 2.0


def _line_distances(n, seed, wobble=0.0):
    rng = np.random.default_rng(seed)
    p = np.column_stack([rng.uniform(0.0, 100.0, n), wobble * rng.standard_normal(n)])
    return squareform(pdist(p))


def _query_grid(space, far=10.0):
    """Points over and well beyond the layout, plus some very far ones."""
    lo, hi = space.points.min(axis=0), space.points.max(axis=0)
    size = max(float((hi - lo).max()), 1.0)
    xs = np.linspace(lo[0] - far * size, hi[0] + far * size, 41)
    ys = np.linspace(lo[1] - far * size, hi[1] + far * size, 41)
    near_x = np.linspace(lo[0] - 0.2 * size, hi[0] + 0.2 * size, 61)
    near_y = np.linspace(lo[1] - 0.2 * size, hi[1] + 0.2 * size, 61)
    grid = np.concatenate(
        [
            np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2),
            np.stack(np.meshgrid(near_x, near_y), axis=-1).reshape(-1, 2),
            [[1e12, -1e12], [-1e12, 3.0], [0.0, 1e12]],
        ]
    )
    return grid


def _space(distances, **kwargs):
    """A design space for the geometry tests, which need no more than two random starts."""
    return DesignSpace(distances, **{"n_init": 2, **kwargs})


def _check_weights(w, n):
    assert w.dtype == np.float64
    assert w.shape[-1] == n
    assert (w >= 0).all()
    np.testing.assert_allclose(w.sum(axis=-1), 1.0, atol=1e-12)
    assert ((w > 0).sum(axis=-1) <= 3).all()


# ---------------------------------------------------------------- distances


def test_design_distances_hand_example():
    displacements = {
        (0, 1): np.array([1.0, 3.0]),  # mean 2
        (1, 0): np.array([4.0]),  # mean 4 -> d01 = 3
        (0, 2): np.array([[3.0, 4.0], [0.0, 0.0]]),  # vectors: lengths 5, 0, mean 2.5
        (2, 0): [1.5],  # -> d02 = 2
        (1, 2): np.array([0.0, 0.0, 6.0]),  # mean 2
        (2, 1): np.array([8.0, 0.0]),  # mean 4 -> d12 = 3
    }
    d = design_distances(displacements)
    assert d.dtype == np.float64
    np.testing.assert_array_equal(d, [[0.0, 3.0, 2.0], [3.0, 0.0, 3.0], [2.0, 3.0, 0.0]])


@pytest.mark.parametrize(
    "displacements, match",
    [
        ({}, "at least 2"),
        ([1, 2], "dict"),
        ({(0, 1): [1.0]}, r"lacks the pair\(s\) \(1, 0\)"),
        ({(0, 1): [1.0], (1, 0): [1.0], (0, 0): [0.0]}, "itself"),
        ({(0, 1): [], (1, 0): [1.0]}, "empty"),
        ({(0, 1): [-1.0], (1, 0): [1.0]}, "negative"),
        ({(0, 1): [np.nan], (1, 0): [1.0]}, "NaN"),
        ({(0, 1): np.ones((2, 3)), (1, 0): [1.0]}, "shape"),
        ({(0, "b"): [1.0]}, "pairs"),
        ({(0, -1): [1.0]}, "negative sketch index"),
    ],
)
def test_design_distances_rejects_bad_input(displacements, match):
    with pytest.raises(InputError, match=match):
        design_distances(displacements)


# ---------------------------------------------------------------- weights


@pytest.mark.parametrize("n", [2, 3, 4, 5, 7, 9, 12])
def test_weights_are_convex_everywhere(n):
    space = _space(_layout_distances(n, seed=n))
    q = _query_grid(space)
    w = space.weights_grid(q[:, 0], q[:, 1])
    assert w.shape == (len(q), n)
    _check_weights(w, n)
    np.testing.assert_array_equal(space.weights_at(q[7]), w[7])


@pytest.mark.parametrize("wobble", [0.0, 1e-6])
@pytest.mark.parametrize("n", [3, 6])
def test_collinear_layout_is_a_line(n, wobble):
    space = _space(_line_distances(n, seed=n, wobble=wobble))
    assert space.is_1d
    assert space.triangles.shape == (0, 3)
    assert (space.points[:, 1] == 0).all()
    q = _query_grid(space)
    w = space.weights_grid(q[:, 0], q[:, 1])
    _check_weights(w, n)
    assert ((w > 0).sum(axis=1) <= 2).all()
    # On a line the weights reproduce the projection of the pointer on it,
    # clamped to the end points.
    x = np.clip(q[:, 0], space.points[:, 0].min(), space.points[:, 0].max())
    np.testing.assert_allclose(w @ space.points[:, 0], x, rtol=1e-12, atol=1e-9)


def test_thin_layout_stays_a_triangulation():
    # 0.5 across for 100 along: thin, but above the line threshold.
    space = _space(_line_distances(6, seed=1, wobble=0.5))
    assert not space.is_1d
    assert len(space.triangles) > 0
    q = _query_grid(space)
    _check_weights(space.weights_grid(q[:, 0], q[:, 1]), 6)
    _check_ccw(space)


@pytest.mark.parametrize("n", [2, 3, 6, 12])
def test_weights_are_one_hot_at_the_sketches(n):
    d = _layout_distances(n, seed=100 + n) if n > 3 else _line_distances(n, seed=n)
    for space in (_space(d), _space(_layout_distances(max(n, 3), seed=n))):
        w = space.weights_grid(space.points[:, 0], space.points[:, 1])
        np.testing.assert_allclose(w, np.eye(len(space)), atol=1e-9)
        for i, p in enumerate(space.points):
            assert np.argmax(space.weights_at(p)) == i


def _nearest_on_hull(points, q):
    """Brute force: the nearest point of the convex hull's boundary to each q."""
    hull = ConvexHull(points)
    ring = points[hull.vertices]
    a, b = ring, np.roll(ring, -1, axis=0)
    ab = b - a
    s = np.clip(((q[:, None] - a) * ab).sum(-1) / (ab**2).sum(-1), 0.0, 1.0)
    near = a + s[..., None] * ab
    dist = np.linalg.norm(q[:, None] - near, axis=-1)
    return near[np.arange(len(q)), dist.argmin(axis=1)]


@pytest.mark.parametrize("n", [3, 5, 8, 12])
def test_weights_reproduce_the_point_inside_and_the_nearest_hull_point_outside(n):
    space = _space(_layout_distances(n, seed=7 * n))
    q = _query_grid(space, far=1.5)[:-3]
    w = space.weights_grid(q[:, 0], q[:, 1])
    reproduced = w @ space.points
    inside = Delaunay(space.points).find_simplex(q) >= 0
    assert inside.any() and (~inside).any()
    size = np.ptp(space.points, axis=0).max()
    np.testing.assert_allclose(reproduced[inside], q[inside], atol=1e-9 * size)
    nearest = _nearest_on_hull(space.points, q[~inside])
    np.testing.assert_allclose(reproduced[~inside], nearest, atol=1e-9 * size)
    # The contributions come from the three corners of one Delaunay triangle.
    triangles = {frozenset(t) for t in space.triangles.tolist()}
    for row in w[inside]:
        support = frozenset(np.flatnonzero(row > 0).tolist())
        assert any(support <= t for t in triangles)


def test_weights_grid_broadcasts_axes_to_a_grid():
    space = _space(_layout_distances(6, seed=3))
    xs, ys = np.linspace(-60, 60, 5), np.linspace(-40, 40, 3)
    w = space.weights_grid(xs[None, :], ys[:, None])
    assert w.shape == (15, 6)
    grid = w.reshape(3, 5, 6)
    np.testing.assert_array_equal(grid[2, 1], space.weights_at([xs[1], ys[2]]))
    assert space.weights_grid([], []).shape == (0, 6)


@pytest.mark.parametrize(
    "xy, match",
    [
        ([np.nan, 0.0], "finite"),
        ([0.0, np.inf], "finite"),
        ([1.0, 2.0, 3.0], "shape"),
        ([[1.0, 2.0]], "shape"),
        ("ab", "xy"),
    ],
)
def test_weights_at_rejects_bad_points(xy, match):
    space = _space(_layout_distances(4, seed=1))
    with pytest.raises(InputError, match=match) as info:
        space.weights_at(xy)
    assert "xy" in str(info.value)


def test_weights_grid_rejects_bad_points():
    space = _space(_layout_distances(4, seed=1))
    with pytest.raises(InputError, match="xs"):
        space.weights_grid([0.0, np.nan], [0.0, 0.0])
    with pytest.raises(InputError, match="ys"):
        space.weights_grid([0.0], [np.inf])


@pytest.mark.parametrize(
    "xy", [[1j, 0.0], np.array([1.0, 2.0 + 0j]), [10**400, 0], [True, False], [None, 1.0]]
)
def test_weights_at_refuses_what_is_not_two_real_numbers(xy):
    # Complex points used to lose their imaginary part with a warning, and
    # an int beyond the floats raised a raw OverflowError.
    space = _space(_layout_distances(4, seed=1))
    with pytest.raises(InputError, match="xy must be a point"):
        space.weights_at(xy)
    with pytest.raises(InputError, match="xs must be"):
        space.weights_grid([xy[0]], [0.0])


# ---------------------------------------------------------------- far points


def _exact_hull_weights(points, q):
    """Brute force in exact rationals: the weights of the nearest hull boundary point to ``q``.

    Every edge of the convex hull, the projection of ``q`` clamped to it,
    and the nearest of those: no rounding, whatever the magnitude of ``q``.
    """
    ring = ConvexHull(points).vertices
    p = [(Fraction(x), Fraction(y)) for x, y in points.tolist()]
    qx, qy = Fraction(float(q[0])), Fraction(float(q[1]))
    best = None
    for i, j in zip(ring, np.roll(ring, -1), strict=True):
        (ax, ay), (bx, by) = p[i], p[j]
        dx, dy = bx - ax, by - ay
        s = min(max(((qx - ax) * dx + (qy - ay) * dy) / (dx * dx + dy * dy), Fraction(0)), 1)
        dist2 = (qx - ax - s * dx) ** 2 + (qy - ay - s * dy) ** 2
        if best is None or dist2 < best[0]:
            best = (dist2, i, j, s)
    _, i, j, s = best
    w = np.zeros(len(points))
    w[i], w[j] = float(1 - s), float(s)
    return w


def _planar_space(points):
    """A design space laid out exactly at ``points`` (their Delaunay triangles)."""
    points = np.asarray(points, dtype=np.float64)
    return DesignSpace.from_dict(
        {
            "points": points,
            "triangles": Delaunay(points).simplices,
            "distances": squareform(pdist(points)),
            "seed": 0,
            "n_init": 0,
            "is_1d": False,
            "axes": np.eye(2, dtype=np.int8),
        }
    )


def test_far_points_get_the_sketch_in_their_direction():
    # Issue 16, item 6: beyond about 1e18 from the origin every squared
    # distance to the hull was the same float (or inf), and the first edge won.
    space = _space(_layout_distances(6, seed=11))
    for q in ([1e18, 0.0], [-1e19, 3e18], [0.0, -1e300], [1e300, 1e300], [-1.7e308, 1e308]):
        direction = np.asarray(q) / np.abs(q).max()
        w = space.weights_at(q)
        assert w[np.argmax(space.points @ direction)] == 1.0, q
        np.testing.assert_array_equal(w, _exact_hull_weights(space.points, q))
        np.testing.assert_array_equal(space.weights_grid(q[0], q[1])[0], w)


@pytest.mark.parametrize("far", [1e3, 1e18, 1e300])
def test_a_far_point_straight_out_from_an_edge_keeps_its_place_along_it(far):
    # Every edge point is as near as a float can tell from (far, 0.3): only
    # the comparison relative to the first pass's winner sees 0.3.
    space = _planar_space([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0], [0.2, 0.1]])
    np.testing.assert_allclose(space.weights_at([far, 0.3]), [0, 0.35, 0.65, 0, 0], atol=1e-15)
    np.testing.assert_allclose(space.weights_at([-0.5, -far]), [0.75, 0.25, 0, 0, 0], atol=1e-15)
    np.testing.assert_array_equal(space.weights_at([far, far]), [0, 0, 1, 0, 0])


def _general_position(points):
    """No three points nearly on a line, none nearly on another (so the hull is the ring)."""
    size = np.ptp(points, axis=0).max()
    for i in range(len(points)):
        for j in range(i + 1, len(points)):
            d = points[j] - points[i]
            cross = d[0] * (points[:, 1] - points[i, 1]) - d[1] * (points[:, 0] - points[i, 0])
            cross[[i, j]] = np.inf
            if np.abs(cross).min() < 1e-3 * size**2:
                return False
    return True


@st.composite
def _far_queries(draw):
    """A random layout (any offset and scale) and points far outside its hull, up to 1e300."""
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    n = draw(st.integers(3, 8))
    scale = 10.0 ** draw(st.integers(-3, 6))
    offset = rng.uniform(-1e3, 1e3, 2) * scale
    points = offset + scale * rng.uniform(-1.0, 1.0, (n, 2))
    centre = points.mean(axis=0)
    queries = []
    for _ in range(draw(st.integers(1, 6))):
        angle = draw(st.floats(0.0, 2 * math.pi))
        radius = scale * 10.0 ** draw(st.floats(1.0, 300.0 - math.log10(scale)))
        queries.append(centre + radius * np.array([math.cos(angle), math.sin(angle)]))
    # Points in an edge's region, straight out from it, where two sketches share the weight.
    ring = ConvexHull(points).vertices
    for _ in range(draw(st.integers(0, 3))):
        k = draw(st.integers(0, len(ring) - 1))
        a, b = points[ring[k]], points[ring[(k + 1) % len(ring)]]
        normal = np.array([b[1] - a[1], a[0] - b[0]]) / np.hypot(*(b - a))
        along, out = draw(st.floats(0.0, 1.0)), scale * 10.0 ** draw(st.floats(-1.0, 4.0))
        queries.append(a + along * (b - a) + out * normal)
    return points, np.array(queries)


@settings(max_examples=150, deadline=None)
@given(_far_queries())
def test_weights_far_outside_are_those_of_the_nearest_hull_point(case):
    points, queries = case
    if not _general_position(points):
        return
    space = _planar_space(points)
    w = space.weights_grid(queries[:, 0], queries[:, 1])
    _check_weights(w, len(points))
    for q, row in zip(queries, w, strict=True):
        np.testing.assert_allclose(row, _exact_hull_weights(points, q), atol=1e-7)
        np.testing.assert_array_equal(space.weights_at(q), row)
    with pytest.raises(InputError, match="broadcast"):
        space.weights_grid([0.0, 1.0], [0.0, 1.0, 2.0])


# ---------------------------------------------------------------- layout


def test_mds_preserves_the_order_of_distances():
    d = _layout_distances(12, seed=11, noise=0.1)
    space = DesignSpace(d)
    i, j = np.triu_indices(12, k=1)
    embedded = np.linalg.norm(space.points[i] - space.points[j], axis=1)
    assert spearmanr(embedded, d[i, j]).statistic > 0.9
    assert space.stress() < 0.1


def test_euclidean_distances_are_fit_exactly():
    space = DesignSpace(_layout_distances(10, seed=2, noise=0.0))
    assert space.stress() < 1e-6


def test_layout_is_deterministic_for_a_seed():
    d = _layout_distances(9, seed=5, noise=0.3)
    a, b = DesignSpace(d, seed=3), DesignSpace(d, seed=3)
    np.testing.assert_array_equal(a.points, b.points)
    np.testing.assert_array_equal(a.triangles, b.triangles)
    other = DesignSpace(d, seed=4)
    # Another seed may find another local minimum, never a worse-formed one.
    assert other.points.shape == a.points.shape
    assert abs(other.stress() - a.stress()) < 0.05


def test_layout_orientation_is_canonical():
    space = DesignSpace(_layout_distances(8, seed=9))
    p = space.points
    np.testing.assert_allclose(p.mean(axis=0), 0.0, atol=1e-9)
    cov = np.cov(p.T)
    assert abs(cov[0, 1]) < 1e-9 * cov[0, 0]
    assert cov[0, 0] >= cov[1, 1]
    assert p[0, 0] <= 0 and p[0, 1] <= 0


def test_two_sketches_make_a_segment():
    space = DesignSpace([[0.0, 6.0], [6.0, 0.0]])
    assert space.is_1d
    np.testing.assert_array_equal(space.points, [[-3.0, 0.0], [3.0, 0.0]])
    assert space.triangles.shape == (0, 3)
    np.testing.assert_allclose(space.weights_at([0.0, 5.0]), [0.5, 0.5])
    np.testing.assert_array_equal(space.weights_at([-100.0, 0.0]), [1.0, 0.0])
    np.testing.assert_array_equal(space.weights_at([100.0, -7.0]), [0.0, 1.0])
    assert space.stress() == 0.0


def test_coincident_sketches_do_not_break_the_layout():
    d = _layout_distances(6, seed=4, noise=0.0)
    d = np.insert(np.insert(d, 6, d[2], axis=0), 6, np.append(d[2], 0.0), axis=1)
    space = DesignSpace(d)
    q = _query_grid(space)
    _check_weights(space.weights_grid(q[:, 0], q[:, 1]), 7)


def test_non_euclidean_distances_embed_without_warnings():
    rng = np.random.default_rng(8)
    d = rng.uniform(1.0, 100.0, (7, 7))
    d = (d + d.T) / 2.0
    np.fill_diagonal(d, 0.0)
    space = DesignSpace(d, n_init=2)
    assert np.isfinite(space.points).all()
    assert 0.0 < space.stress() < 1.0


def _bad_matrices():
    good = _layout_distances(4, seed=0)
    negative = good.copy()
    negative[0, 1] = negative[1, 0] = -1.0
    nan = good.copy()
    nan[2, 3] = nan[3, 2] = np.nan
    asymmetric = good.copy()
    asymmetric[0, 2] += 1e-3
    diagonal = good.copy()
    diagonal[1, 1] = 2.0
    return [
        ([[0.0]], "at least 2"),
        (np.zeros((3, 4)), "square"),
        (np.zeros(4), "square"),
        (negative, "negative"),
        (nan, "NaN"),
        (asymmetric, "symmetric"),
        (diagonal, "diagonal"),
        (np.zeros((3, 3)), "all zero"),
        ([["a", "b"], ["c", "d"]], "numeric"),
    ]


@pytest.mark.parametrize("distances, match", _bad_matrices())
def test_bad_distance_matrices_are_rejected(distances, match):
    with pytest.raises(InputError, match=match) as info:
        DesignSpace(distances)
    assert "distances" in str(info.value)


def test_asymmetry_within_tolerance_is_accepted():
    d = _layout_distances(4, seed=0)
    d[0, 1] += 1e-9
    space = DesignSpace(d)
    np.testing.assert_array_equal(space.distances, space.distances.T)


@pytest.mark.parametrize("seed, n_init", [(-1, 8), (0.5, 8), (0, -1), (0, True)])
def test_bad_seed_or_n_init_is_rejected(seed, n_init):
    with pytest.raises(InputError):
        DesignSpace(_layout_distances(3, seed=0), seed=seed, n_init=n_init)


# ---------------------------------------------------------------- flips


@pytest.mark.parametrize("n", [2, 5, 9])
def test_flips_and_swaps_move_points_and_weights_together(n):
    space = _space(_layout_distances(n, seed=n))
    q = _query_grid(space, far=1.0)
    before = space.weights_grid(q[:, 0], q[:, 1])
    points = space.points.copy()
    moves = [
        (lambda s: s.flip(0), np.array([[-1, 0], [0, 1]])),
        (lambda s: s.flip(1), np.array([[1, 0], [0, -1]])),
        (lambda s: s.swap_axes(), np.array([[0, 1], [1, 0]])),
        (lambda s: s.flip(0), np.array([[-1, 0], [0, 1]])),
    ]
    total = np.eye(2)
    for move, matrix in moves:
        move(space)
        total = matrix @ total
        np.testing.assert_array_equal(space.points, points @ total.T)
        moved = q @ total.T
        np.testing.assert_array_equal(space.weights_grid(moved[:, 0], moved[:, 1]), before)
        np.testing.assert_array_equal(space.weights_at(moved[3]), before[3])
        _check_ccw(space)


def _check_ccw(space):
    p, t = space.points, space.triangles
    if len(t):
        a, b, c = p[t[:, 0]], p[t[:, 1]], p[t[:, 2]]
        cross = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (
            c[:, 0] - a[:, 0]
        )
        assert (cross > 0).all()


@pytest.mark.parametrize("axis", [2, -1, "x", 0.0, True])
def test_flip_rejects_other_axes(axis):
    space = _space(_layout_distances(3, seed=0))
    with pytest.raises(InputError, match="axis"):
        space.flip(axis)


def test_points_are_read_only():
    space = _space(_layout_distances(4, seed=0))
    with pytest.raises(ValueError, match="read-only"):
        space.points[0, 0] = 1.0


# ---------------------------------------------------------------- saving


@pytest.mark.parametrize("n", [2, 4, 10])
def test_to_dict_round_trips_through_npz(n):
    space = DesignSpace(_layout_distances(n, seed=n), seed=2, n_init=3)
    space.flip(1)
    space.swap_axes()
    buffer = io.BytesIO()
    np.savez(buffer, **space.to_dict())
    buffer.seek(0)
    with np.load(buffer) as data:
        loaded = DesignSpace.from_dict(data)
    np.testing.assert_array_equal(loaded.points, space.points)
    np.testing.assert_array_equal(loaded.triangles, space.triangles)
    np.testing.assert_array_equal(loaded.distances, space.distances)
    assert (loaded.seed, loaded.n_init, loaded.is_1d) == (2, 3, space.is_1d)
    q = _query_grid(space, far=1.0)
    np.testing.assert_array_equal(
        loaded.weights_grid(q[:, 0], q[:, 1]), space.weights_grid(q[:, 0], q[:, 1])
    )
    loaded.flip(0)
    space.flip(0)
    np.testing.assert_array_equal(loaded.points, space.points)


def test_from_dict_rejects_damaged_data():
    data = DesignSpace(_layout_distances(5, seed=1)).to_dict()
    with pytest.raises(FormatError, match="axes"):
        DesignSpace.from_dict({k: v for k, v in data.items() if k != "axes"})
    with pytest.raises(FormatError, match="triangles"):
        DesignSpace.from_dict({**data, "triangles": data["triangles"] + 10})
    with pytest.raises(FormatError, match="signed permutation"):
        DesignSpace.from_dict({**data, "axes": np.array([[1, 1], [0, 1]], np.int8)})
    with pytest.raises(FormatError, match="distances"):
        DesignSpace.from_dict({**data, "distances": np.zeros((2, 2))})
