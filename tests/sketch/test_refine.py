"""The refinement's image term against a plain assembly, and what it buys."""

import numpy as np
import pytest
import scipy.sparse as sp

import sketchsoup_nb as ss
from sketchsoup_nb.sketch._refine import _sample, image_term, ink_pyramid
from sketchsoup_nb.sketch._warp import DenseInterpolator, build_mesh


def plain_image_term(interp, warped, level_i, level_j, sigma, weight, support, damping):
    """The same Gauss-Newton term, with the Jacobian written out row by row."""
    ink_i = level_i[0]
    ink_j, gx_j, gy_j = level_j
    h, w = ink_i.shape
    nv = len(warped)
    rows, cols, vals, res = [], [], [], []
    flat = np.flatnonzero(ink_i.ravel() > support)
    for k, f in enumerate(flat):
        y, x = divmod(int(f), w)
        vi = interp.vertex_index[f]
        wt = interp.weights[f].astype(np.float64)
        p = (wt[:, None] * warped[vi]).sum(0)
        px, py = np.float32([p[0]]), np.float32([p[1]])
        g = (_sample(gx_j, px, py)[0], _sample(gy_j, px, py)[0])
        res.append(float(_sample(ink_j, px, py)[0]) - float(ink_i[y, x]))
        for a in range(3):
            rows += [k, k]
            cols += [vi[a], vi[a] + nv]
            vals += [wt[a] * g[0], wt[a] * g[1]]
    r = np.array(res)
    jac = sp.csr_matrix((vals, (rows, cols)), shape=(len(flat), 2 * nv))
    scale = weight * sigma**2 * nv / len(flat)
    rw = scale / (1.0 + (r / 0.15) ** 2)
    m = (jac.T @ sp.diags(rw) @ jac).toarray()
    x0 = np.concatenate([warped[:, 0], warped[:, 1]])
    b = jac.T @ (rw * (jac @ x0 - r))
    mu = damping * m.diagonal().mean()
    return m + mu * np.eye(2 * nv), b + mu * x0


@pytest.fixture(scope="module")
def small_pair():
    data = ss.datasets.synthetic_sketches("mug", views=2, seed=0, size=64)
    rng = np.random.default_rng(3)
    samples = rng.uniform(4, 60, size=(25, 2))
    mesh = build_mesh(samples, (64, 64), grid=16)
    interp = DenseInterpolator(mesh)
    warped = mesh.vertices + rng.normal(scale=1.5, size=mesh.vertices.shape)
    levels_i = ink_pyramid(data.images[0], [2.0])
    levels_j = ink_pyramid(data.images[1], [2.0])
    return interp, warped, levels_i[0], levels_j[0]


def test_image_term_equals_the_plain_assembly(small_pair):
    interp, warped, li, lj = small_pair
    for damping in (0.5, 0.005):
        m, b = image_term(interp, warped, li, lj, 2.0, weight=300.0, damping=damping)
        m0, b0 = plain_image_term(interp, warped, li, lj, 2.0, 300.0, 0.05, damping)
        assert np.allclose(m.toarray(), m0, rtol=1e-6, atol=1e-9 * np.abs(m0).max())
        assert np.allclose(b, b0, rtol=1e-6, atol=1e-9 * np.abs(b0).max())
        # Calling again reuses the cached pattern and gives the same term.
        m2, b2 = image_term(interp, warped, li, lj, 2.0, weight=300.0, damping=damping)
        assert (m2 != m).nnz == 0 and np.array_equal(b2, b)


def test_relaxed_refinement_recovers_a_smooth_warp_better():
    """On a line drawing deformed by a known smooth warp, relaxing the image
    term toward the fine levels lands closer to the truth (the median error at
    the ink falls)."""
    image = ss.datasets.synthetic_sketches("car", views=2, seed=2, size=128).images[0]
    pair = ss.datasets.deformed_pair(image, 0.10, seed=1, erase=0.0, hatching=False)
    ys, xs = np.nonzero(pair.original < 0.5)
    errs = {}
    for relax in (1.0, 30.0):
        space = ss.register([pair.original, pair.deformed], refine_relax=relax)
        moved = space.warp_field(0, 1)[ys, xs]
        errs[relax] = float(np.median(np.hypot(*(moved - pair.truth[ys, xs]).T)))
    # Measured: 0.45 px with a constant weight, 0.24 px relaxed.
    assert errs[30.0] < 0.7 * errs[1.0]
    assert errs[30.0] < 0.5


def test_a_later_first_level_skips_the_coarse_levels(monkeypatch):
    """first_level=1 runs the finer levels only, with the weights the whole
    schedule gives them."""
    from sketchsoup_nb.sketch import _refine

    data = ss.datasets.synthetic_sketches("mug", views=2, seed=0, size=64)
    mesh = build_mesh(np.random.default_rng(0).uniform(4, 60, (20, 2)), (64, 64), grid=16)
    interp = DenseInterpolator(mesh)
    sigmas = [4.0, 2.0, 1.0]
    levels = [ink_pyramid(im, sigmas) for im in data.images]
    seen = []
    real = _refine.image_term

    def spy(interp, warped, level_i, level_j, sigma, *, weight, **kwargs):
        seen.append((sigma, weight))
        return real(interp, warped, level_i, level_j, sigma, weight=weight, **kwargs)

    monkeypatch.setattr(_refine, "image_term", spy)
    warper = ss.sketch.MeshWarper(mesh)
    none = (np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros(0))
    for first in (0, 1):
        seen.clear()
        _refine.refine_dense(
            warper,
            interp,
            mesh.vertices,
            *levels,
            sigmas,
            none,
            steps=1,
            weight=10.0,
            relax=4.0,
            first_level=first,
        )
        assert seen == [(4.0, 10.0), (2.0, 20.0), (1.0, 40.0)][first:]
