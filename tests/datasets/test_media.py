"""A sketch as other media give it (issue 14): deterministic, in range, still legible."""

import numpy as np
import pytest

import sketchsoup_nb as ss
from sketchsoup_nb.datasets import COLOUR_MEDIA, MEDIA, media_variant
from sketchsoup_nb.errors import InputError


@pytest.fixture(scope="module")
def sketch():
    return ss.datasets.synthetic_sketches("car", views=2, seed=0, size=128).images[0]


def _grey(v):
    return v if v.ndim == 2 else v @ np.array([0.299, 0.587, 0.114], np.float32)


def _same_size(v, shape):
    """Nearest-neighbour resample of a grey variant to ``shape`` (for the scans)."""
    h, w = v.shape
    ys = ((np.arange(shape[0]) + 0.5) * h / shape[0]).astype(int)
    xs = ((np.arange(shape[1]) + 0.5) * w / shape[1]).astype(int)
    return v[np.ix_(ys, xs)]


@pytest.mark.parametrize("medium", MEDIA)
def test_each_medium_is_deterministic_in_range_and_typed(sketch, medium):
    a = media_variant(sketch, medium, seed=4)
    b = media_variant(sketch, medium, seed=4)
    assert a.dtype == np.float32 and np.array_equal(a, b)
    assert a.min() >= 0.0 and a.max() <= 1.0 and np.isfinite(a).all()
    if medium in COLOUR_MEDIA:
        assert a.shape == sketch.shape + (3,)
    elif medium.endswith("scan"):
        assert a.ndim == 2
    else:
        assert a.shape == sketch.shape


@pytest.mark.parametrize("medium", MEDIA)
def test_each_medium_keeps_the_ink_darker_than_the_paper(sketch, medium):
    """Legibility proxy: where the drawing has ink the variant is clearly darker than around it."""
    v = _same_size(_grey(media_variant(sketch, medium, seed=1)), sketch.shape)
    ink = sketch < 0.5
    paper = sketch > 0.98
    contrast = np.median(v[paper]) - np.median(v[ink])
    # The faintest medium (soft pencil, 30 % ink) leaves at most 0.3 of contrast.
    assert contrast > 0.15, (
        f"{medium}: paper {np.median(v[paper]):.2f}, ink {np.median(v[ink]):.2f}"
    )
    # The strokes are still where they were: most ink pixels are darker than
    # the paper's median by a margin.
    assert (v[ink] < np.median(v[paper]) - 0.05).mean() > 0.8


@pytest.mark.parametrize("medium", [m for m in MEDIA if m not in ("as drawn", "JPEG")])
def test_seeds_or_settings_change_the_picture(sketch, medium):
    a = media_variant(sketch, medium, seed=0)
    if medium in ("pencil", "red pen", "marker", "blue pencil"):
        # Deterministic media: their option changes them instead.
        option = {"pencil": {"strength": 0.6}, "red pen": {"colour": (0.1, 0.6, 0.1)}}
        option |= {"marker": {"width": 5}, "blue pencil": {"strength": 0.4}}
        b = media_variant(sketch, medium, seed=0, **option[medium])
    else:
        b = media_variant(sketch, medium, seed=1)
    assert a.shape != b.shape or not np.array_equal(a, b)


def test_pencil_scales_the_ink(sketch):
    for medium, strength in (("pencil", 0.4), ("soft pencil", 0.3)):
        v = media_variant(sketch, medium, sigma=0.0) if medium == "soft pencil" else None
        v = media_variant(sketch, medium) if v is None else v
        np.testing.assert_allclose(1 - v, strength * (1 - sketch), atol=1e-6)


def test_soft_pencil_softens(sketch):
    sharp = media_variant(sketch, "soft pencil", sigma=0.0)
    soft = media_variant(sketch, "soft pencil", sigma=1.0)
    ink = sketch < 0.5
    assert np.median(soft[ink]) > np.median(sharp[ink]) + 0.03
    assert abs((1 - soft).sum() - (1 - sharp).sum()) < 0.01 * (1 - sharp).sum()


def test_marker_is_thicker_and_darker(sketch):
    v = media_variant(sketch, "marker")
    assert (v < 0.5).sum() > 1.5 * (sketch < 0.5).sum()
    assert np.median(v[sketch < 0.5]) < 0.2


def test_ballpoint_skips_a_little_and_is_blue_grey(sketch):
    v = media_variant(sketch, "ballpoint")
    ink = sketch < 0.3
    blue = v[..., 2] - v[..., 0]
    assert np.median(blue[ink]) > 0.05
    faint = _grey(v)[ink] > 0.8
    assert 0.01 < faint.mean() < 0.2


def test_photographed_page_is_grey_and_unevenly_lit(sketch):
    v = _grey(media_variant(sketch, "photographed page", noise=0.0))
    paper = v[sketch > 0.98]
    assert 0.4 < np.median(paper) < 0.85
    assert np.percentile(paper, 95) - np.percentile(paper, 5) > 0.05


def test_jpeg_is_lossy_and_quality_matters(sketch):
    low = media_variant(sketch, "JPEG", quality=50)
    high = media_variant(sketch, "JPEG", quality=90)
    err_low, err_high = np.abs(low - sketch).mean(), np.abs(high - sketch).mean()
    assert err_low > err_high > 0
    assert len(np.unique(low)) > len(np.unique(to_levels(sketch)))


def to_levels(image):
    return np.rint(image * 255)


def test_scans_change_the_size_and_keep_the_strokes_in_place(sketch):
    low = media_variant(sketch, "low-resolution scan", scale=0.5)
    high = media_variant(sketch, "high-resolution scan", scale=2.0)
    assert low.shape == (64, 64) and high.shape == (256, 256)
    ys, xs = np.nonzero(sketch < 0.5)
    yl, xl = np.nonzero(low < 0.75)
    # Ink centroids agree under the documented map (x + 0.5) s - 0.5.
    assert abs((xs.mean() + 0.5) * 0.5 - 0.5 - xl.mean()) < 1.0
    assert abs((ys.mean() + 0.5) * 0.5 - 0.5 - yl.mean()) < 1.0
    yh, xh = np.nonzero(high < 0.5)
    assert abs((xs.mean() + 0.5) * 2 - 0.5 - xh.mean()) < 2.0


def test_coloured_ink_is_coloured(sketch):
    red = media_variant(sketch, "red pen")
    blue = media_variant(sketch, "blue pencil")
    ink = sketch < 0.3
    assert np.median(red[..., 0][ink] - red[..., 1][ink]) > 0.4
    assert np.median(blue[..., 2][ink] - blue[..., 0][ink]) > 0.2


def test_media_compose_on_rgb(sketch):
    photo = media_variant(media_variant(sketch, "pencil"), "photographed page")
    jpeg = media_variant(photo, "JPEG", quality=70)
    assert jpeg.shape == sketch.shape + (3,)
    with pytest.raises(InputError, match="grey sketch"):
        media_variant(photo, "marker")


def test_bad_arguments_say_what_is_accepted(sketch):
    with pytest.raises(InputError, match="medium must be one of"):
        media_variant(sketch, "crayon")
    with pytest.raises(InputError, match="options: quality"):
        media_variant(sketch, "JPEG", strength=0.3)
    with pytest.raises(InputError, match="quality"):
        media_variant(sketch, "JPEG", quality=0)
    with pytest.raises(InputError, match=r"\[0, 1\]"):
        media_variant(sketch * 2, "pencil")
    with pytest.raises(InputError, match="colour must be three numbers"):
        media_variant(sketch, "red pen", colour="red")


def test_media_sheet_has_a_row_per_medium_and_marks_refusals(sketch):
    from sketchsoup_nb.sketch import media_sheet

    media = ("as drawn", "ballpoint", "low-resolution scan", "JPEG")
    variants = [(m, media_variant(sketch, m, seed=2)) for m in media]
    blank = np.ones_like(sketch)
    sheet = media_sheet([*variants, ("empty page", blank)])
    assert sheet.dtype == np.uint8 and sheet.shape == (5 * 128 + 4 * 6, 3 * 128 + 12, 3)

    def row(r, c):
        return sheet[r * 134 : r * 134 + 128, c * 134 : c * 134 + 128]

    # Centre lines are drawn in red over the as-drawn sketch, on its strokes.
    red = (row(0, 2)[..., 0] > 200) & (row(0, 2)[..., 1] < 60)
    assert red.sum() > 100 and (sketch[red] < 0.8).mean() > 0.9
    # The empty page is refused: no centre lines, only the reason in red text.
    red_empty = (row(4, 2)[..., 0] > 200) & (row(4, 2)[..., 1] < 60)
    assert not red_empty.any() and (row(4, 1) < 128).any()
