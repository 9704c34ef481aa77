"""Similarity transforms: known answers and a least-squares reference for the fit."""

import numpy as np
import pytest

from sketchsoup_nb.shape import (
    apply_similarity,
    compose_similarities,
    fit_similarity,
    similarity_matrix,
)


def _similarity(angle, scale, tx, ty):
    c, s = scale * np.cos(angle), scale * np.sin(angle)
    return np.array([[c, -s, tx], [s, c, ty]])


def _blob(m=60):
    t = np.linspace(0, 2 * np.pi, m, endpoint=False)
    r = 40 + 12 * np.cos(3 * t) + 5 * np.sin(5 * t)
    return np.column_stack([r * np.cos(t), 0.7 * r * np.sin(t)])


def test_similarity_matrix_is_rotation_and_scale_then_shift():
    m = similarity_matrix(1.5 * np.exp(0.3j), complex(4.0, -2.0))
    np.testing.assert_allclose(m, _similarity(0.3, 1.5, 4.0, -2.0), atol=1e-15)


def test_apply_similarity_is_the_complex_map():
    rng = np.random.default_rng(0)
    p = rng.normal(size=(3, 5, 2))
    r, t = complex(0.8, -0.6), complex(2.0, 3.0)
    got = apply_similarity(similarity_matrix(r, t), p)
    z = r * (p[..., 0] + 1j * p[..., 1]) + t
    np.testing.assert_allclose(got, np.stack([z.real, z.imag], -1), atol=1e-12)


def test_compose_similarities_applies_inner_first():
    outer, inner = _similarity(0.7, 0.9, 1.0, 2.0), _similarity(-0.2, 1.3, -5.0, 4.0)
    p = _blob(20)
    np.testing.assert_allclose(
        apply_similarity(compose_similarities(outer, inner), p),
        apply_similarity(outer, apply_similarity(inner, p)),
        atol=1e-12,
    )


def test_fit_similarity_is_exact_for_a_similarity():
    base = _blob()
    t = _similarity(0.4, 1.3, 5.0, -7.0)
    np.testing.assert_allclose(fit_similarity(base, apply_similarity(t, base)), t, atol=1e-10)


@pytest.mark.parametrize(
    "angle, scale, tx, ty",
    [(0.0, 1.0, 0.0, 0.0), (-2.5, 0.4, 100.0, 3.0), (3.0, 2.2, -8.0, -60.0)],
)
def test_fit_similarity_recovers_a_known_rotation_scale_and_translation(angle, scale, tx, ty):
    base = np.random.default_rng(1).uniform(-50, 50, (7, 2))
    m = fit_similarity(base, apply_similarity(_similarity(angle, scale, tx, ty), base))
    a, b = m[0, 0], m[1, 0]
    assert np.hypot(a, b) == pytest.approx(scale, rel=1e-12)
    assert np.angle(complex(a, b)) == pytest.approx(np.angle(np.exp(1j * angle)), abs=1e-12)
    np.testing.assert_allclose(m[:, 2], [tx, ty], atol=1e-10)
    np.testing.assert_allclose(m[:, :2], [[a, -b], [b, a]], atol=0)


@pytest.mark.parametrize("seed", range(3))
def test_fit_similarity_is_the_least_squares_solution(seed):
    """With noise, the fit is the linear least squares in (a, b, tx, ty)."""
    rng = np.random.default_rng(seed)
    src = rng.uniform(-20, 20, (12, 2))
    dst = apply_similarity(_similarity(1.0, 0.8, 3.0, 4.0), src) + rng.normal(0, 1.0, src.shape)
    x, y = src[:, 0], src[:, 1]
    one, zero = np.ones_like(x), np.zeros_like(x)
    design = np.vstack([np.column_stack([x, -y, one, zero]), np.column_stack([y, x, zero, one])])
    (a, b, tx, ty), *_ = np.linalg.lstsq(design, np.concatenate([dst[:, 0], dst[:, 1]]))
    np.testing.assert_allclose(fit_similarity(src, dst), [[a, -b, tx], [b, a, ty]], atol=1e-10)


def test_fit_similarity_of_coincident_points_is_the_shift_of_centroids():
    src = np.full((4, 2), 3.0)
    dst = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]])
    np.testing.assert_allclose(fit_similarity(src, dst), [[1.0, 0.0, -2.0], [0.0, 1.0, -2.0]])
