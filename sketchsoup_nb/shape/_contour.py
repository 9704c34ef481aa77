"""Silhouette masks and outer contours sampled evenly by arc length.

The contour is the first step of section 4.1 of the smooth-sequences paper
(``001_9ae74d06233276b4.txt``): "we first sample M = 100 evenly distributed
points on both contours", and of Ling and Jacobs' inner-distance shape
context (PAMI 2007), whose code takes the longest boundary of a binary mask.
"""

import cv2
import numpy as np
from scipy.ndimage import gaussian_filter1d

from .._images import to_uint8
from .._validate import check_array_image, check_choice, check_int, check_number
from ..errors import InputError

__all__ = ["contour", "foreground_mask"]

#: A pixel of a non-binary image is background when every channel is at least
#: this bright (the "object on a near-white background" case).
NEAR_WHITE = 0.95

#: Below this Otsu separability (between-class over total variance) a grey
#: image is not a silhouette: uniform noise or a smooth ramp scores 0.75, a
#: binary mask 1.0, the Weizmann horses on white 0.83 to 0.99.
MIN_SEPARABILITY = 0.8

#: The largest component must be this much larger than the runner-up;
#: otherwise "the" object is ambiguous and we refuse to pick one.
EQUAL_COMPONENTS = 0.8


def foreground_mask(image, *, threshold=None, name="image"):
    """Return the object of a foreground-segmented image as a bool mask.

    The rule, in order:

    1. an RGBA image whose alpha is not constant: the object is alpha > 0.5
       (or > ``threshold``);
    2. ``threshold`` given: grey values above and below it are the two sides;
    3. an image with exactly two grey levels (a binary mask, any polarity):
       split between them;
    4. an image whose border is mostly near-white (every channel >= 0.95,
       a photo with its background set to white): the object is every pixel
       that is not near-white;
    5. otherwise Otsu's threshold on the grey image, accepted only if it
       separates the image into two clear classes (separability >= 0.8);
       else an :class:`InputError` ("not a silhouette").

    In cases 2, 3 and 5 the object is the side that covers less of the
    image border, so white-on-black and black-on-white masks both work
    (MPEG-7 is white on black, the leaves and horse masks too).

    Parameters
    ----------
    image : ndarray
        (H, W), (H, W, 3) or (H, W, 4); bool, uint8, uint16 or float in [0, 1].
    threshold : float, optional
        Grey (or alpha) level in (0, 1) separating object and background.
    name : str
        Argument name used in error messages.

    Returns
    -------
    ndarray of bool, (H, W)

    Raises
    ------
    InputError
        If the image is not an image, or is not a silhouette (rule 5).
    """
    img = check_array_image(image, name, min_side=3)
    if threshold is not None:
        threshold = check_number(threshold, "threshold", low=0.0, high=1.0)
        if threshold in (0.0, 1.0):
            raise InputError("threshold must lie strictly between 0 and 1")
    if img.ndim == 3 and img.shape[2] == 4:
        alpha = img[:, :, 3]
        if float(alpha.min()) < float(alpha.max()):
            return alpha > (0.5 if threshold is None else threshold)
        img = img[:, :, :3]
    grey = img if img.ndim == 2 else img @ np.array([0.299, 0.587, 0.114], np.float32)
    if threshold is not None:
        return _object_side(grey > threshold)
    levels = np.unique(grey[:: max(1, grey.shape[0] // 64), :: max(1, grey.shape[1] // 64)])
    if levels.size <= 2:
        levels = np.unique(grey)
    if levels.size == 1:
        raise InputError(f"{name} is blank: every pixel has the value {float(levels[0]):g}")
    if levels.size == 2:
        return _object_side(grey > 0.5 * float(levels[0] + levels[1]))
    near_white = img.min(axis=2) >= NEAR_WHITE if img.ndim == 3 else img >= NEAR_WHITE
    if _border(near_white).mean() >= 0.5:
        return ~near_white
    g8 = to_uint8(grey)
    t, _ = cv2.threshold(g8, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    high = g8 > t
    sep = _separability(g8.astype(np.float64), high)
    if sep < MIN_SEPARABILITY:
        raise InputError(
            f"{name} is not a silhouette: it has {levels.size}+ grey levels, its border is not "
            f"near-white, and Otsu's threshold separates it poorly (separability {sep:.2f} < "
            f"{MIN_SEPARABILITY}); pass a binary mask, an RGBA image with alpha, or threshold="
        )
    return _object_side(high)


def _border(a):
    return np.concatenate([a[0], a[-1], a[1:-1, 0], a[1:-1, -1]])


def _object_side(above):
    # The background is whichever side owns most of the frame.
    return ~above if _border(above).mean() > 0.5 else above


def _separability(g, high):
    w1 = high.mean()
    if w1 in (0.0, 1.0):
        return 0.0
    var = g.var()
    if var == 0:
        return 0.0
    m0, m1 = g[~high].mean(), g[high].mean()
    return float(w1 * (1 - w1) * (m1 - m0) ** 2 / var)


def contour(image, M=100, *, threshold=None, holes=False, smooth=1.0, border="pad"):
    """Sample the outer contour of a silhouette at M points evenly spaced by arc length.

    The object is found by :func:`foreground_mask` (binary mask of either
    polarity, alpha channel, or object on a near-white background). Its
    largest 8-connected component is traced through the centres of its
    boundary pixels, lightly smoothed, and resampled.

    Orientation: counter-clockwise as seen on screen (image coordinates, y
    pointing down), i.e. the interior is on the left when walking along the
    contour and the shoelace area of the (x, y) points is negative. The first
    point is the one where the smoothed boundary is topmost (then leftmost);
    matching searches over every start point, so this choice only makes the
    output deterministic.

    Parameters
    ----------
    image : ndarray
        The silhouette; see :func:`foreground_mask`.
    M : int
        Number of samples (paper section 4.1: M = 100).
    threshold : float, optional
        Passed to :func:`foreground_mask`.
    holes : bool
        If True, return a list of loops: the outer contour first, then each
        hole of the component (interior on the left too, so holes run
        clockwise on screen); the M points are shared among the loops in
        proportion to their lengths, holes too short for 3 points are dropped.
    smooth : float
        Standard deviation, in pixels along the boundary, of the Gaussian
        applied to the traced boundary before resampling; 0 disables it.
        It removes the staircase of pixel boundaries, which otherwise puts
        45-degree noise into every tangent.
    border : {"pad", "raise"}
        An object touching the image frame (517 of the 1400 MPEG-7 images
        do) is by default closed along the frame, as if the image continued
        with background; ``"raise"`` makes it an error instead.

    Returns
    -------
    ndarray of float64, (M, 2)
        x, y pixel coordinates (or a list of such arrays with ``holes=True``).

    Raises
    ------
    InputError
        Blank or empty mask; not a silhouette; several components of nearly
        equal size (the runner-up has >= 80 % of the largest area); a
        boundary shorter than M pixels; an object touching the frame with
        ``border="raise"``.

    References
    ----------
    .. [1] Ling and Jacobs, "Shape classification using the inner-distance",
       PAMI 29(2), 2007, section 4 (100 contour samples).
    .. [2] Smooth image sequences paper, section 4.1 (M = 100).

    Examples
    --------
    >>> import numpy as np
    >>> mask = np.zeros((64, 64), bool)
    >>> mask[16:48, 8:56] = True
    >>> xy = contour(mask, M=40)
    >>> xy.shape
    (40, 2)
    """
    M = check_int(M, "M", low=3)
    smooth = check_number(smooth, "smooth", low=0.0)
    check_choice(border, "border", ("pad", "raise"))
    mask = foreground_mask(image, threshold=threshold)
    component = _largest_component(mask)
    if border == "raise" and _border(component).any():
        raise InputError(
            "the object touches the image border, so its outline there is unknown; pad the "
            "image with background or pass border='pad' to close it along the frame"
        )
    loops = _trace(component, holes)
    lengths = np.array([_perimeter(loop) for loop in loops])
    if lengths[0] < M:
        raise InputError(
            f"the shape is too small: its outline is {lengths[0]:.0f} pixels long, fewer than "
            f"M={M} samples; upscale the image or lower M"
        )
    if not holes:
        return _resample(_smooth(loops[0], smooth), M)
    counts = np.floor(M * lengths / lengths.sum()).astype(int)
    counts[0] += M - counts.sum()
    keep = [i for i in range(len(loops)) if counts[i] >= 3]
    counts[0] += sum(counts[i] for i in range(len(loops)) if i not in keep)
    return [_resample(_smooth(loops[i], smooth), int(counts[i])) for i in keep]


def _largest_component(mask):
    count, labels, stats, _ = cv2.connectedComponentsWithStats(
        mask.astype(np.uint8), connectivity=8
    )
    if count <= 1:
        raise InputError("the mask is empty: no object pixels were found")
    areas = stats[1:, cv2.CC_STAT_AREA]
    order = np.argsort(areas)[::-1]
    if areas.size > 1 and areas[order[1]] >= EQUAL_COMPONENTS * areas[order[0]]:
        raise InputError(
            f"the mask has {areas.size} separate objects and the two largest are nearly equal "
            f"({areas[order[0]]} and {areas[order[1]]} pixels), so there is no single shape; "
            "crop the image to one object or join the parts"
        )
    return labels == order[0] + 1


def _trace(component, holes):
    # One pixel of background around the frame so that a component touching
    # the border is traced along the frame instead of being cut open.
    padded = np.pad(component.astype(np.uint8), 1)
    mode = cv2.RETR_CCOMP if holes else cv2.RETR_EXTERNAL
    found, _ = cv2.findContours(padded, mode, cv2.CHAIN_APPROX_NONE)
    loops = [c[:, 0, :].astype(np.float64) - 1.0 for c in found if len(c) >= 3]
    if not loops:
        raise InputError("the object is a single pixel or a line: it has no outline to sample")
    areas = [signed_area(loop) for loop in loops]
    outer = int(np.argmax(np.abs(areas)))
    ordered = [loops[outer]] + [loops[i] for i in range(len(loops)) if i != outer]
    out = []
    for k, loop in enumerate(ordered):
        # Interior on the left on screen: negative shoelace area for the outer
        # loop, positive for holes (the hole's outside is the object).
        area = signed_area(loop)
        if (k == 0 and area > 0) or (k > 0 and area < 0):
            loop = loop[::-1]
        out.append(loop)
    return out


def signed_area(xy):
    """Shoelace area of a closed polygon; positive when its points run counter-clockwise.

    Counter-clockwise in x-right, y-up axes; in image axes (y down) a positive
    area runs clockwise on screen.

    Examples
    --------
    >>> import numpy as np
    >>> signed_area(np.array([[0, 0], [2, 0], [2, 1], [0, 1]], float))
    2.0
    """
    x, y = xy[:, 0], xy[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def _perimeter(xy):
    return float(np.linalg.norm(np.diff(xy, axis=0, append=xy[:1]), axis=1).sum())


def _smooth(xy, sigma):
    if sigma == 0 or len(xy) < 8:
        return xy
    return gaussian_filter1d(xy, sigma, axis=0, mode="wrap")


def _resample(xy, M):
    """M points evenly spaced by arc length along a closed polygon, from its topmost point."""
    start = int(np.lexsort((xy[:, 0], xy[:, 1]))[0])
    xy = np.roll(xy, -start, axis=0)
    closed = np.vstack([xy, xy[:1]])
    seg = np.linalg.norm(np.diff(closed, axis=0), axis=1)
    keep = np.concatenate([[True], seg > 1e-12])
    closed, seg = closed[keep], seg[seg > 1e-12]
    s = np.concatenate([[0.0], np.cumsum(seg)])
    targets = np.arange(M) * (s[-1] / M)
    return np.column_stack(
        [np.interp(targets, s, closed[:, 0]), np.interp(targets, s, closed[:, 1])]
    )
