"""Global similarity alignment of a sequence (paper section 5.2, eq. 9)."""

import cv2
import numpy as np
import pytest

from sketchsoup_nb.collection._align import align_similarities, chained_similarities
from sketchsoup_nb.collection._sequence import Sequence, trajectory_energy
from sketchsoup_nb.errors import InputError
from sketchsoup_nb.shape import apply_similarity


def _similarity(angle, scale, tx, ty):
    c, s = scale * np.cos(angle), scale * np.sin(angle)
    return np.array([[c, -s, tx], [s, c, ty]])


def _compose(outer, inner):
    return np.hstack(
        [outer[:, :2] @ inner[:, :2], (outer[:, :2] @ inner[:, 2] + outer[:, 2])[:, None]]
    )


def _blob(m=60):
    t = np.linspace(0, 2 * np.pi, m, endpoint=False)
    r = 40 + 12 * np.cos(3 * t) + 5 * np.sin(5 * t)
    return np.column_stack([r * np.cos(t), 0.7 * r * np.sin(t)])


def _known(n, seed):
    rng = np.random.default_rng(seed)
    return [
        _similarity(rng.uniform(-1, 1), rng.uniform(0.7, 1.4), *rng.uniform(60, 160, 2))
        for _ in range(n)
    ]


@pytest.mark.parametrize("n", [2, 3, 7])
def test_one_shape_under_similarities_is_recovered_up_to_the_gauge(n):
    base = _blob()
    known = _known(n, seed=n)
    shapes = np.stack([apply_similarity(t, base) for t in known])
    out = align_similarities(shapes, shapes[1:], shapes[:-1])
    # out[k] o known[k] is the same similarity for every k: the global gauge.
    gauge = np.stack([_compose(o, t) for o, t in zip(out, known, strict=True)])
    np.testing.assert_allclose(gauge, np.broadcast_to(gauge[0], gauge.shape), atol=1e-9)
    moved = np.stack([apply_similarity(o, s) for o, s in zip(out, shapes, strict=True)])
    if n > 2:
        assert trajectory_energy(moved[:-2], moved[1:-1], moved[2:], lam=4.0) < 1e-15
    # The gauge keeps the images near where they were, not shrunk to a point.
    scale = np.sqrt(abs(np.linalg.det(gauge[0][:, :2])))
    assert 0.6 < scale < 1.6


def test_alignment_lowers_the_energy_of_noisy_trajectories():
    rng = np.random.default_rng(3)
    base = _blob()
    n = 8
    known = _known(n, seed=11)
    shapes = np.stack([apply_similarity(t, base + rng.normal(0, 2.0, base.shape)) for t in known])
    out = align_similarities(shapes, shapes[1:], shapes[:-1])
    moved = np.stack([apply_similarity(o, s) for o, s in zip(out, shapes, strict=True)])
    before = trajectory_energy(shapes[:-2], shapes[1:-1], shapes[2:], lam=4.0)
    after = trajectory_energy(moved[:-2], moved[1:-1], moved[2:], lam=4.0)
    assert after < 0.01 * before
    # Eq. 9's optimum is no worse than its initial configuration.
    init = chained_similarities(shapes, shapes[:-1])
    start = np.stack([apply_similarity(o, s) for o, s in zip(init, shapes, strict=True)])
    assert after <= trajectory_energy(start[:-2], start[1:-1], start[2:], lam=4.0) + 1e-9


def test_bad_alignment_input():
    shapes = np.stack([_blob()] * 3)
    with pytest.raises(InputError, match="N >= 2"):
        align_similarities(shapes[:1], shapes[:0], shapes[:0])
    with pytest.raises(InputError, match="forward and backward"):
        align_similarities(shapes, shapes, shapes)
    with pytest.raises(InputError, match="gamma must be > 0"):
        align_similarities(shapes, shapes[1:], shapes[:-1], gamma=0.0)
    bad = shapes.copy()
    bad[1, 3, 0] = np.nan
    with pytest.raises(InputError, match="NaN"):
        align_similarities(bad, shapes[1:], shapes[:-1])


def test_sequence_of_one_image_under_known_similarities():
    mask = np.zeros((200, 200), np.uint8)
    pts = (apply_similarity(_similarity(0, 1.2, 100, 100), _blob(200))).astype(np.int32)
    cv2.fillPoly(mask, [pts], 255)
    known = [
        _similarity(a, s, 0, 0) for a, s in [(0.0, 1.0), (0.5, 0.8), (-0.4, 1.15), (0.9, 0.9)]
    ]
    images = []
    for t in known:
        # Rotate and scale about the centre, then shift a little.
        m = cv2.getRotationMatrix2D(
            (100, 100), -np.degrees(np.arctan2(t[1, 0], t[0, 0])), np.hypot(*t[:, 0])
        )
        m[:, 2] += np.random.default_rng(len(images)).uniform(-15, 15, 2)
        images.append(cv2.warpAffine(mask, m, (200, 200), flags=cv2.INTER_LINEAR) > 127)
    seq = Sequence.from_images(images, M=60)
    aligned = seq.align()
    assert aligned.energy() < 0.02 * seq.energy()
    # Every aligned image shows the same shape in the same place: masks agree.
    masks = aligned.masks
    for m in masks[1:]:
        overlap = (m & masks[0]).sum() / (m | masks[0]).sum()
        assert overlap > 0.95
