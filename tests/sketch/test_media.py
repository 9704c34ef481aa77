"""Media normalisation before section 3.1: pencil, soft strokes, grey paper, JPEG, colour."""

import cv2
import numpy as np
import pytest
from scipy.spatial import cKDTree

import sketchsoup_nb as ss
from sketchsoup_nb.errors import InputError, RegistrationError
from sketchsoup_nb.sketch import Media, normalise_media, preprocess
from sketchsoup_nb.sketch._media import PAPER_INK_CONTRAST


@pytest.fixture(scope="module")
def car():
    """A generated sketch without hatching: section 3.1 removes hatching only
    in part at 256 px, and which hatch lines survive is no question of media."""
    return ss.datasets.synthetic_sketches("car", views=2, seed=2, size=256, hatching=False).images[
        0
    ]


def _lighten(img, k):
    """Ink at ``k`` of its darkness, as a light pencil would give it."""
    return (1.0 - k * (1.0 - img)).astype(np.float32)


def _shaded(img, seed=0, noise=0.02):
    """A photographed page: grey, lit from one side, with sensor noise."""
    h, w = img.shape
    y, x = np.mgrid[0:h, 0:w] / max(h, w)
    light = 0.85 - 0.25 * x + 0.1 * y - 0.15 * ((x - 0.3) ** 2 + (y - 0.6) ** 2)
    grain = np.random.default_rng(seed).normal(0.0, noise, img.shape)
    return np.clip(img * light + grain, 0, 1).astype(np.float32)


def _jpeg(img, quality):
    ok, buf = cv2.imencode(".jpg", np.uint8(img * 255 + 0.5), [cv2.IMWRITE_JPEG_QUALITY, quality])
    assert ok
    return cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE).astype(np.float32) / 255


_VARIANTS = {
    "pencil 40 %": lambda im: _lighten(im, 0.4),
    "pencil 30 %": lambda im: _lighten(im, 0.3),
    "soft pencil": lambda im: cv2.GaussianBlur(_lighten(im, 0.3), (0, 0), 0.5),
    "grey paper": lambda im: _shaded(im),
    "grey paper, pencil": lambda im: _shaded(_lighten(im, 0.4), noise=0.03),
    "JPEG 50": lambda im: _jpeg(im, 50),
    "JPEG 70, pencil": lambda im: _jpeg(_lighten(im, 0.4), 70),
}


def _agree(a, b, tol=1.0):
    """Share of centre line ``a`` within ``tol`` px of centre line ``b``, both ways (the lower)."""
    pa, pb = np.argwhere(a), np.argwhere(b)
    da, _ = cKDTree(pb).query(pa)
    db, _ = cKDTree(pa).query(pb)
    return min(float((da <= tol).mean()), float((db <= tol).mean()))


def test_a_stroke_on_a_shaded_page_is_measured():
    """Contrast and width are those drawn; the shaded grey paper becomes white."""
    y, x = np.mgrid[0:160, 0:160] / 160.0
    paper = (0.75 + 0.15 * x - 0.1 * y).astype(np.float32)
    img = paper.copy()
    cv2.line(img, (20, 40), (140, 40), 0.0, 3)
    cv2.line(img, (30, 60), (120, 140), 0.0, 3)
    mask = img == 0.0
    img[mask] = paper[mask] * 0.6  # 40 % darker than its paper
    m = normalise_media(img)
    assert isinstance(m, Media)
    assert m.image.dtype == np.float32 and m.image.shape == img.shape
    assert m.ink_contrast == pytest.approx(0.4, abs=0.02)
    assert m.stroke_width == pytest.approx(3.0, abs=0.6)
    assert np.abs(m.paper[~mask] / paper[~mask] - 1).max() < 0.05
    assert np.percentile(m.image[~mask], 1) > 0.95
    # Lighter than the paper's medium: darkened to it, or to black if asked.
    assert np.median(m.image[mask]) == pytest.approx(1.0 - PAPER_INK_CONTRAST, abs=0.02)
    assert np.median(normalise_media(img, reference_contrast=1.0).image[mask]) < 0.05


def test_coloured_ink_on_tinted_paper_is_ink():
    """Blue pencil and red pen on cream paper: the same strokes as black on white."""
    img = np.ones((120, 120), np.float32)
    cv2.rectangle(img, (20, 20), (100, 90), 0.0, 2)
    ink = (1.0 - img)[..., None]
    cream = np.array([0.98, 0.95, 0.85], np.float32)
    for colour in [(0.35, 0.45, 0.95), (0.85, 0.1, 0.1)]:
        rgb = cream * (1 - 0.7 * ink) + cream * np.asarray(colour, np.float32) * 0.7 * ink
        m = normalise_media(rgb.astype(np.float32))
        assert m.ink_contrast > 0.3 and m.paper.shape == img.shape
        assert np.abs(m.image - img)[img == 1.0].max() < 0.05
        typical = max(m.ink_contrast, PAPER_INK_CONTRAST)
        assert 1.0 - np.median(m.image[img == 0.0]) == pytest.approx(typical, abs=0.02)
        pre = preprocess(rgb.astype(np.float32))
        np.testing.assert_array_equal(pre.centerline, preprocess(img).centerline)


@pytest.mark.parametrize("variant", sorted(_VARIANTS))
def test_other_media_give_the_same_centre_lines(car, variant):
    """Lighter, softer, grey-paper and JPEG versions: centre lines within 1 px
    of the as-drawn ones over 95 % of their length."""
    drawn = preprocess(car)
    other = preprocess(_VARIANTS[variant](car))
    assert _agree(drawn.centerline, other.centerline) > 0.95
    assert len(other.samples) > 0.9 * len(drawn.samples)


@pytest.mark.shared
@pytest.mark.parametrize("variant", ["1 px softening", "grey paper, pencil", "JPEG 70, pencil"])
def test_a_real_sketch_in_other_media(shared, variant):
    """A real shoe sketch: its thin strokes lie far apart, so even a 1 px soft
    pencil keeps them apart (on the generated sketches, with doubled strokes a
    pixel or two apart, 1 px merges some: 0.88 to 0.97 agree)."""
    path = shared("qmul_shoe_sketches", "shoes_test_003.png")
    shoe = ss.io.read_image(path, mode="grey")
    soft = {"1 px softening": lambda im: cv2.GaussianBlur(_lighten(im, 0.3), (0, 0), 1.0)}
    other = preprocess({**_VARIANTS, **soft}[variant](shoe))
    assert _agree(preprocess(shoe).centerline, other.centerline) > 0.98


def test_a_background_gradient_gives_the_samples_of_white_paper(car):
    y, x = np.mgrid[0 : car.shape[0], 0 : car.shape[1]] / car.shape[0]
    lit = (car * (0.95 - 0.3 * x - 0.15 * y)).astype(np.float32)
    white, shaded = preprocess(car), preprocess(lit)
    d, _ = cKDTree(white.samples).query(shaded.samples)
    assert abs(len(shaded.samples) - len(white.samples)) <= 0.02 * len(white.samples)
    assert np.mean(d < 0.5) > 0.95


def test_a_clean_black_sketch_is_left_as_it_is():
    img = np.ones((100, 100), np.float32)
    cv2.circle(img, (50, 50), 30, 0.0, 2)
    m = normalise_media(img)
    assert m.ink_contrast == 1.0 and m.noise == 0.0
    np.testing.assert_array_equal(m.image, img)
    assert preprocess(img).media.stroke_width == pytest.approx(2.5, abs=1.0)


@pytest.mark.parametrize(
    "page",
    [
        np.ones((128, 128), np.float32),
        np.full((128, 128), 0.8, np.float32),
        np.clip(np.random.default_rng(1).normal(0.8, 0.05, (128, 128)), 0, 1),
        np.random.default_rng(2).uniform(0, 1, (128, 128)),
    ],
    ids=["white", "grey", "grain", "noise"],
)
def test_an_empty_page_or_noise_is_refused_with_the_measures(page):
    with pytest.raises(RegistrationError) as err:
        preprocess(page.astype(np.float32), name="page 7")
    msg = str(err.value)
    assert msg.startswith("page 7 has only 0 point samples")
    assert "ink contrast 0.00 against the paper, stroke width 0.0 px, paper noise" in msg
    assert "blank or only noise" in msg


def test_options_are_checked():
    img = np.ones((40, 40), np.float32)
    with pytest.raises(InputError, match="paper_block"):
        normalise_media(img, paper_block=0.0)
    with pytest.raises(InputError, match="paper_percentile"):
        normalise_media(img, paper_percentile=10.0)
