"""Media normalisation before section 3.1: paper, ink level and stroke width.

People draw with light pencil, ballpoint or felt pen, and scan or photograph
the page: the paper is grey, tinted or unevenly lit, the ink is faint or
coloured, the strokes are soft, thin or thick. Section 3.1's filters and
thresholds are tuned to one medium (dark pen strokes on white paper), so each
sketch is first brought to that medium and measured:

1. **Paper.** A high percentile of the intensity in blocks of about 1/16 of
   the image, lifted to the median of each block's neighbours where it is
   darker (so that blocks full of ink take the paper around them), smoothed
   and brought back to full size: a local background that follows shading
   and vignetting but not the strokes (two passes: the median of the pixels
   the first estimate calls paper, so that the grain does not bias it). The
   ink is its relative darkness ``1 - image / paper`` (a multiplicative light
   model), so grey, tinted and unevenly lit pages become white.
2. **Ink contrast.** The median darkness of the stroke ridges (local maxima
   of the darkness in connected ink above the paper's grain): how dark a
   typical stroke is against its paper. Ink lighter than the medium's,
   :data:`PAPER_INK_CONTRAST`, is darkened to it (pencil becomes pen); ink
   as dark or darker is left as it is, so a sketch in dark pen on white comes
   out exactly as it went in. Only the ink level is changed: a stroke that is
   light because it is thin and blurred (a JPEG, a rescaled scan) keeps its
   amount of ink.
3. **Stroke width.** The area of the ink (darker than half the contrast)
   over the length of its skeleton: the mean full width at half darkness of
   the strokes.

Colour scans (blue pencil, red pen) keep their colour: the paper is
estimated per channel and the ink is the largest relative darkness over the
channels, so any ink that absorbs in some channel is ink.

References
----------
.. [1] R. Arora, I. Darolia, V. P. Namboodiri, K. Singh, A. Bousseau,
   "SketchSoup: Exploratory Ideation using Design Sketches", Computer
   Graphics Forum 36(8), 2017, section 3.1 (the medium the pre-processing
   is tuned to: design sketches in dark pen on white).
"""

from dataclasses import dataclass

import cv2
import numpy as np

from .._validate import check_number

__all__ = ["Media", "normalise_media"]

#: Below this contrast against the paper's noise (ridge darkness over noise
#: sigma) strokes are not told apart from the grain of the paper.
MIN_SIGNAL_TO_NOISE = 3.0

#: Typical stroke darkness against the paper of the medium section 3.1 is
#: tuned to (dark pen): lighter ink is darkened to it, darker ink left alone.
PAPER_INK_CONTRAST = 0.6

#: Fewest connected pixels darker than the grain that can be a stroke.
MIN_STROKE_AREA = 4

#: Darkness that counts as ink at all, even on a noiseless page.
MIN_DARKNESS = 0.02


@dataclass(frozen=True)
class Media:
    """One sketch brought to the medium section 3.1 is tuned to, and its measures.

    Attributes
    ----------
    image : float32 (H, W)
        White paper, dark ink, in [0, 1]: the darkness relative to the local
        paper, scaled by ``max(1, reference_contrast / ink_contrast)`` so
        that a typical stroke is at least as dark as the paper's medium.
    paper : float32 (H, W)
        The local paper (background) level, in the input's intensity units
        (for a colour input, the luminance of the per-channel paper).
    ink_contrast : float
        Typical stroke darkness against the paper, 0 (no stroke found: a
        blank page, or only grain) to 1 (black).
    stroke_width : float
        Typical stroke width in pixels (full width at half darkness); 0 when
        there is no ink.
    noise : float
        Standard deviation of the paper's grain, in relative darkness.
    ink_share : float
        Share of the pixels that are ink (darker than half the contrast).

    References
    ----------
    .. [1] Arora et al., SketchSoup, 2017, section 3.1.
    """

    image: np.ndarray
    paper: np.ndarray
    ink_contrast: float
    stroke_width: float
    noise: float
    ink_share: float

    @property
    def signal_to_noise(self):
        """Ink contrast over the paper's noise (inf on a noiseless page)."""
        return self.ink_contrast / self.noise if self.noise > 0 else float("inf")

    def describe(self):
        """The measures in words, for messages.

        Examples
        --------
        >>> import numpy as np
        >>> img = np.ones((64, 64), np.float32); img[20:23, 8:56] = 0.6
        >>> normalise_media(img).describe()
        'ink contrast 0.40 against the paper, stroke width 3.3 px, paper noise 0.000'
        """
        return (
            f"ink contrast {self.ink_contrast:.2f} against the paper, stroke width "
            f"{self.stroke_width:.1f} px, paper noise {self.noise:.3f}"
        )


def _tiles(channel, block):
    """The channel cut into block x block tiles, (rows, cols, block * block); edges repeated."""
    h, w = channel.shape
    bh, bw = max(1, int(np.ceil(h / block))), max(1, int(np.ceil(w / block)))
    pad = np.pad(channel, ((0, bh * block - h), (0, bw * block - w)), mode="edge")
    return pad.reshape(bh, block, bw, block).transpose(0, 2, 1, 3).reshape(bh, bw, -1)


def _upsample(level, block, shape):
    """Block levels to a smooth full-size field, the shading carried on to the edges."""
    # A block full of ink takes the median of its neighbours; a max would bias
    # the paper towards the light on a shaded page.
    level = np.maximum(level, cv2.medianBlur(level, 3))
    # Reflected about the edge block, a linear shading stays unbiased there.
    level = cv2.GaussianBlur(level, (0, 0), 1.0, borderType=cv2.BORDER_REFLECT_101)
    # Block centres sit at (k + 0.5) * block; a linear resize to the padded size
    # puts them there. One more block on each side, extrapolated linearly, so
    # that the shading goes on to the page's edges instead of levelling off.
    pad = 1 if min(level.shape) > 1 else 0
    if pad:
        level = np.pad(level, 1, mode="reflect", reflect_type="odd")
    bh, bw = level.shape
    full = cv2.resize(level, (bw * block, bh * block), interpolation=cv2.INTER_LINEAR)
    top = pad * block
    return np.maximum(full[top : top + shape[0], top : top + shape[1]], 1e-3)


def _paper(channel, block, percentile):
    """Local paper level of one channel, in two passes.

    A high percentile of each block finds the paper under the strokes but
    sits above its grain (by about 1.3 sigma at the 90th); the median of the
    pixels that this first estimate calls paper does not.
    """
    tiles = _tiles(channel, block)
    first = _upsample(
        np.percentile(tiles, percentile, axis=2).astype(np.float32), block, channel.shape
    )
    r = channel - first
    bias = float(np.median(r))
    grain = 1.4826 * float(np.median(np.abs(r - bias)))
    keep = _tiles(r >= bias - 3.0 * grain, block)
    kept = np.where(keep, tiles, np.nan)
    enough = keep.mean(axis=2) >= 0.25
    level = np.percentile(tiles, percentile, axis=2) + bias
    with np.errstate(all="ignore"):
        level[enough] = np.nanmedian(kept[enough], axis=1)
    return _upsample(level.astype(np.float32), block, channel.shape)


def _length(line):
    """Length in pixels of a one-pixel-thin line: half of its neighbour steps, diagonals sqrt 2."""
    k = np.array([[np.sqrt(2), 1, np.sqrt(2)], [1, 0, 1], [np.sqrt(2), 1, np.sqrt(2)]], np.float32)
    steps = cv2.filter2D(line.astype(np.float32), -1, k, borderType=cv2.BORDER_CONSTANT)
    return 0.5 * float(steps[line].sum())


def _grey_and_darkness(image, block, percentile):
    """Paper level (luminance units) and relative darkness (may be negative)."""
    if image.ndim == 2:
        paper = _paper(image, block, percentile)
        return paper, 1.0 - image / paper
    papers = np.stack([_paper(image[..., c], block, percentile) for c in range(3)], -1)
    darkness = (1.0 - image[..., :3] / papers).max(axis=-1)
    lum = papers @ np.array([0.299, 0.587, 0.114], np.float32)
    return lum.astype(np.float32), darkness


def normalise_media(
    image, *, reference_contrast=PAPER_INK_CONTRAST, paper_block=1 / 16, paper_percentile=90.0
):
    """Bring one sketch to white paper and dark strokes, and measure its ink.

    Parameters
    ----------
    image : float (H, W) or (H, W, 3)
        The sketch in [0, 1], ink darker (or, in colour, more absorbing in
        some channel) than the paper.
    reference_contrast : float
        Typical stroke darkness that lighter ink is brought to (the paper's
        medium, :data:`PAPER_INK_CONTRAST`); 1 makes a typical stroke black.
    paper_block : float
        Side of the blocks the paper is estimated in, as a fraction of the
        image's longest side (at least 8 px). Larger than any stroke, smaller
        than the light's variation across the page.
    paper_percentile : float
        Percentile of each block taken as its paper level: high, since
        strokes cover a small share of a sketch.

    Returns
    -------
    Media

    Examples
    --------
    A grey, unevenly lit page with faint strokes (30 % darker than their
    paper) becomes white paper with strokes as dark as the medium's (0.6):

    >>> import numpy as np
    >>> page = np.linspace(0.6, 0.9, 128, dtype=np.float32)[None, :].repeat(128, 0)
    >>> page[60:63, 10:118] *= 0.7; page[20:100, 64:66] *= 0.7
    >>> m = normalise_media(page)
    >>> stroke, paper = m.image[61, 40], m.image[10, 40]
    >>> round(m.ink_contrast, 2), round(float(stroke), 2), round(float(paper), 2)
    (0.3, 0.4, 1.0)

    References
    ----------
    .. [1] Arora et al., SketchSoup, 2017, section 3.1.
    """
    check_number(reference_contrast, "reference_contrast", low=0.05, high=1.0)
    check_number(paper_block, "paper_block", low=0.01, high=1.0)
    check_number(paper_percentile, "paper_percentile", low=50.0, high=100.0)
    img = np.asarray(image, np.float32)
    if img.ndim == 3 and img.shape[2] == 1:
        img = img[..., 0]
    h, w = img.shape[:2]
    block = int(max(8, round(paper_block * max(h, w))))
    paper, darkness = _grey_and_darkness(img, block, paper_percentile)
    # Most pixels are paper: their median darkness is the paper estimate's bias
    # (the percentile sits above the grain), their spread is the grain.
    med = float(np.median(darkness))
    darkness = (darkness - med) / (1.0 - med)
    paper = paper * np.float32(1.0 - med)
    noise = 1.4826 * float(np.median(np.abs(darkness)))
    darkness = np.clip(darkness, 0.0, 1.0).astype(np.float32)
    # Ink is darker than the grain and connected: isolated specks are grain.
    dark = (darkness > max(MIN_DARKNESS, 4.0 * noise)).astype(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(dark, connectivity=8)
    big = stats[:, cv2.CC_STAT_AREA] >= MIN_STROKE_AREA
    big[0] = False
    ridge = big[labels] & (darkness >= cv2.dilate(darkness, np.ones((3, 3), np.uint8)))
    if not ridge.any():
        return Media(
            image=np.ones((h, w), np.float32),
            paper=paper,
            ink_contrast=0.0,
            stroke_width=0.0,
            noise=noise,
            ink_share=0.0,
        )
    # Noise, JPEG ringing and shading make faint ridges too; the strokes are the
    # ridges darker than half the typical one: a fixed point, reached in a few
    # steps from the darkest tenth, so that it settles on the strokes.
    values = darkness[ridge]
    contrast = float(np.percentile(values, 90))
    for _ in range(8):
        nxt = float(np.median(values[values > 0.5 * contrast]))
        if abs(nxt - contrast) < 1e-4:
            break
        contrast = nxt
    ink = darkness > 0.5 * contrast
    axis = cv2.ximgproc.thinning(ink.astype(np.uint8) * 255) > 0
    width = float(ink.sum()) / max(_length(axis), 1.0)
    out = 1.0 - np.clip(darkness * max(1.0, reference_contrast / contrast), 0.0, 1.0)
    return Media(
        image=out.astype(np.float32),
        paper=paper.astype(np.float32),
        ink_contrast=contrast,
        stroke_width=max(width, 0.0),
        noise=noise,
        ink_share=float(ink.mean()),
    )
