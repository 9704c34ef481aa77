"""One sketch as other media would give it: pencil, ballpoint, marker, a photo, a JPEG, a scan.

SketchSoup's users bring drawings made with whatever was at hand and
digitised however they could (issue 14). :func:`media_variant` renders a
clean sketch (dark ink on white paper) as such a drawing would look, so that
tests and ``benchmarks/media.py`` can check that section 3.1 finds the same
strokes in every medium. Each medium is a small image model, not a physical
simulation; its numbers are chosen so that every variant stays legible at a
glance (the demo's "Media" sheet shows them all):

``"as drawn"``
    The input, unchanged.
``"pencil"``
    Ink scaled to 40 % (graphite is grey, not black).
``"soft pencil"``
    Ink scaled to 30 %, softened by a Gaussian of 0.5 to 1 px.
``"ballpoint"``
    Thinner strokes (the faint anti-aliased rim dropped), blue-grey ink
    whose pressure varies along the stroke, and short skips where the ball
    ran dry (about 8 % of the ink area). RGB.
``"marker"``
    Strokes dilated by a 3 px disc, softened by 0.6 px and darkened: a felt
    pen's wide, near-black line.
``"photographed page"``
    Grey paper (paper level 0.6 to 0.8) under uneven light (a linear
    gradient of up to +-15 % in a random direction times an off-centre
    vignette of up to 25 %), a slight warm tint, 0.6 px of lens blur and
    sensor noise (sigma 0.02 per channel). Ink reflects 8 % of the light.
    RGB.
``"JPEG"``
    Encoded and decoded at a quality of 50 to 90 (OpenCV's libjpeg).
``"low-resolution scan"``, ``"high-resolution scan"``
    Resampled by a factor of 0.5 to 0.75 (area averaging, as a sensor
    integrates) or 1.5 to 2 (bicubic). The variant has the *new* size,
    ``round(H s) x round(W s)``, as a scan at another resolution would: the
    point ``(x, y)`` of the input (pixel centres) is at
    ``((x + 0.5) W' / W - 0.5, (y + 0.5) H' / H - 0.5)`` in the variant.
``"blue pencil"``
    A light blue coloured pencil: 70 % of a blue ink, softened by 0.5 px.
    RGB.
``"red pen"``
    Full-strength red ink. RGB.

Ranges (softening, quality, scale, lighting) are drawn from ``seed``; a
keyword option fixes one (``quality=60``). Media compose: a JPEG of a
photographed pencil sketch is ``media_variant(media_variant(media_variant(s,
"pencil"), "photographed page"), "JPEG")``; ``"as drawn"``, ``"JPEG"`` and the
scans also take RGB images, the others a grey sketch.

References
----------
.. [1] R. Arora, I. Darolia, V. P. Namboodiri, K. Singh, A. Bousseau,
   "SketchSoup: Exploratory Ideation using Design Sketches", Computer
   Graphics Forum 36(8), 2017, section 3.1 (the sketches it is fed: scanned
   design sketches, dark strokes on white paper).
"""

import inspect

import cv2
import numpy as np

from .._images import to_uint8
from .._validate import check_array_image, check_choice, check_int, check_number
from ..errors import InputError

#: Pencil and soft pencil: the share of the ink a graphite line leaves.
PENCIL_STRENGTH, SOFT_PENCIL_STRENGTH = 0.4, 0.3
#: Soft pencil: range of the softening Gaussian's sigma, in pixels.
SOFT_PENCIL_SIGMA = (0.5, 1.0)
#: Ballpoint: ink colour (RGB), the ink strength below which the stroke rim is
#: dropped, the share of the ink area that skips, and the smoothing (px) of
#: the skip and pressure fields.
BALLPOINT_COLOUR, BALLPOINT_RIM, BALLPOINT_SKIP = (0.30, 0.34, 0.50), 0.25, 0.08
BALLPOINT_SKIP_SIGMA, BALLPOINT_PRESSURE_SIGMA = 1.2, 6.0
#: Marker: disc diameter of the dilation (px), softening (px), darkest ink.
MARKER_WIDTH, MARKER_SOFTEN, MARKER_DARKNESS = 3, 0.6, 0.92
#: Photographed page: paper level range, gradient and vignette strengths,
#: tint (RGB gain), lens blur (px), noise sigma and the ink's reflectance.
PHOTO_PAPER, PHOTO_GRADIENT, PHOTO_VIGNETTE = (0.6, 0.8), 0.15, 0.25
PHOTO_TINT, PHOTO_BLUR, PHOTO_NOISE, PHOTO_INK_REFLECTANCE = (1.0, 0.97, 0.9), 0.6, 0.02, 0.08
#: JPEG: range of the quality setting (inclusive).
JPEG_QUALITY = (50, 90)
#: Scans: range of the resampling factor of a lower and of a higher resolution.
LOW_SCAN, HIGH_SCAN = (0.5, 0.75), (1.5, 2.0)
#: Coloured ink: blue pencil (colour, strength, softening px) and red pen (colour).
BLUE_PENCIL, BLUE_PENCIL_STRENGTH, BLUE_PENCIL_SOFTEN = (0.25, 0.45, 0.85), 0.7, 0.5
RED_PEN = (0.80, 0.12, 0.12)


def _ink(image):
    return 1.0 - image


def _paper(ink):
    return np.clip(1.0 - ink, 0.0, 1.0).astype(np.float32)


def _check_colour(colour, name):
    """An RGB triple in [0, 1] as float32."""
    try:
        rgb = np.asarray(colour, np.float32).reshape(3)
    except (TypeError, ValueError):
        raise InputError(
            f"{name} must be three numbers (R, G, B) in [0, 1], got {colour!r}"
        ) from None
    if not (np.isfinite(rgb).all() and (rgb >= 0).all() and (rgb <= 1).all()):
        raise InputError(f"{name} must be three numbers (R, G, B) in [0, 1], got {colour!r}")
    return rgb


def _coloured(ink, colour):
    """RGB paper with ``ink`` (strength in [0, 1]) of the given colour laid on it."""
    absorb = 1.0 - _check_colour(colour, "colour")
    return np.clip(1.0 - ink[..., None] * absorb, 0.0, 1.0).astype(np.float32)


def _soften(ink, sigma):
    return cv2.GaussianBlur(ink.astype(np.float32), (0, 0), float(sigma)) if sigma > 0 else ink


def _smooth_noise(rng, shape, sigma):
    """A Gaussian random field of zero mean and unit standard deviation."""
    field = cv2.GaussianBlur(rng.standard_normal(shape).astype(np.float32), (0, 0), sigma)
    return (field - field.mean()) / max(float(field.std()), 1e-6)


def _drawn(image, rng):
    return image.copy()


def _pencil(image, rng, *, strength=PENCIL_STRENGTH):
    strength = check_number(strength, "strength", low=0.0, high=1.0)
    return _paper(strength * _ink(image))


def _soft_pencil(image, rng, *, strength=SOFT_PENCIL_STRENGTH, sigma=None):
    strength = check_number(strength, "strength", low=0.0, high=1.0)
    sigma = rng.uniform(*SOFT_PENCIL_SIGMA) if sigma is None else sigma
    sigma = check_number(sigma, "sigma", low=0.0, high=10.0)
    return _paper(_soften(strength * _ink(image), sigma))


def _ballpoint(image, rng, *, colour=BALLPOINT_COLOUR, skip=BALLPOINT_SKIP):
    skip = check_number(skip, "skip", low=0.0, high=0.5)
    ink = np.clip((_ink(image) - BALLPOINT_RIM) / (1.0 - BALLPOINT_RIM), 0.0, 1.0)
    pressure = 0.85 + 0.15 * np.tanh(_smooth_noise(rng, ink.shape, BALLPOINT_PRESSURE_SIGMA))
    ink = ink * pressure
    if skip > 0:
        # Skips are blobs of a smooth random field; placed only where there is
        # ink, so the share of the ink area that skips is ``skip``.
        field = _smooth_noise(rng, ink.shape, BALLPOINT_SKIP_SIGMA)
        inked = ink > 0.1
        if inked.any():
            cut = np.quantile(field[inked], 1.0 - skip)
            gap = np.clip((field - cut) / 0.3, 0.0, 1.0)
            ink = ink * (1.0 - 0.85 * gap)
    return _coloured(ink, colour)


def _marker(image, rng, *, width=MARKER_WIDTH, darkness=MARKER_DARKNESS):
    width = check_int(width, "width", low=1, high=31)
    darkness = check_number(darkness, "darkness", low=0.0, high=1.0)
    disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (width, width))
    ink = cv2.dilate(_ink(image).astype(np.float32), disc)
    ink = _soften(ink, MARKER_SOFTEN)
    return _paper(np.minimum(1.25 * ink, darkness))


def _photographed(image, rng, *, paper=None, noise=PHOTO_NOISE, tint=PHOTO_TINT):
    """A phone photo of the page: uneven grey light times the page's reflectance, plus noise."""
    paper = rng.uniform(*PHOTO_PAPER) if paper is None else paper
    paper = check_number(paper, "paper", low=0.05, high=1.0)
    noise = check_number(noise, "noise", low=0.0, high=0.5)
    h, w = image.shape
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    u, v = (xs + 0.5) / w * 2 - 1, (ys + 0.5) / h * 2 - 1
    angle = rng.uniform(0, 2 * np.pi)
    gradient = 1.0 + rng.uniform(0.5, 1.0) * PHOTO_GRADIENT * (
        np.cos(angle) * u + np.sin(angle) * v
    )
    cx, cy = rng.uniform(-0.4, 0.4, 2)
    r2 = ((u - cx) ** 2 + (v - cy) ** 2) / 2.0
    vignette = 1.0 - rng.uniform(0.5, 1.0) * PHOTO_VIGNETTE * np.clip(r2, 0.0, 1.0)
    light = paper * gradient * vignette
    reflectance = 1.0 - (1.0 - PHOTO_INK_REFLECTANCE) * _ink(image)
    grey = _soften((light * reflectance).astype(np.float32), PHOTO_BLUR)
    rgb = grey[..., None] * _check_colour(tint, "tint")
    rgb = rgb + noise * rng.standard_normal(rgb.shape).astype(np.float32)
    return np.clip(rgb, 0.0, 1.0).astype(np.float32)


def _jpeg(image, rng, *, quality=None):
    quality = (
        int(rng.integers(JPEG_QUALITY[0], JPEG_QUALITY[1] + 1)) if quality is None else quality
    )
    quality = check_int(quality, "quality", low=1, high=100)
    pixels = to_uint8(image)
    if pixels.ndim == 3:
        pixels = cv2.cvtColor(pixels, cv2.COLOR_RGB2BGR)
    ok, data = cv2.imencode(".jpg", pixels, [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:  # pragma: no cover - OpenCV always has a JPEG encoder
        raise InputError("OpenCV could not encode a JPEG")
    out = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
    if out.ndim == 3:
        out = cv2.cvtColor(out, cv2.COLOR_BGR2RGB)
    return (out.astype(np.float32) / 255.0).astype(np.float32)


def _resampled(image, scale):
    scale = check_number(scale, "scale", low=0.1, high=8.0)
    h, w = image.shape[:2]
    size = (max(8, round(w * scale)), max(8, round(h * scale)))
    interpolation = cv2.INTER_AREA if scale < 1 else cv2.INTER_CUBIC
    out = cv2.resize(np.ascontiguousarray(image, np.float32), size, interpolation=interpolation)
    return np.clip(out, 0.0, 1.0).astype(np.float32)


def _low_scan(image, rng, *, scale=None):
    return _resampled(image, rng.uniform(*LOW_SCAN) if scale is None else scale)


def _high_scan(image, rng, *, scale=None):
    return _resampled(image, rng.uniform(*HIGH_SCAN) if scale is None else scale)


def _blue_pencil(image, rng, *, strength=BLUE_PENCIL_STRENGTH):
    strength = check_number(strength, "strength", low=0.0, high=1.0)
    return _coloured(_soften(strength * _ink(image), BLUE_PENCIL_SOFTEN), BLUE_PENCIL)


def _red_pen(image, rng, *, colour=RED_PEN):
    return _coloured(_ink(image), colour)


_MEDIA = {
    "as drawn": _drawn,
    "pencil": _pencil,
    "soft pencil": _soft_pencil,
    "ballpoint": _ballpoint,
    "marker": _marker,
    "photographed page": _photographed,
    "JPEG": _jpeg,
    "low-resolution scan": _low_scan,
    "high-resolution scan": _high_scan,
    "blue pencil": _blue_pencil,
    "red pen": _red_pen,
}
#: Every medium :func:`media_variant` renders, in the order the demo shows them.
MEDIA = tuple(_MEDIA)
#: The media whose variant is an RGB image (H, W, 3); the others are grey (H, W).
COLOUR_MEDIA = ("ballpoint", "photographed page", "blue pencil", "red pen")
#: The media that keep an RGB input's colour; the others need a grey sketch.
ANY_CHANNELS = ("as drawn", "JPEG", "low-resolution scan", "high-resolution scan")


def media_variant(image, medium, *, seed=0, **options):
    """The sketch as it would look drawn or digitised with another medium.

    Parameters
    ----------
    image : float32 (H, W) in [0, 1]
        A sketch, dark ink on white paper (RGB too for ``"as drawn"``,
        ``"JPEG"`` and the scans).
    medium : str
        One of :data:`MEDIA`; the module docstring says what each does.
    seed : int
        Seeds the ranges a medium draws from (softening, JPEG quality, scale,
        lighting, noise, skips): the same seed gives the same pixels.
    **options
        Fix a medium's own settings instead of drawing them: ``strength``
        (pencil, soft pencil, blue pencil), ``sigma`` (soft pencil),
        ``colour`` and ``skip`` (ballpoint), ``width`` and ``darkness``
        (marker), ``paper``, ``noise`` and ``tint`` (photographed page),
        ``quality`` (JPEG), ``scale`` (scans), ``colour`` (red pen).

    Returns
    -------
    float32 in [0, 1]
        (H, W) for grey media, (H, W, 3) for those in :data:`COLOUR_MEDIA`;
        the scans return their new size.

    Raises
    ------
    InputError
        Unknown medium or option, an option out of range, or an image that is
        not a grey sketch where one is needed.

    References
    ----------
    .. [1] Arora et al., SketchSoup, 2017, section 3.1 (its input: scanned
       sketches, dark strokes on white).

    Examples
    --------
    >>> import numpy as np
    >>> sketch = np.ones((32, 32), np.float32)
    >>> sketch[10:12, 4:28] = 0.0
    >>> pencil = media_variant(sketch, "pencil")
    >>> float(pencil.min()), float(pencil.max())
    (0.6000000238418579, 1.0)
    >>> media_variant(sketch, "red pen").shape
    (32, 32, 3)
    >>> media_variant(sketch, "low-resolution scan", scale=0.5).shape
    (16, 16)
    """
    check_choice(medium, "medium", MEDIA)
    seed = check_int(seed, "seed", low=0)
    image = check_array_image(image, "image")
    if image.ndim == 3 and image.shape[2] == 4:
        image = image[..., :3]
    if image.ndim != 2 and medium not in ANY_CHANNELS:
        raise InputError(
            f"media_variant({medium!r}) needs a grey sketch (H, W), got shape {image.shape}; "
            "convert it with ss.load_sketches first"
        )
    render = _MEDIA[medium]
    accepted = [p for p in inspect.signature(render).parameters if p not in ("image", "rng")]
    unknown = sorted(set(options) - set(accepted))
    if unknown:
        known = ", ".join(accepted) or "none"
        raise InputError(f"medium {medium!r} has no option {unknown[0]!r}; its options: {known}")
    rng = np.random.default_rng(seed)
    out = render(np.asarray(image, np.float32), rng, **options)
    return np.clip(out, 0.0, 1.0).astype(np.float32)
