"""Sketch pre-processing (paper section 3.1): hatching removal, centre lines, samples."""

import cv2
import numpy as np
import pytest
from scipy.spatial import cKDTree

import sketchsoup_nb as ss
from sketchsoup_nb.errors import InputError, RegistrationError
from sketchsoup_nb.sketch import (
    Media,
    Preprocessed,
    centerlines,
    preprocess,
    remove_hatching,
    sample_points,
)
from sketchsoup_nb.sketch._preprocess import PAPER_SIZE, scale_of


def _canvas(h=120, w=160):
    return np.ones((h, w), np.float32)


_CORNERS = [(30, 25), (130, 25), (130, 95), (30, 95)]


def _drawing():
    """A box with a diagonal, strokes 3 px wide: the truth is known exactly."""
    img = _canvas()
    cv2.rectangle(img, (30, 25), (130, 95), 0.0, 3)
    cv2.line(img, (30, 25), (130, 95), 0.0, 3)
    return img


def _stroke_points(step=0.5):
    c = _CORNERS
    segments = list(zip(c, c[1:] + c[:1], strict=True)) + [(c[0], c[2])]
    pts = []
    for a, b in segments:
        a, b = np.asarray(a, float), np.asarray(b, float)
        t = np.arange(0.0, 1.0, step / np.hypot(*(b - a)))[:, None]
        pts.append(a + t * (b - a))
    return np.concatenate(pts)


@pytest.mark.parametrize("kind", ["mug", "car", "lamp"])
def test_preprocess_finds_the_strokes_of_a_generated_sketch(kind):
    """Samples sit on the drawn edges (within 3 px: strokes wobble and
    overshoot) and every drawn edge has a sample within two grid cells."""
    data = ss.datasets.synthetic_sketches(kind, views=2, seed=3, size=192, hatching=False)
    pre = preprocess(data.images[0])
    assert isinstance(pre, Preprocessed)
    truth = data.points2d(0)[data.visible[0]]
    to_truth, _ = cKDTree(truth).query(pre.samples)
    to_sample, _ = cKDTree(pre.samples).query(truth)
    cell = max(3.0, 10.0 * scale_of(data.images[0].shape))
    assert np.mean(to_truth < 3.0) > 0.98
    assert np.mean(to_sample < 2 * cell) > 0.99
    assert pre.samples.dtype == np.float32 and pre.is_junction.shape == (len(pre.samples),)
    # Some samples are Harris junctions (where edges meet); they lie on the edges too.
    assert pre.is_junction.any()
    for name in ("image", "filtered", "ink", "centerline"):
        assert getattr(pre, name).shape == data.images[0].shape
    # Dark pen on white paper is the paper's medium: normalised, it is unchanged.
    assert isinstance(pre.media, Media) and pre.media.ink_contrast > 0.6
    np.testing.assert_allclose(pre.media.image, data.images[0], atol=1e-6)


def test_samples_are_on_the_strokes_one_cell_apart():
    pre = preprocess(_drawing())
    d, _ = cKDTree(_stroke_points()).query(pre.samples)
    # On the sub-pixel ridge; near the corners the blurred strokes round off
    # (and the diagonal merges with them), which moves the ridge by up to 2.5 px.
    near_corner, _ = cKDTree(_CORNERS).query(pre.samples)
    assert d[near_corner > 16].max() < 0.75 and d.max() < 3.0
    # Every stroke is sampled about once per cell (10 px at 500 px).
    cell = max(3.0, 10.0 * scale_of(pre.image.shape))
    gaps, _ = cKDTree(pre.samples).query(_stroke_points())
    assert gaps.max() < 1.5 * cell


def test_remove_hatching_blurs_hatching_but_keeps_long_strokes():
    """At the paper's scale (500 px), 1 px hatching 3 px apart becomes an even
    grey with no centre lines, while a long stroke stays black and traced."""
    img = _canvas(300, 500)
    cv2.line(img, (50, 50), (450, 50), 0.0, 3)
    for x in range(100, 400, 3):
        cv2.line(img, (x, 120), (x, 260), 0.0, 1)
    out = remove_hatching(img)
    assert out.dtype == np.float32 and out.shape == img.shape
    assert out.min() >= 0.0 and out.max() <= 1.0
    hatched = np.s_[140:240, 150:350]
    assert out[45:56, 100:400].min() < 0.05
    assert np.ptp(img[hatched]) == 1.0 and np.ptp(out[hatched]) < 0.05
    assert centerlines(img)[1][hatched].sum() > 5000
    assert centerlines(out)[1][hatched].sum() == 0
    assert centerlines(out)[1][40:60, 100:400].sum() == 300


@pytest.mark.parametrize("width", [1, 2, 3])
def test_centerline_of_a_straight_stroke_is_its_axis(width):
    img = _canvas(60, 80)
    cv2.line(img, (10, 30), (70, 30), 0.0, width)
    ink, line, points, normals = centerlines(img)
    assert ink.dtype == np.float32 and line.dtype == bool
    ys, xs = np.nonzero(line)
    inner = (xs > 15) & (xs < 65)
    assert inner.sum() >= 45
    # One pixel thin, on the axis, sub-pixel points on it and normals across it.
    assert set(ys[inner]) <= {29, 30, 31}
    assert np.bincount(xs[inner]).max() <= 2
    np.testing.assert_allclose(points[inner, 1], 30.0, atol=0.5)
    np.testing.assert_allclose(np.abs(normals[inner, 1]), 1.0, atol=0.05)
    assert len(points) == len(normals) == line.sum()


def test_sample_points_takes_one_sample_per_occupied_cell():
    img = _drawing()
    ink, line, _, _ = centerlines(img)
    samples, is_junction, pick = sample_points(ink, line, cell=10.0)
    c = max(3.0, 10.0 * scale_of(line.shape))
    ys, xs = np.nonzero(line)
    cells = set(zip((xs / c).astype(int), (ys / c).astype(int), strict=True))
    got = [(int(x / c), int(y / c)) for x, y in samples]
    assert len(got) == len(set(got)) == len(cells) and set(got) == cells
    np.testing.assert_array_equal(samples, np.stack([xs[pick], ys[pick]], 1))
    assert is_junction.dtype == bool and pick.dtype == np.int64
    empty = sample_points(ink, np.zeros_like(line))
    assert [a.shape for a in empty] == [(0, 2), (0,), (0,)]


def test_a_blank_or_tiny_sketch_cannot_be_meshed():
    with pytest.raises(RegistrationError, match="only 0 point samples .*ink contrast 0.00"):
        preprocess(_canvas())
    dot = _canvas()
    cv2.circle(dot, (50, 50), 1, 0.0, -1)
    with pytest.raises(RegistrationError, match="the dot has only 1 point samples") as err:
        preprocess(dot, name="the dot")
    assert "ink contrast 1.00 against the paper, stroke width" in str(err.value)
    assert "draw more or longer strokes" in str(err.value)


def test_cell_is_checked():
    with pytest.raises(InputError, match="cell"):
        preprocess(_drawing(), cell=0.5)


def test_lengths_scale_with_the_image():
    assert PAPER_SIZE == 500.0
    assert scale_of((500, 250)) == 1.0 and scale_of((100, 1000)) == 2.0
