"""Sketch pre-processing (SketchSoup section 3.1).

Hatching removal with the rolling guidance filter, centre-line extraction
(a small blur, non-maximum suppression across the stroke and hysteresis
thresholding, applied to the ink intensity rather than its gradient), and
point samples on a regular grid: a Harris junction in the cell if there is
one, else the centre-line pixel nearest the cell centre.

Every length is given for the paper's images (about 500 px) and scaled by
``max(h, w) / 500``. Before any of it the sketch goes through
:func:`normalise_media` (white paper, typical stroke black, its stroke width
measured); the thresholds are fractions of the sketch's ink contrast and the
centre-line blur follows strokes wider than the paper's medium (see
:func:`preprocess`).

References
----------
.. [1] R. Arora, I. Darolia, V. P. Namboodiri, K. Singh, A. Bousseau,
   "SketchSoup: Exploratory Ideation using Design Sketches", Computer
   Graphics Forum 36(8), 2017, section 3.1.
.. [2] Q. Zhang, X. Shen, L. Xu, J. Jia, "Rolling Guidance Filter", ECCV
   2014 ([ZSXJ14] in [1]).
.. [3] C. Harris, M. Stephens, "A Combined Corner and Edge Detector", Alvey
   Vision Conference 1988 ([HS88] in [1]).
"""

from dataclasses import dataclass

import cv2
import numpy as np

from .._validate import check_number
from ..errors import RegistrationError
from ._media import MIN_SIGNAL_TO_NOISE, PAPER_INK_CONTRAST, Media, normalise_media

#: The image size the paper's pixel parameters refer to.
PAPER_SIZE = 500.0

#: The stroke width (pixels at :data:`PAPER_SIZE`) of the paper's medium, the
#: dark pen strokes of its design sketches, which the pixel parameters are for.
PAPER_STROKE_WIDTH = 4.0


@dataclass
class Preprocessed:
    """One sketch after section 3.1.

    Attributes
    ----------
    image : float32 (H, W) or (H, W, 3)
        The input sketch as given.
    filtered : float32 (H, W)
        After the rolling guidance filter (hatching blurred out).
    ink : float32 (H, W)
        Ink strength of the filtered sketch after the small blur, in [0, 1]
        (1 = black ink); the intensity the centre lines are traced on.
    centerline : bool (H, W)
        Thinned strokes.
    samples : float32 (K, 2)
        Point samples (x, y), one per grid cell that holds a centre line.
    is_junction : bool (K,)
        Whether the sample is a Harris corner rather than the nearest
        centre-line pixel.
    media : Media
        The media normalisation the filters ran on (:func:`normalise_media`):
        the normalised image, the paper, the ink contrast and stroke width.

    References
    ----------
    .. [1] Arora et al., SketchSoup, 2017, section 3.1.
    """

    image: np.ndarray
    filtered: np.ndarray
    ink: np.ndarray
    centerline: np.ndarray
    samples: np.ndarray
    is_junction: np.ndarray
    media: Media


def scale_of(shape):
    """How much larger than the paper's ~500 px images this sketch is.

    Examples
    --------
    >>> scale_of((250, 1000))
    2.0
    """
    return max(shape) / PAPER_SIZE


def remove_hatching(image, *, sigma_space=4.0, sigma_color=0.05, iterations=4):
    """Blur out repetitive hatching with the rolling guidance filter [ZSXJ14].

    The filter's first step is a Gaussian blur that removes every structure
    smaller than ``sigma_space``; each later step is a joint bilateral filter
    of the input guided by the previous result, which brings back the edges
    of the structures that survived (long strokes) but not the hatching.
    OpenCV's ``cv2.ximgproc.rollingGuidanceFilter`` starts from the input
    itself as guidance, which makes its first step a plain bilateral filter
    that keeps hatching intact; so we run the steps of [ZSXJ14] with
    ``cv2.ximgproc.jointBilateralFilter``.

    Parameters
    ----------
    image : float32 (H, W)
        Sketch in [0, 1], ink dark.
    sigma_space : float
        Spatial sigma in pixels at 500 px (scaled to the image, at least
        1.5 px). Texture finer than this is removed, longer strokes kept.
    sigma_color : float
        Range sigma on the [0, 1] intensity scale.
    iterations : int
        Steps in all, the Gaussian one included.

    Returns
    -------
    float32 (H, W) in [0, 1]

    References
    ----------
    .. [1] Arora et al., SketchSoup, 2017, section 3.1 ("Hatching removal").
    .. [2] Zhang, Shen, Xu, Jia, Rolling Guidance Filter, ECCV 2014.
    """
    s = max(1.5, sigma_space * scale_of(image.shape))
    src = np.ascontiguousarray(image, np.float32)
    guide = cv2.GaussianBlur(src, (0, 0), s)
    for _ in range(max(0, int(iterations) - 1)):
        guide = cv2.ximgproc.jointBilateralFilter(guide, src, -1, float(sigma_color), float(s))
    return np.clip(guide, 0.0, 1.0).astype(np.float32)


def centerlines(filtered, *, blur=1.0, high=0.35, low=0.15):
    """Thin strokes to their centre lines.

    A small Gaussian blur, non-maximum suppression of the ink intensity
    across the stroke (the stroke normal is the Hessian's principal
    direction), then hysteresis: keep weak ridge pixels (ink > ``low``)
    connected to strong ones (ink > ``high``).

    Returns
    -------
    ink : float32 (H, W)
        Blurred ink strength, 1 - intensity.
    line : bool (H, W)
        Centre-line pixels.
    points : float32 (L, 2)
        Sub-pixel centre-line positions, one per centre-line pixel (row-major
        order): the ridge peak along the normal, by a parabola through the
        ink at -1, 0, +1 pixel.
    normals : float32 (L, 2)
        Unit stroke normals at those points.

    References
    ----------
    .. [1] Arora et al., SketchSoup, 2017, section 3.1 ("Contour thinning and
       sampling": like Canny, but on the intensity rather than its gradient).
    """
    sigma = max(0.5, blur * scale_of(filtered.shape))
    ink = cv2.GaussianBlur(1.0 - filtered, (0, 0), sigma).astype(np.float32)
    # Second derivatives give the stroke normal: the eigenvector of the most
    # negative curvature of the ink ridge.
    dxx = cv2.Sobel(ink, cv2.CV_32F, 2, 0, ksize=3)
    dyy = cv2.Sobel(ink, cv2.CV_32F, 0, 2, ksize=3)
    dxy = cv2.Sobel(ink, cv2.CV_32F, 1, 1, ksize=3)
    theta = 0.5 * np.arctan2(2.0 * dxy, dxx - dyy)
    # theta is the direction of the largest eigenvalue; the ridge normal is the
    # direction of the smallest (most negative) one when dxx + dyy < 0.
    lam1 = 0.5 * (dxx + dyy) + np.sqrt(0.25 * (dxx - dyy) ** 2 + dxy**2)
    lam2 = 0.5 * (dxx + dyy) - np.sqrt(0.25 * (dxx - dyy) ** 2 + dxy**2)
    normal = np.where(np.abs(lam2) >= np.abs(lam1), theta + np.pi / 2, theta)
    nx, ny = np.cos(normal).astype(np.float32), np.sin(normal).astype(np.float32)
    h, w = ink.shape
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    ahead = cv2.remap(ink, xs + nx, ys + ny, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    behind = cv2.remap(ink, xs - nx, ys - ny, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    ridge = (ink >= ahead) & (ink >= behind) & (lam2 < 0)
    weak = ridge & (ink > low)
    strong = ridge & (ink > high)
    n, labels = cv2.connectedComponents(weak.astype(np.uint8), connectivity=8)
    keep = np.zeros(n, bool)
    keep[np.unique(labels[strong])] = True
    keep[0] = False
    line = keep[labels]
    ly, lx = np.nonzero(line)
    a, c, b = behind[ly, lx], ink[ly, lx], ahead[ly, lx]
    curv = a - 2.0 * c + b
    t = np.where(curv < -1e-6, 0.5 * (a - b) / np.where(curv < -1e-6, curv, -1.0), 0.0)
    t = np.clip(t, -0.5, 0.5)
    nrm = np.stack([nx[ly, lx], ny[ly, lx]], 1)
    points = np.stack([lx, ly], 1).astype(np.float32) + t[:, None] * nrm
    return ink, line, points.astype(np.float32), nrm.astype(np.float32)


def sample_points(ink, line, *, cell=10.0, harris_k=0.04, harris_quality=0.05):
    """One point per grid cell on the centre lines (section 3.1).

    A Harris corner (junction) on the centre line wins its cell; other cells
    take the centre-line pixel nearest the cell centre.

    Returns
    -------
    samples : float32 (K, 2)
        x, y positions (pixel centres).
    is_junction : bool (K,)
    pixel_index : int64 (K,)
        Index of each sample among the centre-line pixels in row-major order.

    References
    ----------
    .. [1] Arora et al., SketchSoup, 2017, section 3.1 (a 10 x 10 grid,
       Harris corners [HS88] first).
    """
    h, w = line.shape
    c = max(3.0, cell * scale_of(line.shape))
    ys, xs = np.nonzero(line)
    if len(xs) == 0:
        return np.zeros((0, 2), np.float32), np.zeros(0, bool), np.zeros(0, np.int64)
    gx, gy = (xs / c).astype(np.int64), (ys / c).astype(np.int64)
    ncols = int(np.ceil(w / c))
    cell_id = gy * ncols + gx
    # Harris response of the blurred ink; junctions are strong local maxima.
    block = max(2, int(round(c / 2)))
    resp = cv2.cornerHarris(ink, block, 3, harris_k)
    local_max = resp >= cv2.dilate(resp, np.ones((3, 3), np.uint8))
    corner = local_max & (resp > harris_quality * max(float(resp.max()), 1e-12))
    is_corner = corner[ys, xs]
    centre_x, centre_y = (gx + 0.5) * c, (gy + 0.5) * c
    dist = (xs - centre_x) ** 2 + (ys - centre_y) ** 2
    # Order by (cell, not-a-corner, -response for corners / distance for others)
    # so the first pixel of each cell is its sample.
    key = np.where(is_corner, -resp[ys, xs], dist)
    order = np.lexsort((key, ~is_corner, cell_id))
    first = np.ones(len(order), bool)
    first[1:] = cell_id[order][1:] != cell_id[order][:-1]
    pick = order[first]
    samples = np.stack([xs[pick], ys[pick]], axis=1).astype(np.float32)
    return samples, is_corner[pick], pick


def preprocess(
    image,
    *,
    cell=10.0,
    rgf_sigma_space=4.0,
    rgf_sigma_color=0.05,
    rgf_iterations=4,
    blur=1.0,
    high=0.35,
    low=0.15,
    name="sketch",
):
    """Run section 3.1 on one sketch, after bringing it to the paper's medium.

    The sketch is first normalised (:func:`normalise_media`): the local paper
    is divided out, and ink lighter than the medium's is darkened to it, so
    that the typical stroke of the normalised image is ``c' = max(c, 0.6)``
    dark, ``c`` being the sketch's own ink contrast. The parameters below are
    the values at the paper's medium: black pen strokes (``c' = 1``) up to
    :data:`PAPER_STROKE_WIDTH` = 4 px wide on ~500 px images. For a sketch of
    ``max(h, w)`` pixels, scale ``s = max(h, w) / 500``, with measured stroke
    width ``w`` px:

    ========================  ==================================  ==========
    parameter                 applied                             paper's
    ========================  ==================================  ==========
    filter sigma (RGF)        ``rgf_sigma_space * s``             4 px
    filter range sigma        ``rgf_sigma_color * c'``            0.05
    centre-line blur          ``blur * s * f``                    1 px
    hysteresis thresholds     ``high * c'``, ``low * c'`` of the  0.35, 0.15
                              normalised darkness
    grid cell                 ``cell * s`` (the mesh's density)   10 px
    ========================  ==================================  ==========

    Range sigma and thresholds scale with the ink, so pencil at 30 % of the
    pen's darkness gives the pen's centre lines exactly (the bilateral steps
    of the filter are linear in the ink when their range sigma is), and
    ``f = max(1, w / (4 s))``: the centre-line blur follows the strokes
    where they are wider than the paper's (soft pencil, marker), so that a
    wide stroke has one ridge, and the image size otherwise. The hatching
    filter keeps following the image: hatching is told from contours by its
    spacing and length, not its width, and a wider filter merges the doubled
    strokes of a soft sketch (measured on the generated sketches). On a sketch
    in the paper's medium (dark pen on white paper) every value is the paper's.

    Parameters
    ----------
    image : float32 (H, W) or (H, W, 3)
        Sketch in [0, 1], ink darker than the paper (any colour of ink and
        paper; the paper need not be white or evenly lit).
    cell : float
        Grid cell for the samples, in pixels at 500 px (paper: 10).
    rgf_sigma_space, rgf_sigma_color, rgf_iterations
        Rolling guidance filter parameters (:func:`remove_hatching`) at the
        paper's medium.
    blur, high, low
        Centre-line extraction parameters (:func:`centerlines`) at the
        paper's medium; ``high`` and ``low`` are fractions of the typical
        stroke darkness of the normalised image.
    name : str
        How the sketch is named in errors.

    Returns
    -------
    Preprocessed

    Raises
    ------
    InputError
        ``cell`` out of range.
    RegistrationError
        The page is empty to the eye: no ink darker than the paper, strokes
        no darker than the paper's grain (contrast below
        :data:`MIN_SIGNAL_TO_NOISE` times its noise), or fewer than 3
        samples (nothing to mesh). The message gives the measured ink
        contrast, stroke width and noise, and what to change.

    References
    ----------
    .. [1] Arora et al., SketchSoup, 2017, section 3.1.
    """
    check_number(cell, "cell", low=1.0, high=200.0)
    media = normalise_media(image)
    if media.ink_share == 0.0 or media.signal_to_noise < MIN_SIGNAL_TO_NOISE:
        _refuse(name, 0, media)
    scale = scale_of(media.image.shape)
    follow = max(1.0, media.stroke_width / (PAPER_STROKE_WIDTH * scale))
    # The typical stroke darkness of the normalised image: the range sigma and
    # the thresholds are fractions of it, so lighter ink gives the same lines.
    contrast = max(media.ink_contrast, PAPER_INK_CONTRAST)
    filtered = remove_hatching(
        media.image,
        sigma_space=rgf_sigma_space,
        sigma_color=rgf_sigma_color * contrast,
        iterations=rgf_iterations,
    )
    ink, line, points, _ = centerlines(
        filtered, blur=blur * follow, high=high * contrast, low=low * contrast
    )
    samples, junction, pick = sample_points(ink, line, cell=cell)
    # Strokes samples sit on the sub-pixel ridge; junctions stay where Harris put them.
    samples[~junction] = points[pick[~junction]]
    if len(samples) < 3:
        _refuse(name, len(samples), media)
    return Preprocessed(
        image=np.asarray(image, np.float32),
        filtered=filtered,
        ink=ink,
        centerline=line,
        samples=samples,
        is_junction=junction,
        media=media,
    )


def _refuse(name, count, media):
    """Raise the error for a sketch that is empty to the eye, with its measures."""
    if media.ink_share == 0.0:
        advice = (
            "no connected stroke is darker than the paper and its grain: is the page blank or "
            "only noise, or light strokes on a dark page (invert it)?"
        )
    elif media.signal_to_noise < MIN_SIGNAL_TO_NOISE:
        advice = (
            f"the strokes are no darker than the paper's grain (contrast / noise = "
            f"{media.signal_to_noise:.1f}, at least {MIN_SIGNAL_TO_NOISE:g} is needed): scan "
            "or photograph the page with more light and less noise, or draw darker"
        )
    else:
        advice = "draw more or longer strokes, or pass a larger image"
    raise RegistrationError(
        f"{name} has only {count} point samples on its strokes after hatching removal and "
        f"thinning ({media.describe()}); at least 3 are needed to build a warping mesh: " + advice
    )
