"""Dense correspondence and colour stabilisation (paper section 6.2, eq. 10)."""

import warnings

import numpy as np
import pytest

import sketchsoup_nb.datasets as datasets
from sketchsoup_nb.collection._appearance import (
    chroma_affine,
    from_lab,
    membrane_field,
    mix_lab,
    to_lab,
    transfer_colour,
)
from sketchsoup_nb.collection._sequence import Sequence
from sketchsoup_nb.errors import InputError


def _image():
    data = datasets.synthetic_silhouettes(1, "fish", seed=5, size=96)
    return data.images[0], data.masks[0]


def _pixels(mask):
    ys, xs = np.nonzero(mask)
    return np.column_stack([xs, ys]).astype(float)


def test_colour_transfer_maps_an_image_to_itself_unchanged():
    image, mask = _image()
    xy = _pixels(mask)
    out = transfer_colour(image, image, xy, xy, source_mask=mask, target_mask=mask)
    assert np.abs(out.astype(int) - image).max() <= 1


def test_colour_transfer_undoes_a_known_affine_colour_change():
    image, mask = _image()
    lab = to_lab(image)
    changed = lab.copy()
    a0 = np.array([[0.8, 0.15, 6.0], [-0.1, 0.9, -5.0]])
    changed[mask, 1:] = lab[mask, 1:] @ a0[:, :2].T + a0[:, 2]
    changed[mask, 0] = 0.9 * lab[mask, 0] + 4.0
    target = image.copy()
    target[mask] = from_lab(changed)[mask]
    xy = _pixels(mask)
    back = transfer_colour(image, target, xy, xy, source_mask=mask, target_mask=mask)
    err = np.abs(to_lab(back)[mask] - lab[mask])
    assert err[:, 1:].mean() < 1.0 and err[:, 0].mean() < 1.0
    assert np.abs(to_lab(target)[mask] - lab[mask])[:, 1:].mean() > 4.0


def test_chroma_affine_is_exact_and_checks_its_input():
    rng = np.random.default_rng(0)
    vt = rng.normal(size=(50, 2)) * 20
    a0 = np.array([[1.1, -0.2, 3.0], [0.3, 0.7, -1.0]])
    np.testing.assert_allclose(chroma_affine(vt @ a0[:, :2].T + a0[:, 2], vt), a0, atol=1e-10)
    with pytest.raises(InputError, match="at least 3"):
        chroma_affine(vt[:2], vt[:2])


def test_membrane_field_spreads_a_constant_displacement_everywhere():
    t = np.linspace(0, 2 * np.pi, 50, endpoint=False)
    ring = np.column_stack([50 + 30 * np.cos(t), 40 + 20 * np.sin(t)])
    field = membrane_field((80, 100), ring, ring + [3.0, -2.0], size=40)
    pts = np.array([[50.0, 40.0], [10.0, 10.0], [99.0, 79.0]])
    np.testing.assert_allclose(field(pts) - pts, [[3.0, -2.0]] * 3, atol=1e-9)


def test_stabilise_colour_lowers_the_chroma_jumps():
    data = datasets.synthetic_silhouettes(5, "leaf", seed=6, size=112, dims=1)
    seq = Sequence.from_images(data.images, M=60).align()
    out = seq.stabilise_colour()
    assert out.chroma_jumps().mean() < 0.7 * seq.chroma_jumps().mean()
    for k in (0, -1):
        np.testing.assert_array_equal(out.images[k], seq.images[k])
    # The backgrounds stay as they were.
    for before, after, m in zip(seq.images, out.images, out.masks, strict=True):
        np.testing.assert_array_equal(before[~m], after[~m])


def test_lch_mix_keeps_the_chroma_of_complementary_colours():
    rng = np.random.default_rng(4)
    a = np.column_stack([rng.uniform(20, 80, 200), rng.uniform(-60, 60, (200, 2))])
    b = np.column_stack([rng.uniform(20, 80, 200), -a[:, 1:] * rng.uniform(0.5, 1.5, (200, 1))])
    ca, cb = np.hypot(*a[:, 1:].T), np.hypot(*b[:, 1:].T)
    for w in np.linspace(0, 1, 11):
        mix = mix_lab(a, b, w)
        chroma = np.hypot(*mix[:, 1:].T)
        assert (chroma >= np.minimum(ca, cb) - 1e-3).all()
        np.testing.assert_allclose(mix[:, 0], (1 - w) * a[:, 0] + w * b[:, 0], atol=1e-3)
    np.testing.assert_allclose(mix_lab(a, b, 0.0), a, atol=1e-3)
    np.testing.assert_allclose(mix_lab(a, b, 1.0), b, atol=1e-3)
    # The hue turns along the shorter arc: 350 deg to 10 deg passes through 0.
    h = np.radians([350.0, 10.0])
    mid = mix_lab(
        [50, 40 * np.cos(h[0]), 40 * np.sin(h[0])], [50, 40 * np.cos(h[1]), 40 * np.sin(h[1])], 0.5
    )
    assert mid[1] > 39.9 and abs(mid[2]) < 1e-3
    # A near-grey pixel mixed with a brown one takes the brown's hue rather
    # than turning through green or magenta, which neither has.
    grey = [50, 3 * np.cos(np.radians(250)), 3 * np.sin(np.radians(250))]
    brown = [50, 30 * np.cos(np.radians(60)), 30 * np.sin(np.radians(60))]
    for w in (0.5, 0.75, 0.9):
        mix = mix_lab(grey, brown, w)
        assert abs(np.degrees(np.arctan2(mix[2], mix[1])) - 60) < 30


def _flat_sequence(colours):
    data = datasets.synthetic_silhouettes(len(colours), "fish", seed=2, size=96, dims=1)
    rng = np.random.default_rng(0)
    images = []
    for m, c in zip(data.masks, colours, strict=True):
        im = np.full(m.shape + (3,), 255, np.uint8)
        # A little texture: flat two-colour images would be taken as binary masks.
        im[m] = np.clip(np.asarray(c) + rng.normal(0, 6, (int(m.sum()), 3)), 0, 255)
        images.append(im)
    return Sequence.from_images(images, M=60).align()


def test_stabilised_colours_do_not_grey_out_between_complementary_ends():
    seq = _flat_sequence([(40, 70, 200), (120, 120, 120), (120, 120, 120), (170, 120, 30)])
    out = seq.stabilise_colour()

    def chroma(k):
        return float(np.hypot(*to_lab(out.images[k])[out.masks[k]][:, 1:].mean(0)))

    ends = min(chroma(0), chroma(-1))
    assert all(chroma(k) >= ends - 1.0 for k in (1, 2))


def _hue(lab):
    return float(np.degrees(np.arctan2(lab[..., 2], lab[..., 1]))) % 360


def test_between_nearly_opposite_hues_the_mix_turns_the_way_the_image_goes():
    # Issue 17, item 7: a blue-to-brown fish path through green came out pink and
    # magenta: blue (283 deg) to brown (101 deg) is 178 deg one way, 182 the other.
    blue = [40, 40 * np.cos(np.radians(283)), 40 * np.sin(np.radians(283))]
    brown = [45, 40 * np.cos(np.radians(101)), 40 * np.sin(np.radians(101))]
    green = [50, 40 * np.cos(np.radians(190)), 40 * np.sin(np.radians(190))]
    assert not 101 < _hue(mix_lab(blue, brown, 0.5)) < 283  # the shorter arc: magenta
    mid = mix_lab(blue, brown, 0.5, via=green)
    assert 150 < _hue(mid) < 230  # through green, where the image is
    # Close hues never loop round the circle for a via on the far side,
    # and a near-grey via says nothing.
    a, b = ([50, 40 * np.cos(np.radians(h)), 40 * np.sin(np.radians(h))] for h in (80, 100))
    assert abs(_hue(mix_lab(a, b, 0.5, via=green)) - 90) < 1
    grey = [50, 2.0, 1.0]
    np.testing.assert_allclose(mix_lab(blue, brown, 0.5, via=grey), mix_lab(blue, brown, 0.5))


def test_a_blue_green_brown_sequence_stays_green_in_the_middle():
    seq = _flat_sequence([(40, 90, 200), (40, 140, 120), (60, 150, 50), (150, 110, 40)])
    out = seq.stabilise_colour()
    for k in (1, 2):
        hue = _hue(to_lab(out.images[k])[out.masks[k]].mean(0))
        assert 120 < hue < 290, (k, hue)  # blue, cyan or green, not magenta, red or orange


def test_colour_stabilisation_of_binary_masks_is_skipped_with_a_note():
    data = datasets.synthetic_silhouettes(4, "bottle", seed=7, size=96, dims=1)
    seq = Sequence.from_images(data.masks, M=60)
    assert seq.binary
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out = seq.stabilise_colour()
    assert any("binary masks" in note for note in out.notes)
    assert "colour" in out.stages
    for a, b in zip(seq.images, out.images, strict=True):
        np.testing.assert_array_equal(a, b)
