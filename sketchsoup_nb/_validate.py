"""Input checks shared by every module.

Each helper names the offending argument (or file) in its message and says
what would be accepted, so that errors read like "sketches[3] is blank: no
ink pixels darker than 0.5". All of them raise :class:`InputError`.
"""

import math
import numbers
import os
from pathlib import Path

import numpy as np

from .errors import InputError

__all__ = [
    "MAX_PIXELS",
    "check_array_image",
    "check_choice",
    "check_finite",
    "check_int",
    "check_number",
    "check_path",
    "check_weights",
    "describe",
]

#: Largest image accepted, in pixels (width x height), when a check is given
#: no ``max_pixels``. It is read at every call, so changing it (as
#: ``sketchsoup_nb.io.MAX_PIXELS``, which reads and writes this value) takes
#: effect at once; the environment variable ``SKETCHSOUP_MAX_PIXELS`` sets it
#: at import.
MAX_PIXELS = int(os.environ.get("SKETCHSOUP_MAX_PIXELS", 40_000_000))


def describe(name):
    """Return ``name`` quoted as it appears in messages (str or Path)."""
    return f"'{name}'" if isinstance(name, Path) else str(name)


def check_path(path, name="path", *, kind="any"):
    """Return ``path`` as a :class:`Path` after checking that it exists and is what is wanted.

    Parameters
    ----------
    path : str or os.PathLike
        The path to check.
    name : str
        How the path is named in messages (``"image file"``).
    kind : {"any", "file", "dir"}
        What the path must be; ``"file"`` is a regular file, not a pipe, a
        device or a socket.

    Raises
    ------
    InputError
        With the true reason: a link that leads nowhere (broken, or a loop),
        a path that does not exist, a folder where a file is wanted, a pipe
        or device, a file where a folder is wanted.

    Examples
    --------
    >>> import os, tempfile
    >>> loop = os.path.join(tempfile.mkdtemp(), "loop.png")
    >>> os.symlink(loop, loop)
    >>> check_path(loop, "image file", kind="file")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    sketchsoup_nb.errors.InputError: image file '...loop.png' is a link that leads nowhere ...
    """
    if not isinstance(path, str | os.PathLike):
        raise InputError(f"{name} must be a file or folder path, got {type(path).__name__}")
    p = Path(path)
    if p.is_symlink() and not p.exists():
        raise InputError(
            f"{name} '{p}' is a link that leads nowhere (its target is missing, or the link "
            "points back to itself): fix or remove the link"
        )
    if not p.exists():
        raise InputError(f"{name} '{p}' does not exist: check the spelling or the path")
    if kind == "file" and p.is_dir():
        raise InputError(f"{name} '{p}' is a folder, not a file")
    if kind == "file" and not p.is_file():
        raise InputError(
            f"{name} '{p}' is not a regular file (a pipe, a device or a socket): copy it to a file"
        )
    if kind == "dir" and not p.is_dir():
        raise InputError(f"{name} '{p}' is not a folder")
    return p


def check_choice(value, name, choices):
    """Return ``value`` if it is one of ``choices``."""
    if value not in choices:
        options = ", ".join(repr(c) for c in choices)
        raise InputError(f"{name} must be one of {options}; got {value!r}")
    return value


def check_int(value, name, *, low=None, high=None):
    """Return ``value`` as an int in ``[low, high]`` (bounds included when given)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise InputError(f"{name} must be an integer, got {value!r}")
    value = int(value)
    if (low is not None and value < low) or (high is not None and value > high):
        raise InputError(f"{name} must be {_range_text(low, high)}, got {value}")
    return value


def check_number(value, name, *, low=None, high=None):
    """Return ``value`` as a finite float in ``[low, high]``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise InputError(f"{name} must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise InputError(f"{name} must be finite, got {value}")
    if (low is not None and value < low) or (high is not None and value > high):
        raise InputError(f"{name} must be {_range_text(low, high)}, got {value:g}")
    return value


def _range_text(low, high):
    if low is not None and high is not None:
        return f"between {low} and {high}"
    if low is not None:
        return f">= {low}"
    return f"<= {high}"


def check_finite(array, name):
    """Raise if ``array`` holds NaN or infinity; say where the first one is."""
    array = np.asarray(array)
    if array.dtype.kind in "fc":
        bad = ~np.isfinite(array)
        if bad.any():
            where = tuple(int(i) for i in np.argwhere(bad)[0])
            raise InputError(
                f"{name} contains {int(bad.sum())} NaN or infinite value(s), the first at "
                f"index {where}: replace them before passing the array"
            )
    return array


def _check_image_shape(image, name, *, min_side=8, max_pixels=None):
    """Check an image array's shape: (H, W), (H, W, 3) or (H, W, 4), within the size limits.

    Returns the array, an (H, W, 1) one as (H, W).
    """
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    if image.ndim not in (2, 3) or (image.ndim == 3 and image.shape[2] not in (3, 4)):
        raise InputError(
            f"{name} must have shape (H, W), (H, W, 3) or (H, W, 4), got {image.shape}"
        )
    h, w = image.shape[:2]
    if min(h, w) < min_side:
        raise InputError(
            f"{name} is {w}x{h} pixels: images must be at least {min_side} pixels on each side"
        )
    limit = max_pixels if max_pixels is not None else MAX_PIXELS
    if h * w > limit:
        raise InputError(
            f"{name} has {h * w / 1e6:.1f} megapixels, over the limit of {limit / 1e6:.1f}: "
            "resize it, or raise max_pixels"
        )
    return image


def check_array_image(image, name, *, min_side=8, max_pixels=None):
    """Check an in-memory image and return it as float32 in [0, 1].

    Accepts bool, uint8, uint16 and float arrays of shape (H, W), (H, W, 1),
    (H, W, 3) or (H, W, 4). Integer images are scaled by their type's maximum;
    float images must already lie in [0, 1]. Channels are kept (RGB order).
    """
    if not isinstance(image, np.ndarray):
        try:
            image = np.asarray(image)
        except Exception as exc:
            raise InputError(f"{name} is not an image array: {exc}") from None
    if image.dtype == object or image.dtype.kind not in "biuf":
        raise InputError(f"{name} must be a numeric image array, got dtype {image.dtype}")
    image = _check_image_shape(image, name, min_side=min_side, max_pixels=max_pixels)
    if image.dtype == bool:
        return image.astype(np.float32)
    if image.dtype.kind in "iu":
        # White is the type's unsigned maximum: 8 and 16 bits only (exact in float32).
        top = {1: 255.0, 2: 65535.0}.get(image.dtype.itemsize)
        if top is None:
            raise InputError(f"{name} has dtype {image.dtype}; use uint8, uint16 or float")
        if image.dtype.kind == "i" and image.min() < 0:
            raise InputError(
                f"{name} has negative pixel values; expected 0 to {np.iinfo(image.dtype).max}"
            )
        out = image.astype(np.float32)  # one float copy, divided in place
        return np.divide(out, np.float32(top), out=out)
    check_finite(image, name)
    lo, hi = float(image.min()), float(image.max())
    if lo < 0.0 or hi > 1.0:
        raise InputError(
            f"{name} is a float image with values in [{lo:g}, {hi:g}]; float images must lie "
            "in [0, 1] (divide by 255 for 8-bit data)"
        )
    return image.astype(np.float32, copy=False)


def check_weights(weights, name, n, *, tol=1e-6):
    """Return ``weights`` as float64 (n,) non-negative summing to 1.

    Weights that sum to 1 within ``tol`` are renormalised; otherwise an error.
    Text, complex numbers and other non-real values are refused, never cast.

    Examples
    --------
    >>> check_weights([0.25, 0.75], "weights", 2)
    array([0.25, 0.75])
    >>> check_weights([0.5, 0.5j], "weights", 2)
    Traceback (most recent call last):
    ...
    sketchsoup_nb.errors.InputError: weights must be real numbers, got complex values
    """
    try:
        raw = np.asarray(weights)
    except (ValueError, TypeError):
        raise InputError(
            f"{name} must be {n} numbers, one per sketch; got {weights!r:.80}"
        ) from None
    if raw.dtype.kind not in "biuf":
        kind = {"c": "complex values", "U": "text", "S": "bytes", "O": "objects"}.get(
            raw.dtype.kind, f"values of type {raw.dtype}"
        )
        raise InputError(f"{name} must be real numbers, got {kind}")
    w = raw.astype(np.float64)
    if w.shape != (n,):
        raise InputError(f"{name} must have {n} entries, one per sketch; got shape {w.shape}")
    check_finite(w, name)
    if (w < 0).any():
        i = int(np.argmin(w))
        raise InputError(f"{name}[{i}] is negative ({w[i]:g}); weights must be >= 0")
    total = float(w.sum())
    if abs(total - 1.0) > tol:
        raise InputError(f"{name} must sum to 1, got {total:g}")
    return w / total
