"""The one rule by which the package turns float images into 8-bit ones.

A float image in [0, 1] becomes uint8 by clipping to [0, 1], scaling by
:data:`UINT8_MAX` and rounding half to even (``np.rint``, the rounding
OpenCV's ``saturate_cast`` uses too); values already on the 0..255 scale
(blended colours) are rounded the same way and saturated. Every writer,
picture and widget goes through these two functions, so a grey level never
depends on which module produced it.
"""

import cv2
import numpy as np

__all__ = ["UINT8_MAX", "drawable_text", "fit_text", "levels_to_uint8", "put_text", "to_uint8"]

#: The 8-bit value of white paper (float intensity 1.0).
UINT8_MAX = 255


def to_uint8(image):
    """A float image in [0, 1] as uint8: clipped, scaled by 255, rounded half to even.

    Parameters
    ----------
    image : array_like
        Float values; those outside [0, 1] are clipped.

    Returns
    -------
    numpy.ndarray
        uint8, of the same shape.

    Examples
    --------
    >>> import numpy as np
    >>> to_uint8(np.array([-0.2, 0.0, 0.5, 0.999, 1.0, 1.5], np.float32)).tolist()
    [0, 0, 128, 255, 255, 255]
    """
    return levels_to_uint8(np.clip(image, 0.0, 1.0) * UINT8_MAX)


def levels_to_uint8(values):
    """Float values on the 0..255 scale as uint8: rounded half to even, saturated.

    Examples
    --------
    >>> import numpy as np
    >>> levels_to_uint8(np.array([-3.0, 0.5, 1.5, 127.49, 300.0])).tolist()
    [0, 0, 2, 127, 255]
    """
    return np.clip(np.rint(values), 0, UINT8_MAX).astype(np.uint8)


def drawable_text(text):
    """``text`` as OpenCV's Hershey fonts can draw it: ASCII, anything else as ``?``.

    OpenCV draws only ASCII and crashes the process (a segmentation fault,
    not an exception) on a string with lone surrogates, which is what Python
    makes of a file name that is not UTF-8.
    """
    return str(text).encode("ascii", "replace").decode("ascii")


def put_text(image, text, org, scale, colour, thickness=1):
    """Draw one line of text (Hershey simplex, anti-aliased) on a uint8 picture, in place.

    Every picture in the package labels itself through this, so no caption
    (a file name, a user's label) can crash the drawing.
    """
    cv2.putText(
        image,
        drawable_text(text),
        (int(org[0]), int(org[1])),
        cv2.FONT_HERSHEY_SIMPLEX,
        scale,
        colour,
        thickness,
        cv2.LINE_AA,
    )


#: The smallest font scale a caption is shrunk to before it is cut (about 7 px high).
MIN_TEXT_SCALE = 0.3


def fit_text(text, width, scale):
    """A caption and font scale that fit ``width`` pixels: shrunk first, cut last.

    The text keeps ``scale`` when it fits; otherwise the scale shrinks to fit,
    down to :data:`MIN_TEXT_SCALE`, and only a caption still too wide is cut,
    its end replaced by ``~``. So "aligned: fish_0023" stays whole under a
    thumbnail instead of becoming "aligned: fish_0".
    """
    text = drawable_text(text)

    def wide(t, s):
        return cv2.getTextSize(t, cv2.FONT_HERSHEY_SIMPLEX, s, 1)[0][0]

    w = wide(text, scale)
    if w <= width:
        return text, scale
    scale = max(MIN_TEXT_SCALE, scale * width / w)
    while scale > MIN_TEXT_SCALE and wide(text, scale) > width:
        scale = max(MIN_TEXT_SCALE, scale * 0.95)  # the font's width is not quite linear
    while len(text) > 1 and wide(text, scale) > width:
        text = text[:-2] + "~"
    return text, scale
