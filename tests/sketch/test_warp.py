"""The shape-preserving mesh warp (paper section 3.4, eqs. 2-4) and its dense field."""

import numpy as np
import pytest
import scipy.sparse as sp

from sketchsoup_nb.errors import RegistrationError
from sketchsoup_nb.sketch import DenseInterpolator, Mesh, MeshWarper, build_mesh


def _similarity(theta, scale, shift):
    c, s = np.cos(theta), np.sin(theta)
    rot = scale * np.array([[c, -s], [s, c]])
    return lambda p: np.asarray(p, np.float64) @ rot.T + np.asarray(shift, np.float64)


def _samples(seed, k, shape):
    h, w = shape
    rng = np.random.default_rng(seed)
    return rng.uniform((0.1 * w, 0.1 * h), (0.9 * w, 0.9 * h), size=(k, 2))


def test_mesh_warp_reproduces_a_similarity_exactly():
    rng = np.random.default_rng(0)
    pts = rng.uniform(20, 180, size=(60, 2))
    mesh = build_mesh(pts, (200, 200))
    warper = MeshWarper(mesh)
    theta, s, t = 0.3, 1.2, np.array([5.0, -7.0])
    rot = s * np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
    target = mesh.vertices @ rot.T + t
    ids = np.arange(len(pts))
    warped = warper.solve(ids, target[ids], np.ones(len(ids)))
    np.testing.assert_allclose(warped, target, atol=1e-3)
    # eq. 4 is zero for a similarity: only the (tiny) gauge term is left.
    assert warper.energy(target) < 1e-8


@pytest.mark.parametrize("shape", [(64, 64), (90, 140), (160, 100)])
@pytest.mark.parametrize(
    ("theta", "scale", "shift"), [(0.0, 1.0, (4.0, -3.0)), (-0.2, 0.9, (1, 2))]
)
def test_dense_field_of_a_similarity_is_that_similarity(shape, theta, scale, shift):
    """Three pinned samples fix a similarity; the shape term carries it to
    every vertex, and barycentric interpolation of an affine map is exact, so
    every pixel moves by the similarity."""
    warp = _similarity(theta, scale, shift)
    mesh = build_mesh(_samples(1, 40, shape), shape)
    ids = np.arange(3)
    warped = MeshWarper(mesh).solve(ids, warp(mesh.vertices[ids]), np.ones(3))
    field = DenseInterpolator(mesh).field(warped)
    h, w = shape
    ys, xs = np.mgrid[0:h, 0:w]
    p = np.stack([xs, ys], -1).reshape(-1, 2)
    expected = (warp(p) - p).reshape(h, w, 2)
    assert field.shape == (h, w, 2) and field.dtype == np.float32
    # The faint gauge pull toward the rest shape leaves under 0.002 px.
    assert np.abs(field - expected).max() < 1e-2


def test_warp_follows_the_constraints_and_weights():
    """Two constraints that disagree: the warped vertex lands between them,
    at the weighted mean (both ask for a pure translation of the mesh)."""
    mesh = build_mesh(_samples(2, 30, (80, 80)), (80, 80))
    rest = mesh.vertices
    all_ids = np.arange(len(rest))
    ids = np.r_[all_ids, all_ids]
    targets = np.r_[rest + (2.0, 0.0), rest + (-2.0, 0.0)]
    weights = np.r_[np.full(len(rest), 3.0), np.full(len(rest), 1.0)]
    warped = MeshWarper(mesh).solve(ids, targets, weights)
    np.testing.assert_allclose(warped - rest, np.broadcast_to((1.0, 0.0), rest.shape), atol=1e-4)


def test_extra_term_adds_to_the_normal_equations():
    """A point constraint written as an extra quadratic term x^T M x - 2 b^T x
    gives the same solve as the constraint itself."""
    mesh = build_mesh(_samples(3, 25, (64, 64)), (64, 64))
    warper = MeshWarper(mesh, w_c=5.0, w_s=6.0)
    nv = len(mesh.vertices)
    ids = np.array([0, 4, 9])
    targets = mesh.vertices[ids] + [(3.0, 1.0), (2.0, -1.0), (2.5, 0.5)]
    weights = np.array([1.0, 2.0, 0.5])
    direct = warper.solve(ids, targets, weights)
    k = 5.0 * weights
    m = sp.csr_matrix((np.r_[k, k], (np.r_[ids, ids + nv], np.r_[ids, ids + nv])), (2 * nv,) * 2)
    b = np.zeros(2 * nv)
    b[ids], b[ids + nv] = k * targets[:, 0], k * targets[:, 1]
    via_extra = warper.solve([], np.zeros((0, 2)), [], extra=(m, b))
    np.testing.assert_allclose(via_extra, direct, atol=1e-9)


def test_energy_is_zero_for_a_similarity_and_positive_for_a_shear():
    mesh = build_mesh(_samples(4, 30, (100, 100)), (100, 100))
    warper = MeshWarper(mesh)
    similar = _similarity(0.4, 1.3, (5, 5))(mesh.vertices)
    sheared = mesh.vertices @ np.array([[1.0, 0.3], [0.0, 1.0]]).T
    assert warper.energy(similar) < 1e-8
    assert warper.energy(sheared) > 1.0
    # The correspondence term: w_c times the weighted squared distances.
    ids = np.array([0, 1])
    off = similar[ids] + (1.0, 0.0)
    e = warper.energy(similar, ids, off, np.array([2.0, 1.0]))
    assert e == pytest.approx(5.0 * (2.0 + 1.0), rel=1e-9, abs=1e-8)


@pytest.mark.parametrize("shape", [(50, 50), (60, 120), (120, 45)])
def test_build_mesh_covers_the_canvas(shape):
    samples = _samples(5, 35, shape)
    mesh = build_mesh(samples, shape)
    np.testing.assert_array_equal(mesh.vertices[: mesh.n_samples], samples)
    assert mesh.n_samples == 35 and mesh.shape == shape
    assert mesh.triangles.dtype == np.int64 and mesh.triangles.max() < len(mesh.vertices)
    h, w = shape
    corners = np.array([[-0.5, -0.5], [w - 0.5, -0.5], [-0.5, h - 0.5], [w - 0.5, h - 0.5]])
    assert all((np.abs(mesh.vertices - c).sum(1) < 1e-9).any() for c in corners)
    # Every pixel lies in a triangle: its barycentric weights are a partition of unity.
    interp = DenseInterpolator(mesh)
    assert interp.weights.shape == (h * w, 3)
    assert (interp.weights >= -1e-5).all()
    np.testing.assert_allclose(interp.weights.sum(1), 1.0, atol=1e-5)


def test_mesh_from_triangles_rebuilds_the_frames():
    mesh = build_mesh(_samples(6, 20, (40, 40)), (40, 40))
    again = Mesh.from_triangles(mesh.vertices, mesh.triangles, mesh.n_samples, mesh.shape)
    np.testing.assert_array_equal(again.frames, mesh.frames)
    # Each frame is the third vertex in the (v - u, R90 (v - u)) frame (eq. 4).
    u, v, w = (mesh.vertices[mesh.triangles[:, k]] for k in range(3))
    e = v - u
    a, b = mesh.frames[:, 0, 0:1], mesh.frames[:, 0, 1:2]
    np.testing.assert_allclose(u + a * e + b * np.stack([-e[:, 1], e[:, 0]], 1), w, atol=1e-9)


def test_too_few_samples_is_a_registration_error():
    with pytest.raises(RegistrationError, match="at least 3 samples"):
        build_mesh([(1.0, 1.0), (5.0, 5.0)], (10, 10))
