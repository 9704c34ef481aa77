"""The frame measures of issue 15 on generated frames with known answers."""

import cv2
import numpy as np
import pytest

import sketchsoup_nb.datasets as datasets
from sketchsoup_nb.collection import (
    Sequence,
    chroma_magnitudes,
    enclosed_background,
    frame_masks,
    popping,
)
from sketchsoup_nb.errors import InputError
from sketchsoup_nb.shape import foreground_mask

H, W = 64, 96


def _disc(cx, cy, r, shape=(H, W)):
    yy, xx = np.mgrid[: shape[0], : shape[1]]
    return (xx - cx) ** 2 + (yy - cy) ** 2 <= r * r


def _paint(mask, colour=(40, 90, 200), background=(255, 255, 255)):
    img = np.empty((*mask.shape, 3), np.uint8)
    img[:] = background
    img[mask] = colour
    return img


# ------------------------------------------------------------------ frame_masks


def test_frame_masks_on_white_are_the_sequences_own_masks():
    body = _disc(40, 30, 14) | _disc(60, 34, 9)
    img = _paint(body)
    img[body] = np.clip(img[body].astype(int) + np.arange(body.sum())[:, None] % 30, 0, 255)
    (got,) = frame_masks([img], (255, 255, 255))
    np.testing.assert_array_equal(got, foreground_mask(img))
    np.testing.assert_array_equal(got, body)


def test_frame_masks_follow_each_frames_background():
    body = _disc(48, 32, 12)
    grey = _paint(body, colour=(200, 30, 30), background=(120, 120, 120))
    black = _paint(body, colour=(255, 255, 255), background=(0, 0, 0))
    blank = np.full((H, W, 3), 120, np.uint8)
    masks = frame_masks([grey, black, blank], [(120, 120, 120), (0, 0, 0), (120, 120, 120)])
    np.testing.assert_array_equal(masks[0], body)
    np.testing.assert_array_equal(masks[1], body)
    assert not masks[2].any()  # nothing but background: an empty silhouette


def test_frame_masks_count_faint_pixels_as_background_as_the_images_rule_does():
    body = _disc(48, 32, 12)
    img = _paint(body, background=(250, 250, 250))
    img[2:6, 2:6] = 243  # within 5 % of the background: not the object
    img[8:10, 8:10] = 225  # beyond it: a speck of object
    (got,) = frame_masks([img], (250, 250, 250))
    assert got[body].all()
    assert not got[2:6, 2:6].any()
    assert got[8:10, 8:10].all()
    assert got.sum() == body.sum() + 4


def test_frame_masks_measure_a_sequences_images_as_it_found_them():
    data = datasets.synthetic_silhouettes(3, "fish", seed=2, size=96, dims=1)
    seq = Sequence.from_images(data.images, M=40)
    got = frame_masks(seq.images, seq.backgrounds)
    for g, m in zip(got, seq.masks, strict=True):
        np.testing.assert_array_equal(g, m)


def test_frame_masks_refuse_bad_backgrounds():
    img = _paint(_disc(48, 32, 12))
    with pytest.raises(InputError, match="one per frame"):
        frame_masks([img, img], [(255, 255, 255)] * 3)
    with pytest.raises(InputError, match="RGB"):
        frame_masks([img[:, :, 0]], (255, 255, 255))


# ---------------------------------------------------------------------- popping


def _morph_masks(n_images, steps, *, pop):
    """A disc gliding right; with ``pop`` a leg appears only at each sequence image."""
    masks = []
    for j in range((n_images - 1) * steps + 1):
        m = _disc(20 + j, 30, 12, shape=(H, 160))
        if pop and j % steps == 0:
            m[30:62, 16 + j : 24 + j] = True
        masks.append(m)
    return masks


def test_an_evenly_moving_morph_stays_near_one():
    worst, ratios = popping(_morph_masks(4, 8, pop=False), 8)
    assert ratios.shape == (24,)
    assert worst < 1.3
    assert np.all(ratios > 0.7)


def test_a_morph_that_pops_at_the_sequence_images_scores_high_there():
    worst, ratios = popping(_morph_masks(4, 8, pop=True), 8)
    assert worst > 3.0
    high = np.flatnonzero(ratios > 2.0)
    # Only the changes into and out of a sequence image pop: j = 8k - 1 or 8k.
    assert set(high.tolist()) <= {j for k in range(4) for j in (8 * k - 1, 8 * k)}
    assert {0, 23} <= set(high.tolist())
    # Inside a pair, away from the images, the morph is as even as the other.
    assert np.all(np.abs(ratios[2:6] - 1) < 0.3)


def test_the_change_is_xor_over_the_mean_area():
    a = np.zeros((10, 10), bool)
    a[:, :4] = True  # 40 px
    b = np.zeros((10, 10), bool)
    b[:, :6] = True  # 60 px, 20 px differ: 20 / 50 = 0.4
    c = np.zeros((10, 10), bool)
    c[:, :7] = True  # 70 px, 10 px differ: 10 / 65
    worst, ratios = popping([a, b, c], 2)
    median = np.median([0.4, 10 / 65])
    np.testing.assert_allclose(ratios, [0.4 / median, (10 / 65) / median])
    assert worst == pytest.approx(0.4 / median)


def test_a_morph_of_an_image_to_itself_is_perfectly_even():
    m = _disc(48, 32, 12)
    worst, ratios = popping([m] * 9, 4)
    assert worst == 1.0
    np.testing.assert_array_equal(ratios, np.ones(8))


def test_a_still_pair_is_compared_with_the_motion_of_the_whole_morph():
    moving = _morph_masks(2, 4, pop=False)  # pair 0 moves evenly
    still = [moving[-1]] * 4  # pair 1 does not move at all
    worst, ratios = popping(moving + still, 4)
    np.testing.assert_array_equal(ratios[4:], 0.0)  # no change over a moving morph's median
    assert worst < 1.3
    # A jump out of a morph where nothing else moves is a pop of any size.
    m = _disc(48, 32, 12)
    jumped = np.roll(m, 1, axis=1)
    worst, ratios = popping([m, m, m, jumped], 3)
    assert worst == np.inf
    assert ratios.tolist() == [1.0, 1.0, np.inf]


def test_popping_refuses_a_frame_count_that_is_not_a_morph():
    m = _disc(48, 32, 12)
    with pytest.raises(InputError, match="steps"):
        popping([m] * 8, 4)
    with pytest.raises(InputError, match="steps"):
        popping([m], 1)


# ---------------------------------------------------------- enclosed_background


def test_a_disc_with_a_hole_encloses_the_hole():
    disc = _disc(48, 32, 20)
    hole = _disc(48, 32, 6)
    body = disc & ~hole
    assert enclosed_background(body) == pytest.approx(hole.sum() / body.sum())
    assert enclosed_background(disc) == 0.0


def test_background_open_to_the_border_is_not_enclosed():
    body = _disc(48, 32, 20) & ~_disc(48, 32, 6)
    c_shape = body.copy()
    c_shape[29:36, 48:] = False  # a channel from the hole out past the disc
    assert enclosed_background(c_shape) == 0.0
    # A notch reaching the image border (the body touches it) does not enclose either.
    edge = _disc(48, 0, 20)
    edge[0:5, 44:52] = False
    assert enclosed_background(edge) == 0.0


def test_two_holes_add_up_and_an_empty_mask_encloses_nothing():
    body = np.zeros((H, W), bool)
    body[10:50, 10:80] = True  # 2800 px
    body[20:25, 20:30] = False  # 50 px hole
    body[30:40, 50:60] = False  # 100 px hole
    assert enclosed_background(body) == pytest.approx(150 / (2800 - 150))
    assert enclosed_background(np.zeros((H, W), bool)) == 0.0


def test_a_diagonal_gap_closes_a_hole():
    # A hole whose only way out is a diagonal step between two object pixels
    # is enclosed by the 8-connected outline.
    body = np.zeros((9, 9), bool)
    body[2:7, 2:7] = True
    body[4, 4] = False
    body[3, 3] = False  # a diagonal pair of holes: still enclosed
    assert enclosed_background(body) == pytest.approx(2 / 23)


# ------------------------------------------------------------ chroma_magnitudes


def _lab_chroma(rgb):
    lab = cv2.cvtColor(np.array([[rgb]], np.float32) / 255, cv2.COLOR_RGB2Lab)[0, 0]
    return float(np.hypot(lab[1], lab[2]))


def test_chroma_of_a_flat_object_is_its_colours():
    body = _disc(48, 32, 12)
    frames = [_paint(body, colour=c) for c in ((30, 60, 220), (150, 100, 40), (128, 128, 128))]
    got = chroma_magnitudes(frames, [body] * 3)
    np.testing.assert_allclose(got[:2], [_lab_chroma((30, 60, 220)), _lab_chroma((150, 100, 40))])
    assert got[0] > 50
    assert got[2] < 1e-3


def test_chroma_is_a_mean_of_magnitudes_not_the_magnitude_of_a_mean():
    body = np.zeros((H, W), bool)
    body[10:50, 10:80] = True
    img = _paint(body, colour=(220, 40, 40))
    img[10:50, 45:80] = (40, 40, 220)  # half red, half blue
    (got,) = chroma_magnitudes([img], [body])
    want = 0.5 * (_lab_chroma((220, 40, 40)) + _lab_chroma((40, 40, 220)))
    assert got == pytest.approx(want, rel=1e-4)


def test_a_linear_blend_of_complementary_colours_dips_in_chroma():
    body = _disc(48, 32, 12)
    blue, brown = np.array([40, 80, 200.0]), np.array([170, 110, 40.0])
    frames = [_paint(body, colour=np.rint((1 - t) * blue + t * brown)) for t in (0, 0.5, 1)]
    ends, middle = (
        chroma_magnitudes(frames, [body] * 3)[[0, 2]],
        chroma_magnitudes(frames, [body] * 3)[1],
    )
    assert middle < min(ends) - 20  # the greying issue 15 measures


def test_chroma_of_an_empty_mask_is_nan_and_counts_must_match():
    img = _paint(_disc(48, 32, 12))
    got = chroma_magnitudes([img], [np.zeros((H, W), bool)])
    assert np.isnan(got[0])
    with pytest.raises(InputError, match="masks"):
        chroma_magnitudes([img, img], [np.ones((H, W), bool)])
