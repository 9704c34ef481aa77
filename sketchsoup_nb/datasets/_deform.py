"""Known smooth deformations of a sketch, for measuring registration error.

A real sketch is warped by a smooth random field whose largest displacement is
a given fraction of the image size; some strokes are erased and some hatching
is added, so the pair looks like two drawings of one thing. The true
correspondence of every pixel is known.
"""

from dataclasses import dataclass

import cv2
import numpy as np

from .._fields import invert, sample
from .._images import UINT8_MAX, to_uint8
from .._validate import check_int, check_number
from ..errors import InputError
from ..io import INK_THRESHOLD

#: Grey level (0..255) of the added hatching strokes.
HATCH_LEVEL = 110
#: Half the side of the hatched patch, as a fraction of the drawing's box.
HATCH_PATCH = 0.12
# Pixel amounts below are for a 512-pixel image and scale with its size.
_REF_SIZE = 512.0
#: Spacing of the hatching strokes and radius of an erased disc, in pixels at
#: 512 px (never below 3 px).
HATCH_SPACING, ERASE_RADIUS = 9.0, 8


def endpoint_error(field, points, targets):
    """Median end-point error of a displacement field at known correspondences.

    Each point ``p`` is moved by the field at its nearest pixel, and compared
    with its true partner: ``median |p + field[round(p)] - target|``.

    Parameters
    ----------
    field : (H, W, 2) array
        Forward displacement (x, y) of every pixel, as
        :meth:`SketchSpace.warp_field` returns it.
    points, targets : (K, 2) arrays
        Pixel positions (x, y) and where they truly land.

    Returns
    -------
    float
        In pixels.

    Raises
    ------
    InputError
        No points, or shapes that do not fit.

    Examples
    --------
    >>> import numpy as np
    >>> field = np.zeros((8, 8, 2), np.float32); field[..., 0] = 1.0
    >>> endpoint_error(field, [[2.0, 3.0], [4.0, 4.0]], [[3.0, 3.0], [5.0, 6.0]])
    1.0
    """
    field = np.asarray(field)
    points = np.asarray(points, np.float64)
    targets = np.asarray(targets, np.float64)
    if field.ndim != 3 or field.shape[2] != 2:
        raise InputError(f"field must be an (H, W, 2) displacement field, got {field.shape}")
    if points.ndim != 2 or points.shape[1] != 2 or points.shape != targets.shape:
        raise InputError(
            f"points and targets must be two (K, 2) arrays, got {points.shape} and {targets.shape}"
        )
    if len(points) == 0:
        raise InputError("endpoint_error needs at least one point")
    h, w = field.shape[:2]
    xi = np.clip(np.rint(points[:, 0]).astype(int), 0, w - 1)
    yi = np.clip(np.rint(points[:, 1]).astype(int), 0, h - 1)
    moved = points + field[yi, xi]
    return float(np.median(np.hypot(*(moved - targets).T)))


@dataclass
class DeformedPair:
    """A sketch, its deformed copy, and the true forward displacement.

    ``truth[y, x]`` is where pixel (x, y) of ``original`` lands in
    ``deformed``, minus (x, y): the field a registration of original onto
    deformed should recover.
    """

    original: np.ndarray
    deformed: np.ndarray
    truth: np.ndarray
    amplitude: float

    def registration_error(self, field):
        """Median end-point error of ``field`` at the ink pixels of the original.

        Parameters
        ----------
        field : (H, W, 2) array
            A forward displacement of the original onto the deformed copy,
            e.g. ``ss.register([pair.original, pair.deformed]).warp_field(0, 1)``.

        Returns
        -------
        float
            In pixels (see :func:`endpoint_error`); 0 for the true field.
        """
        ys, xs = np.nonzero(self.original < INK_THRESHOLD)
        points = np.stack([xs, ys], 1).astype(np.float64)
        return endpoint_error(field, points, points + self.truth[ys, xs])

    def clicks(self, k=4):
        """k far-apart ink points of the original and their true partners, as a user clicks them.

        The first is the ink point nearest the top-left corner; each next one
        is the ink point farthest from those chosen. Only points whose
        partner lies on the canvas are chosen: a user clicks what both
        drawings show.

        Parameters
        ----------
        k : int
            How many clicks.

        Returns
        -------
        list of (x, y, x', y')
            In the form ``ss.register`` takes for one pair.
        """
        k = check_int(k, "k", low=1)
        ys, xs = np.nonzero(self.original < INK_THRESHOLD)
        h, w = self.original.shape
        tx, ty = xs + self.truth[ys, xs, 0], ys + self.truth[ys, xs, 1]
        inside = (tx >= 0) & (tx <= w - 1) & (ty >= 0) & (ty <= h - 1)
        pts = np.stack([xs[inside], ys[inside]], 1).astype(np.float64)
        chosen = [pts[np.argmin(pts[:, 0] + pts[:, 1])]]
        for _ in range(k - 1):
            d = np.min(np.linalg.norm(pts[:, None] - np.array(chosen)[None], axis=2), 1)
            chosen.append(pts[np.argmax(d)])
        chosen = np.array(chosen)
        t = self.truth[chosen[:, 1].astype(int), chosen[:, 0].astype(int)]
        return [(x, y, x + dx, y + dy) for (x, y), (dx, dy) in zip(chosen, t, strict=True)]


def _smooth_field(shape, amplitude_px, rng, *, knots=4):
    """A smooth random displacement field with max magnitude ``amplitude_px``."""
    h, w = shape
    coarse = rng.normal(size=(knots, knots, 2)).astype(np.float32)
    # Bicubic upsampling of a few random knots: smooth, bend-like warps.
    field = cv2.resize(coarse, (w, h), interpolation=cv2.INTER_CUBIC)
    mag = np.hypot(field[..., 0], field[..., 1]).max()
    return field * np.float32(amplitude_px / max(mag, 1e-9))


def _hatch(image, rng, scale):
    """Draw a patch of parallel hatching strokes inside the drawing's box."""
    out = to_uint8(image)
    ys, xs = np.nonzero(image < INK_THRESHOLD)
    if len(xs) == 0:
        return image
    x0, x1, y0, y1 = xs.min(), xs.max(), ys.min(), ys.max()
    cx = rng.uniform(x0 + 0.2 * (x1 - x0), x1 - 0.2 * (x1 - x0))
    cy = rng.uniform(y0 + 0.3 * (y1 - y0), y1 - 0.2 * (y1 - y0))
    size = HATCH_PATCH * max(x1 - x0, y1 - y0)
    angle = rng.uniform(0.6, 1.0)
    gap = max(3.0, HATCH_SPACING * scale)
    for t in np.arange(-size, size, gap):
        dx, dy = np.cos(angle), np.sin(angle)
        px, py = cx + t * -dy, cy + t * dx
        half = size * np.sqrt(max(0.0, 1 - (t / size) ** 2))
        p0 = (int(px - half * dx), int(py - half * dy))
        p1 = (int(px + half * dx), int(py + half * dy))
        cv2.line(out, p0, p1, HATCH_LEVEL, 1, cv2.LINE_AA)
    return out.astype(np.float32) / np.float32(UINT8_MAX)


def _erase(image, rng, fraction, scale):
    """Whiten a few discs over strokes: strokes drawn in one sketch only."""
    out = image.copy()
    ys, xs = np.nonzero(image < INK_THRESHOLD)
    if len(xs) == 0 or fraction <= 0:
        return out
    radius = max(3, int(ERASE_RADIUS * scale))
    n = max(1, int(fraction * len(xs) / (radius * 2.5)))
    pick = rng.choice(len(xs), size=min(n, len(xs)), replace=False)
    for k in pick:
        cv2.circle(out, (int(xs[k]), int(ys[k])), radius, 1.0, -1)
    return out


def deformed_pair(image, amplitude=0.06, *, seed=0, erase=0.05, hatching=True):
    """Deform a sketch by a known smooth warp, erase strokes, add hatching.

    Parameters
    ----------
    image : float32 (H, W)
        A sketch in [0, 1], ink dark.
    amplitude : float
        Largest displacement as a fraction of max(H, W) (0.06 is 6 %).
    seed : int
    erase : float
        Rough fraction of ink to erase from the deformed copy.
    hatching : bool
        Add a patch of hatching to the deformed copy.

    Returns
    -------
    DeformedPair
    """
    check_number(amplitude, "amplitude", low=0.0, high=0.5)
    check_int(seed, "seed", low=0)
    check_number(erase, "erase", low=0.0, high=0.9)
    rng = np.random.default_rng(seed)
    h, w = image.shape
    backward = _smooth_field((h, w), amplitude * max(h, w), rng)
    deformed = sample(image, backward)
    scale = max(h, w) / _REF_SIZE
    deformed = _erase(deformed, rng, erase, scale)
    if hatching:
        deformed = _hatch(deformed, rng, scale)
    truth = invert(backward)
    return DeformedPair(np.asarray(image, np.float32), deformed, truth, float(amplitude))
