import numpy as np
import pytest

from sketchsoup_nb.errors import InputError
from sketchsoup_nb.shape import contour, descriptor, inner_distances, match
from sketchsoup_nb.shape._contour import signed_area


def _euclid(xy):
    return np.linalg.norm(xy[:, None] - xy[None], axis=2)


@pytest.mark.parametrize("kind", ["idsc", "sc"])
@pytest.mark.parametrize("M", [8, 100])
def test_histograms_are_normalised(shapes, kind, M):
    d = descriptor(shapes.radial(M), kind=kind)
    assert d.histograms.shape == (M, 60) and d.reflected.shape == (M, 60)
    np.testing.assert_allclose(d.histograms.sum(axis=1), 1.0)
    np.testing.assert_allclose(d.reflected.sum(axis=1), 1.0)
    assert np.isfinite(d.histograms).all() and d.mean_distance > 0


def test_inner_distance_is_euclidean_on_a_convex_shape(shapes):
    t = np.linspace(0, 2 * np.pi, 100, endpoint=False)
    xy = np.column_stack([60 + 40 * np.cos(t), 60 - 25 * np.sin(t)])
    dist, _ = inner_distances(xy)  # exact polygon geometry
    np.testing.assert_allclose(dist, _euclid(xy), atol=1e-9)
    mask = shapes.polygon_mask(xy, (120, 120))
    sampled = contour(mask)
    dist, _ = inner_distances(sampled, mask)  # Ling's pixel test on a raster
    np.testing.assert_allclose(dist, _euclid(sampled), rtol=0.01, atol=0.5)


def test_inner_distance_goes_round_a_concavity(shapes):
    mask = shapes.u_shape()
    xy = contour(mask)
    dist, direction = inner_distances(xy, mask)
    # The inner top corners of the two arms: 60 px apart across the gap,
    # about 100 + 100 + 60 px apart through the shape (down, across, up).
    a = np.argmin(np.hypot(xy[:, 0] - 69, xy[:, 1] - 30))
    b = np.argmin(np.hypot(xy[:, 0] - 130, xy[:, 1] - 30))
    euclid = np.hypot(*(xy[a] - xy[b]))
    assert euclid == pytest.approx(60, abs=3)
    assert dist[a, b] > 3 * euclid
    assert dist[a, b] == pytest.approx(100 + 60 + 100, rel=0.1)
    assert (dist >= _euclid(xy) - 1e-9).all()
    np.testing.assert_allclose(dist, dist.T)
    # Leaving a for b, the path heads down its arm, not across the gap.
    assert np.sin(direction[a, b]) > 0.9
    same, _ = inner_distances(xy, mask.astype(np.uint8) * 255)
    np.testing.assert_allclose(same, dist)


def test_clockwise_contour_is_reversed(shapes):
    xy = shapes.radial(30)
    d = descriptor(xy[::-1])
    assert signed_area(d.contour) < 0
    np.testing.assert_allclose(d.contour, xy)


@pytest.mark.parametrize("kind", ["idsc", "sc"])
def test_soft_bins_spread_each_point_over_neighbouring_bins(shapes, kind):
    xy = shapes.radial(60)
    hard = descriptor(xy, kind=kind)
    soft = descriptor(xy, kind=kind, soft=True)
    np.testing.assert_allclose(soft.histograms.sum(axis=1), 1.0)
    np.testing.assert_allclose(soft.reflected.sum(axis=1), 1.0)
    assert (soft.histograms >= 0).all()
    # More bins are touched, and each hard bin's mass stays mostly near it.
    assert (soft.histograms > 0).sum() > 1.5 * (hard.histograms > 0).sum()
    assert np.abs(soft.histograms - hard.histograms).sum(axis=1).mean() < 1.2
    # Invariances hold: a rotated, shifted copy and the mirror image match.
    t = 0.7
    rot = xy @ np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]]).T * 1.3 + 40
    turned = descriptor(np.roll(rot, 17, axis=0), kind=kind, soft=True)
    assert (
        match(soft, turned).distance
        < 0.05
        * match(
            soft, descriptor(shapes.radial(60)[::-1][:, ::-1] * [1, 0.5], kind=kind, soft=True)
        ).distance
    )
    mirror = descriptor(xy * [-1, 1], kind=kind, soft=True)
    assert match(soft, mirror, mirror=True).distance == pytest.approx(0.0, abs=1e-4)


def test_mirrored_descriptor_equals_descriptor_of_mirror_image(shapes):
    xy = shapes.radial(60)
    d = descriptor(xy)
    reflected = descriptor(xy * [-1, 1])  # reversed to counter-clockwise inside
    m = d.mirrored()
    np.testing.assert_allclose(m.contour, reflected.contour)
    np.testing.assert_allclose(m.histograms, reflected.histograms)
    np.testing.assert_allclose(np.cos(m.tangents - reflected.tangents), 1.0)


@pytest.mark.parametrize(
    "bad, message",
    [
        (np.zeros((2, 2)), "at least 3"),
        (np.zeros((5, 3)), r"\(M, 2\)"),
        (np.array([[0, 0], [1, 1], [2, 2], [3, 3.0]]), "degenerate"),
        (np.array([[0, 0], [1, 0], [np.nan, 1.0]]), "NaN"),
        ("abc", r"\(M, 2\)"),
    ],
)
def test_bad_contours(bad, message):
    with pytest.raises(InputError, match=message):
        descriptor(bad)


def test_contour_off_the_mask(shapes):
    mask = shapes.u_shape()
    with pytest.raises(InputError, match="does not lie on the mask"):
        descriptor(contour(mask) + 500, mask)


@pytest.mark.parametrize(
    "kwargs",
    [{"kind": "hog"}, {"n_dist": 0}, {"n_theta": 2.5}, {"log_base": 1.0}, {"soft": "yes"}],
)
def test_bad_arguments(shapes, kwargs):
    with pytest.raises(InputError):
        descriptor(shapes.radial(20), **kwargs)


def test_a_shape_with_straight_axis_aligned_edges_matches_its_mirror_image_both_ways():
    # An L of straight, axis-aligned edges: the directions to neighbours lie
    # exactly on the tangent, where Ling's angle bins have their edges.
    corners = np.array([[0, 0], [60, 0], [60, 20], [20, 20], [20, 80], [0, 80]], float)
    pts = []
    for a, b in zip(corners, np.roll(corners, -1, axis=0), strict=True):
        n = int(np.linalg.norm(b - a) / 4)
        pts += [a + (b - a) * t for t in np.arange(n) / n]
    xy = np.array(pts)
    d = descriptor(xy)
    f = descriptor(xy * np.array([-1.0, 1.0]))
    assert match(d, f, mirror=True).distance < 0.05
    assert match(f, d, mirror=True).distance < 0.05
