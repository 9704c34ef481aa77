"""What a viewer sees in a morph, measured on its frames (issue 15).

Four measures of rendered frames, independent of how the morph was made, so
that the same numbers can be taken before and after a change of the morph:

- :func:`frame_masks`: each frame's silhouette, by the rule the sequence
  uses to find the object in its input images;
- :func:`popping`: how much larger a silhouette change between two
  consecutive frames is than the typical change within the same image pair
  (legs snapping into place at the sequence images score high, an evenly
  moving morph stays near 1);
- :func:`enclosed_background`: background enclosed by the object (white
  patches inside a body), over the object's area;
- :func:`chroma_magnitudes`: the object's mean CIELAB chroma magnitude per
  frame (a colour that greys out in the middle of a morph dips).
"""

import numpy as np
from scipy import ndimage

from .._images import UINT8_MAX
from .._validate import check_int
from ..errors import InputError
from ..shape import foreground_mask
from ._appearance import to_lab

__all__ = ["chroma_magnitudes", "enclosed_background", "frame_masks", "popping"]


def _as_unit(image):
    img = np.asarray(image)
    if img.dtype == np.uint8:
        return img.astype(np.float64) / UINT8_MAX
    return img.astype(np.float64)


def frame_masks(frames, backgrounds):
    """The object's silhouette in each frame, found as the sequence finds it in its images.

    Each frame is first expressed relative to its background colour: every
    channel becomes ``1 - |value - background|``, so the background turns
    white and a frame already on white is unchanged. Then
    ``shape.foreground_mask`` (the rule ``Sequence.from_images`` applies to
    its images) gives the object. For a photo on white, such as the horses,
    that is its near-white rule: a pixel is background when every channel is
    within 5 % of the background colour. For a binary mask it splits between
    the two levels. Measuring the sequence images with this same function
    (their backgrounds being ``Sequence.backgrounds``) measures images and
    frames alike. A frame that is background everywhere has an empty mask.

    Parameters
    ----------
    frames : sequence of ndarray, (H, W, 3)
        RGB, uint8 or float in [0, 1].
    backgrounds : array-like, (3,) or (len(frames), 3)
        The background colour of every frame, or one per frame, in the
        frames' own range (0-255 for uint8 frames, [0, 1] for floats).

    Returns
    -------
    list of ndarray of bool, (H, W)

    References
    ----------
    .. [1] Smooth image sequences paper, section 7.1 (morphs), seen as
       issue 15 measures them.

    Examples
    --------
    >>> import numpy as np
    >>> frame = np.full((8, 8, 3), 200, np.uint8)
    >>> frame[2:5, 3:6] = (30, 90, 160)
    >>> int(frame_masks([frame], (200, 200, 200))[0].sum())
    9
    """
    frames = list(frames)
    bgs = np.asarray(backgrounds, np.float64)
    if bgs.ndim == 1:
        bgs = np.broadcast_to(bgs, (len(frames), bgs.shape[0]))
    if bgs.shape != (len(frames), 3):
        raise InputError(
            f"backgrounds must be one RGB colour or one per frame ({len(frames)}), "
            f"got shape {np.asarray(backgrounds).shape}"
        )
    out = []
    for k, frame in enumerate(frames):
        img = np.asarray(frame)
        if img.ndim != 3 or img.shape[2] != 3:
            raise InputError(f"frames[{k}] must be an (H, W, 3) RGB image, got {img.shape}")
        bg = bgs[k] / UINT8_MAX if img.dtype == np.uint8 else bgs[k]
        relative = np.clip(1.0 - np.abs(_as_unit(img) - bg), 0.0, 1.0)
        if relative.min() == relative.max():
            out.append(np.zeros(img.shape[:2], bool))  # one colour: nothing stands out
        else:
            out.append(foreground_mask(relative, name=f"frames[{k}]"))
    return out


def popping(masks, steps):
    """Silhouette change between consecutive frames over the typical change of their pair.

    The change between frames j and j + 1 is the area of their symmetric
    difference (XOR) over the mean of the two masks' areas. Frames
    ``k * steps`` to ``(k + 1) * steps`` go from sequence image k to k + 1,
    so pair k owns the ``steps`` changes ``k * steps ... (k + 1) * steps - 1``;
    each change is divided by the median of its pair's changes. An evenly
    moving morph has ratios near 1; a limb that snaps into place at a
    sequence image makes the change next to it many times its pair's median.

    A pair with no motion (median change 0) is compared with the median
    change of the whole morph instead; when nothing moves anywhere (a morph
    of an image to itself), a change of 0 scores 1 (as even as a morph can
    be) and any other change scores infinity (a jump out of stillness).

    Parameters
    ----------
    masks : sequence of ndarray of bool, (H, W)
        The silhouettes of ``(N - 1) * steps + 1`` consecutive frames (see
        :func:`frame_masks`).
    steps : int
        Frames per image pair, as given to ``Sequence.frames``.

    Returns
    -------
    worst : float
        The largest ratio: the morph's popping.
    ratios : ndarray of float64, ((N - 1) * steps,)
        Each change over its pair's median.

    References
    ----------
    .. [1] Issue 15, "Popping": the measure and its targets (median over
       morphs <= 2, worst <= 3).

    Examples
    --------
    A square moving one pixel per frame, then jumping four:

    >>> import numpy as np
    >>> masks = []
    >>> for x in (0, 1, 2, 3, 7):
    ...     m = np.zeros((10, 20), bool)
    ...     m[2:8, x + 2 : x + 8] = True
    ...     masks.append(m)
    >>> worst, ratios = popping(masks, 4)
    >>> ratios.round(2).tolist()
    [1.0, 1.0, 1.0, 4.0]
    >>> float(worst)
    4.0
    """
    steps = check_int(steps, "steps", low=1)
    masks = [np.asarray(m, bool) for m in masks]
    if len(masks) < 2 or (len(masks) - 1) % steps:
        raise InputError(
            f"popping needs (N - 1) * steps + 1 masks with N >= 2, got {len(masks)} for "
            f"steps={steps}"
        )
    areas = np.array([m.sum() for m in masks], np.float64)
    xor = np.array(
        [np.logical_xor(a, b).sum() for a, b in zip(masks[:-1], masks[1:], strict=True)],
        np.float64,
    )
    mean_area = 0.5 * (areas[:-1] + areas[1:])
    changes = np.divide(xor, mean_area, out=np.zeros_like(xor), where=mean_area > 0)
    per_pair = changes.reshape(-1, steps)
    reference = np.median(per_pair, axis=1)
    reference[reference == 0] = np.median(changes)
    reference = np.repeat(reference, steps)
    ratios = np.where(changes == 0, 1.0, np.inf)
    moving = reference > 0
    ratios[moving] = changes[moving] / reference[moving]
    return float(ratios.max()), ratios


def enclosed_background(mask):
    """Background pixels enclosed by the object, over the object's area.

    The enclosed background is every background pixel not connected to the
    image border (4-connected, so that an 8-connected outline closes it):
    the holes of the silhouette. 0 for an empty mask.

    Parameters
    ----------
    mask : ndarray of bool, (H, W)

    Returns
    -------
    float

    References
    ----------
    .. [1] Issue 15, "Background inside the body" (target: the worst frame at
       most the worst sequence image plus 0.001).

    Examples
    --------
    >>> import numpy as np
    >>> ring = np.zeros((7, 7), bool)
    >>> ring[1:6, 1:6] = True
    >>> ring[3, 3] = False
    >>> enclosed_background(ring)
    0.041666666666666664
    """
    mask = np.asarray(mask, bool)
    area = int(mask.sum())
    if area == 0:
        return 0.0
    holes = ndimage.binary_fill_holes(mask) & ~mask
    return float(holes.sum()) / area


def chroma_magnitudes(frames, masks):
    """Mean CIELAB chroma magnitude sqrt(a^2 + b^2) of the object in each frame.

    Parameters
    ----------
    frames : sequence of ndarray, (H, W, 3)
        RGB, uint8 or float in [0, 1].
    masks : sequence of ndarray of bool, (H, W)
        The object in each frame (see :func:`frame_masks`).

    Returns
    -------
    ndarray of float64, (len(frames),)
        The mean over the object's pixels of each pixel's chroma magnitude;
        NaN where the mask is empty.

    References
    ----------
    .. [1] Smooth image sequences paper, section 6.2 (colour in CIELAB);
       issue 15, "Colour greys out" (target: no in-between frame below the
       less saturated end).

    Examples
    --------
    >>> import numpy as np
    >>> grey = np.full((4, 4, 3), 128, np.uint8)
    >>> float(chroma_magnitudes([grey], [np.ones((4, 4), bool)])[0]) < 1e-3
    True
    """
    frames, masks = list(frames), list(masks)
    if len(frames) != len(masks):
        raise InputError(f"{len(frames)} frames but {len(masks)} masks")
    out = np.full(len(frames), np.nan)
    for k, (frame, mask) in enumerate(zip(frames, masks, strict=True)):
        mask = np.asarray(mask, bool)
        if mask.any():
            ab = to_lab(frame)[mask][:, 1:].astype(np.float64)
            out[k] = float(np.hypot(ab[:, 0], ab[:, 1]).mean())
    return out
