"""Synthetic collections of foreground-segmented objects with hidden shape parameters.

The smooth-sequences method (paper ``001``, sections 3 and 4) takes a collection
of segmented photos of one kind of object in many shapes and orders them by how
smoothly their outlines change. To test that ordering we need collections whose
true order is known: every image here is a smooth parametric outline (a leaf, a
bottle, a fish) drawn under a random similarity transform, and the hidden
parameters and the transform are returned with the pictures.
"""

import colorsys
import csv
import math
import pathlib
from dataclasses import dataclass

import cv2
import numpy as np

from .._validate import check_choice, check_int
from ..errors import InputError

__all__ = ["SILHOUETTE_FAMILIES", "SyntheticSilhouettes", "synthetic_silhouettes"]

SILHOUETTE_FAMILIES = ("leaf", "bottle", "fish")

_PARAM_NAMES = {
    "leaf": ("aspect", "base", "tip", "lobing"),
    "bottle": ("neck", "shoulder", "width", "waist"),
    "fish": ("depth", "fork", "fins"),
}
_BACKGROUNDS = ("white", "textured", "alpha")
_MAX_N = 100_000
_MIN_SIZE, _MAX_SIZE = 32, 4096
_MAX_ROTATION_DEG = 30.0
_MIN_SCALE = 0.75
# A pixel whose coverage is at least one half belongs to the mask; blended on
# white at that coverage an object channel of 212 gives at most 234, so every
# mask pixel keeps its brightest channel <= 235 and a white threshold works.
_OBJECT_MAX = 212.0
_OBJECT_MIN = 8.0
_FIXED_POINT_BITS = 3
# Per image: colour offsets, light direction, stripe phase, label hue, then a
# 6 x 6 grid of noise for the texture.
_APPEARANCE_DRAWS = 6 + 36


@dataclass(repr=False)
class SyntheticSilhouettes:
    """A generated collection of segmented objects and its ground truth.

    Attributes
    ----------
    family : str
        One of :data:`SILHOUETTE_FAMILIES`.
    images : list of ndarray
        ``uint8`` images of shape ``(size, size, 3)`` (RGB), or
        ``(size, size, 4)`` (RGBA) when generated with ``background="alpha"``.
    masks : list of ndarray
        ``bool`` arrays of shape ``(size, size)``: the pixels at least half
        covered by the object.
    params : ndarray
        ``float64`` array of shape ``(n, D)``, the hidden shape parameters in
        ``[0, 1]``; column ``j`` is named ``param_names[j]``.
    param_names : tuple of str
        The names of the ``D`` hidden parameters of the family.
    transforms : ndarray
        ``float64`` array of shape ``(n, 2, 3)``. ``transforms[i]`` maps the
        pixel coordinates ``(x, y, 1)`` of the canonical placement (the shape
        centred and upright, as drawn with ``transform=False``) to the pixel
        coordinates of image ``i``; its 2x2 part is a rotation times a uniform
        scale, times ``diag(-1, 1)`` when the image is mirrored.
    names : list of str
        Image ids, ``"<family>_0000"`` and up: unique, and sorting them gives
        the order of ``images``.
    seed : int
        The seed the collection was generated from.
    """

    family: str
    images: list[np.ndarray]
    masks: list[np.ndarray]
    params: np.ndarray
    param_names: tuple[str, ...]
    transforms: np.ndarray
    names: list[str]
    seed: int

    def __len__(self):
        return len(self.images)

    def __repr__(self):
        shape = self.images[0].shape if self.images else ()
        return (
            f"SyntheticSilhouettes(family={self.family!r}, n={len(self.images)}, "
            f"image_shape={shape}, param_names={self.param_names}, seed={self.seed})"
        )

    def _param_index(self, param):
        """The column of ``params`` named by ``param`` (an index or a name)."""
        if isinstance(param, str):
            check_choice(param, "param", self.param_names)
            return self.param_names.index(param)
        return check_int(param, "param", low=0, high=len(self.param_names) - 1)

    def values(self, param=0):
        """The hidden parameter ``param`` of every image, by id.

        Parameters
        ----------
        param : int or str
            A column of :attr:`params`, by index or by name.

        Returns
        -------
        dict
            ``{name: float}`` in the order of :attr:`names`.
        """
        column = self._param_index(param)
        return {n: float(v) for n, v in zip(self.names, self.params[:, column], strict=True)}

    def extremes(self, param=0):
        """The ids of the images with the lowest and the highest value of ``param``.

        Ties go to the image that comes first in :attr:`names`.

        Examples
        --------
        >>> coll = synthetic_silhouettes(5, "leaf", size=48, dims=1)
        >>> lo, hi = coll.extremes()
        >>> coll.values()[lo], coll.values()[hi]
        (0.0, 1.0)
        """
        values = self.params[:, self._param_index(param)]
        return self.names[int(np.argmin(values))], self.names[int(np.argmax(values))]

    def kendall_tau(self, ids, param=0):
        """How well a sequence of images is ordered by the hidden parameter ``param``.

        Kendall's rank correlation between the position of each image in
        ``ids`` and its value of ``param``: 1 when the sequence sorts the
        images by it, -1 when it sorts them backwards, near 0 for no order.

        Parameters
        ----------
        ids : sequence of str
            Image ids (:attr:`names`), e.g. ``coll.smooth_path(*data.extremes())``.
        param : int or str
            A column of :attr:`params`, by index or by name.

        Returns
        -------
        float

        Raises
        ------
        InputError
            An id that is not an image of this collection, or fewer than two ids.

        Examples
        --------
        >>> coll = synthetic_silhouettes(6, "leaf", size=48, dims=1)
        >>> by_value = sorted(coll.names, key=coll.values().get)
        >>> round(coll.kendall_tau(by_value), 9), round(coll.kendall_tau(by_value[::-1]), 9)
        (1.0, -1.0)
        """
        from scipy.stats import kendalltau

        values = self.values(param)
        ids = list(ids)
        for i in ids:
            if i not in values:
                raise InputError(f"ids holds {i!r}, which is not an image of this collection")
        if len(ids) < 2:
            raise InputError(f"kendall_tau needs at least two ids, got {len(ids)}")
        return float(kendalltau(np.arange(len(ids)), [values[i] for i in ids]).statistic)

    def save(self, folder):
        """Write the images as PNG files and the ground truth as ``params.csv``.

        Parameters
        ----------
        folder : str or path-like
            Destination folder; it is created (with its parents) if missing.
            Existing files of the same names are overwritten.

        Returns
        -------
        list of pathlib.Path
            The PNG files, ``<name>.png`` in the order of :attr:`names`, then
            ``params.csv``. Its columns are ``name``, one per hidden parameter,
            and ``m00, m01, m02, m10, m11, m12`` (the rows of the transform);
            numbers are written with full precision, so they read back exactly.

        Raises
        ------
        OSError
            If a file cannot be written.

        Examples
        --------
        >>> import tempfile
        >>> coll = synthetic_silhouettes(3, "bottle", size=48)
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     [p.name for p in coll.save(tmp)]
        ['bottle_0000.png', 'bottle_0001.png', 'bottle_0002.png', 'params.csv']
        """
        folder = pathlib.Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        paths = []
        for name, image in zip(self.names, self.images, strict=True):
            path = folder / f"{name}.png"
            code = cv2.COLOR_RGBA2BGRA if image.shape[2] == 4 else cv2.COLOR_RGB2BGR
            if not cv2.imwrite(str(path), cv2.cvtColor(image, code)):
                raise OSError(f"could not write {path}")
            paths.append(path)
        table = folder / "params.csv"
        matrix_columns = [f"m{r}{c}" for r in range(2) for c in range(3)]
        with open(table, "w", newline="", encoding="utf-8") as handle:
            writer = csv.writer(handle)
            writer.writerow(["name", *self.param_names, *matrix_columns])
            for name, p, m in zip(self.names, self.params, self.transforms, strict=True):
                writer.writerow([name, *map(repr, p.tolist()), *map(repr, m.ravel().tolist())])
        paths.append(table)
        return paths


def synthetic_silhouettes(
    n=200,
    family="leaf",
    *,
    seed=0,
    size=256,
    dims=None,
    background="white",
    transform=True,
    reflect=False,
    colour=True,
):
    """Generate a collection of one kind of object whose shape varies smoothly.

    Every image shows one object of ``family`` whose outline is a smooth
    function of ``D`` hidden parameters in ``[0, 1]``; changing one parameter
    changes the outline smoothly and monotonically (a leaf widens, a bottle's
    neck lengthens, a fish's tail forks deeper), so the true smooth order of a
    one-parameter collection is the order of its parameter. The outline is
    scaled so that it fits the frame, then moved by a random similarity, as the
    shapes of a collection of photos are (paper ``001``, sections 3 and 5.2).

    The families and their parameters (each 0 to 1):

    - ``"leaf"``: ``aspect`` (narrow to broad), ``base`` (rounded to tapered),
      ``tip`` (blunt to drawn out), ``lobing`` (entire margin to deep lobes;
      the depth grows from 0);
    - ``"bottle"``: ``neck`` (short to long), ``shoulder`` (square to long and
      sloping), ``width`` (slim to wide body), ``waist`` (straight to pinched);
    - ``"fish"``: ``depth`` (slender to deep body), ``fork`` (rounded to deeply
      forked tail), ``fins`` (small to large fins).

    Parameters
    ----------
    n : int, optional
        Number of images, 1 to 100000.
    family : str, optional
        One of :data:`SILHOUETTE_FAMILIES`.
    seed : int, optional
        Non-negative seed; the same arguments give bit-identical collections.
    size : int, optional
        Side of the square images in pixels, 32 to 4096.
    dims : int, optional
        How many hidden parameters vary, from 1 to ``D``; the first ``dims``
        vary and the others are held at 0.5. ``None`` (default) varies all.
        With ``dims=1`` the values are evenly spread over ``[0, 1]`` with a
        small jitter (both ends are present, so a sequence between the two
        extremes exists); otherwise they are uniformly random. In both cases
        the images come in random order.
    background : {"white", "textured", "alpha"}, optional
        ``"white"``: RGB on pure white (255). ``"textured"``: RGB on coloured
        low-frequency noise, so the object cannot be cut out by thresholding.
        ``"alpha"``: RGBA with alpha 255 on the mask and 0 elsewhere; the RGB
        is the object's own colour on the mask (up to its edge, not blended
        with white) and white outside it.
    transform : bool, optional
        If true, each shape is rotated by up to 30 degrees either way, scaled
        by 0.75 to 1.0 and translated, always keeping a margin of at least
        ``max(4, size // 64)`` pixels from the border. If false, every shape
        has the canonical placement (centred, upright) and the identity
        transform.
    reflect : bool, optional
        If true, each shape is also mirrored left to right with probability
        one half (with ``transform=False`` too: then mirroring is the only
        change to the canonical placement).
    colour : bool, optional
        If true, the object has a colour and a soft texture (shading,
        low-frequency noise, and the family's details: veins, an eye and
        fins, a label) whose hue and lightness follow the hidden parameters
        plus a random offset per image. If false, the object is black.
        Either way no object pixel is brighter than 235 in any channel.

    Returns
    -------
    SyntheticSilhouettes
        The images, their masks, the hidden parameters, the transforms and
        the image names.

    Notes
    -----
    Everything is held in memory: 100000 images of 256 pixels take 20 GB, so
    ask for a small ``size`` when ``n`` is large. Generating 200 images of 256
    pixels takes well under a second.

    Raises
    ------
    InputError
        If an argument is of the wrong type or outside the range given above.

    Examples
    --------
    >>> coll = synthetic_silhouettes(12, "fish", seed=1, size=64, dims=1)
    >>> len(coll), coll.images[0].shape, coll.images[0].dtype
    (12, (64, 64, 3), dtype('uint8'))
    >>> coll.param_names
    ('depth', 'fork', 'fins')
    >>> float(coll.params[:, 0].min()), float(coll.params[:, 0].max())
    (0.0, 1.0)
    >>> bool((coll.params[:, 1:] == 0.5).all())
    True
    >>> coll.names[:2]
    ['fish_0000', 'fish_0001']
    """
    n = check_int(n, "n", low=1, high=_MAX_N)
    check_choice(family, "family", SILHOUETTE_FAMILIES)
    seed = check_int(seed, "seed", low=0)
    size = check_int(size, "size", low=_MIN_SIZE, high=_MAX_SIZE)
    names = _PARAM_NAMES[family]
    dims = len(names) if dims is None else check_int(dims, "dims", low=1, high=len(names))
    check_choice(background, "background", _BACKGROUNDS)
    transform = _check_bool("transform", transform)
    reflect = _check_bool("reflect", reflect)
    colour = _check_bool("colour", colour)

    # One independent stream per concern, so that switching the transform,
    # the colour or the background never changes the shapes that are drawn.
    param_ss, transform_ss, appearance_ss, background_ss = np.random.SeedSequence(seed).spawn(4)
    params = _draw_params(np.random.default_rng(param_ss), n, len(names), dims)
    transform_draws = np.random.default_rng(transform_ss).random((n, 5))
    appearance = np.random.default_rng(appearance_ss).standard_normal((n, _APPEARANCE_DRAWS))
    background_rng = np.random.default_rng(background_ss)

    margin = max(4, size // 64)
    canvas = _Canvas(size)
    images, masks, transforms = [], [], np.empty((n, 2, 3))
    for i in range(n):
        geometry = _GEOMETRY[family](params[i])
        placement = _Placement.fit(geometry.outline, size, margin)
        outline = placement.points(geometry.outline)
        matrix = _similarity(transform_draws[i], outline, size, margin, transform, reflect)
        transforms[i] = matrix
        coverage = _coverage(canvas, outline @ matrix[:, :2].T + matrix[:, 2])
        mask = coverage >= 0.5
        if colour:
            obj = _paint(canvas, family, geometry, placement, params[i], appearance[i], matrix)
        else:
            obj = canvas.black
        if background == "alpha":
            # The alpha is binary, so the rim is the object's own colour rather
            # than a blend with a background the image does not have.
            alpha = mask.view(np.uint8) * np.uint8(255)
            rgb = canvas.white.copy()
            cv2.copyTo(obj, alpha, rgb)
            image = cv2.merge([*cv2.split(rgb), alpha])
        else:
            if background == "textured":
                back = _textured_background(background_rng, size)
            else:
                back = canvas.white
            np.subtract(np.float32(1.0), coverage, out=canvas.rest)
            image = cv2.blendLinear(obj, back, coverage, canvas.rest)
        images.append(image)
        masks.append(mask)

    width = max(4, len(str(n - 1)))
    return SyntheticSilhouettes(
        family=family,
        images=images,
        masks=masks,
        params=params,
        param_names=names,
        transforms=transforms,
        names=[f"{family}_{i:0{width}d}" for i in range(n)],
        seed=seed,
    )


def _check_bool(name, value):
    if not isinstance(value, bool | np.bool_):
        raise InputError(f"{name} must be True or False; got {value!r}")
    return bool(value)


def _draw_params(rng, n, n_params, dims):
    params = np.full((n, n_params), 0.5)
    if dims == 1:
        if n == 1:
            values = np.array([0.5])
        else:
            # Jitter by a quarter of the spacing: the order stays the order of
            # the parameter while no two gaps are exactly equal; the two
            # extremes stay at exactly 0 and 1.
            values = np.linspace(0.0, 1.0, n)
            values[1:-1] += rng.uniform(-0.25, 0.25, n - 2) / (n - 1)
        params[:, 0] = values[rng.permutation(n)]
    else:
        params[:, :dims] = rng.random((n, dims))
    return params


# --- outlines --------------------------------------------------------------------------
#
# Each family builds its outline in model units (x right, y up) as a dense
# polygon whose vertices are smooth functions of the parameters, plus the
# features its painter needs (veins, eye, label) in the same units.


@dataclass
class _Geometry:
    outline: np.ndarray
    features: dict


def _smoothstep(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _smootherstep(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * x * (x * (6.0 * x - 15.0) + 10.0)


def _lerp(a, b, t):
    return a + (b - a) * t


def _leaf_geometry(p):
    aspect, base, tip, lobing = p
    half_width = _lerp(0.10, 0.40, aspect)
    base_power = _lerp(0.35, 2.1, base)
    tip_power = _lerp(0.45, 1.6, tip)
    depth = 0.55 * lobing
    lobes = 6
    petiole_length, petiole_half = 0.14, 0.016

    t = np.linspace(0.0, 1.0, 481)
    profile = t**base_power * (1.0 - t) ** tip_power
    peak = base_power / (base_power + tip_power)
    profile /= peak**base_power * (1.0 - peak) ** tip_power
    # Broad lobes with sharp sinuses; the phase warp leans every lobe towards
    # the tip, as the lobes and teeth of real leaves do. The warp keeps the
    # phase increasing (slope 6 - 0.12 * 12 pi > 0), so lobes never fold.
    phase = lobes * t + 0.12 * np.sin(2.0 * np.pi * lobes * t)
    sinus = 1.0 - np.abs(np.sin(np.pi * phase)) ** 0.7
    blade = half_width * profile * (1.0 - depth * sinus)
    # The petiole flares into the blade instead of meeting it at a corner.
    stalk = petiole_half * (1.0 - _smoothstep(t / 0.12))
    width = np.sqrt(blade**2 + stalk**2)

    y = np.concatenate([[-petiole_length], t])
    w = np.concatenate([[petiole_half], width])
    outline = np.concatenate([np.stack([-w, y], 1), np.stack([w[::-1], y[::-1]], 1)])

    veins = [np.array([[0.0, -0.9 * petiole_length], [0.0, 0.96]])]
    for k in range(lobes):
        inside = np.flatnonzero((phase >= k) & (phase < k + 1))
        j = inside[np.argmax(blade[inside])]
        reach = 0.85 * blade[j]
        if reach < 0.03:
            continue
        start = max(t[j] - 0.9 * reach, 0.02)
        for side in (-1.0, 1.0):
            bend = [side * 0.5 * reach, t[j] - 0.25 * reach]
            veins.append(np.array([[0.0, start], bend, [side * reach, t[j]]]))
    return _Geometry(outline, {"veins": veins})


_BOTTLE_BODY_HEIGHT = 0.60


def _bottle_radius(y, p):
    neck, shoulder, width, waist = p
    body_radius = _lerp(0.13, 0.31, width)
    shoulder_height = _lerp(0.03, 0.34, shoulder)
    neck_length = _lerp(0.04, 0.40, neck)
    neck_radius = 0.055
    lip_height, lip_step = 0.045, 0.013
    corner = 0.035
    top = _BOTTLE_BODY_HEIGHT + shoulder_height + neck_length

    def body(y):
        centre = 0.45 * _BOTTLE_BODY_HEIGHT
        pinch = _lerp(0.0, 0.28, waist) * np.exp(-(((y - centre) / 0.16) ** 2))
        return body_radius * (1.0 - pinch)

    r = body(y)
    # smootherstep has zero slope at both ends, so the shoulder meets the
    # body and the neck tangentially however short or long it is.
    u = (y - _BOTTLE_BODY_HEIGHT) / shoulder_height
    r = np.where(u > 0, _lerp(body(_BOTTLE_BODY_HEIGHT), neck_radius, _smootherstep(u)), r)
    r = r + lip_step * _smoothstep((y - (top - lip_height)) / 0.012)
    low = y < corner
    r[low] += np.sqrt(np.maximum(corner**2 - (corner - y[low]) ** 2, 0.0)) - corner
    return r, top


def _bottle_geometry(p):
    _, top = _bottle_radius(np.zeros(1), p)
    # Denser near the bottom, where the rounded corners are.
    y = np.concatenate([np.linspace(0.0, 0.05, 40)[:-1], np.linspace(0.05, top, 560)])
    r, _ = _bottle_radius(y, p)
    outline = np.concatenate([np.stack([r, y], 1), np.stack([-r[::-1], y[::-1]], 1)])
    label = (0.22 * _BOTTLE_BODY_HEIGHT, _lerp(0.55, 0.75, p[1]) * _BOTTLE_BODY_HEIGHT)
    return _Geometry(outline, {"profile": (y, r), "label": label})


def _fish_geometry(p):
    depth, fork, fins = p
    body_depth = _lerp(0.12, 0.36, depth)
    peduncle = 0.035 + 0.12 * body_depth
    fin_height = _lerp(0.02, 0.26, fins)
    tail_length = 0.26
    tail_span = 0.12 + 0.60 * body_depth
    fork_depth = _lerp(-0.06, 0.12, fork)

    x = np.linspace(0.0, 1.0, 401)  # peduncle at 0, snout at 1
    shape = x**0.9 * (1.0 - x) ** 0.55
    shape /= shape.max()
    taper = peduncle * (1.0 - x) ** 0.55
    back = body_depth * shape + taper
    belly = 0.85 * body_depth * shape + taper

    def fin(x0, x1, height):
        # A steep leading edge at the front (x1), a long slope to the back (x0).
        u = np.clip((x - x0) / (x1 - x0), 0.0, 1.0)
        return height * u**2 * np.sqrt(1.0 - u) / (0.64 * np.sqrt(0.2))  # peak 1 at u = 0.8

    upper = back + fin(0.22, 0.62, fin_height)
    lower = -(belly + fin(0.10, 0.36, 0.8 * fin_height) + fin(0.50, 0.64, 0.5 * fin_height))

    s = np.linspace(0.0, 1.0, 81)
    tail_x = -tail_length * s
    tail_y = peduncle + (tail_span - peduncle) * s**0.75
    e = np.linspace(1.0, -1.0, 121)
    edge_x = -tail_length + fork_depth * (1.0 - np.abs(e) ** 1.6)
    edge_y = tail_span * e
    outline = np.concatenate(
        [
            np.stack([x[::-1], upper[::-1]], 1),
            np.stack([tail_x[1:], tail_y[1:]], 1),
            np.stack([edge_x[1:-1], edge_y[1:-1]], 1),
            np.stack([tail_x[::-1], -tail_y[::-1]], 1)[:-1],
            np.stack([x, lower], 1),
        ]
    )
    body = np.concatenate([np.stack([x[::-1], back[::-1]], 1), np.stack([x, -belly], 1)])
    eye = np.array([0.86, 0.35 * np.interp(0.86, x, back)])
    g = np.linspace(-1.0, 1.0, 15)
    reach = np.where(g > 0, np.interp(0.74, x, back), np.interp(0.74, x, belly))
    gill = np.stack([0.74 + 0.03 * (1.0 - g**2), 0.85 * g * reach], 1)
    features = {
        "body": body,
        "eye": eye,
        "eye_radius": 0.025 + 0.07 * body_depth,
        "gill": gill,
        "depth": body_depth,
    }
    return _Geometry(outline, features)


_GEOMETRY = {"leaf": _leaf_geometry, "bottle": _bottle_geometry, "fish": _fish_geometry}


# --- placement and rasterisation -------------------------------------------------------


@dataclass(frozen=True)
class _Placement:
    """Model units (y up) to the canonical placement's pixels (y down)."""

    centre: tuple[float, float]
    scale: float  # pixels per model unit
    middle: float

    @classmethod
    def fit(cls, outline, size, margin):
        centre = 0.5 * (outline.min(0) + outline.max(0))
        radius = np.sqrt(((outline - centre) ** 2).sum(1)).max()
        middle = 0.5 * (size - 1)
        # Fit the circle around the shape, not its box, so that any rotation
        # still fits; one pixel of slack keeps the anti-aliased rim, which may
        # reach a pixel beyond the polygon, off the margin.
        return cls((float(centre[0]), float(centre[1])), (middle - margin - 1.0) / radius, middle)

    def column(self, x):
        return self.middle + (np.asarray(x, float) - self.centre[0]) * self.scale

    def row(self, y):
        return self.middle - (np.asarray(y, float) - self.centre[1]) * self.scale

    def points(self, points):
        points = np.asarray(points, float)
        return np.stack([self.column(points[..., 0]), self.row(points[..., 1])], -1)


def _similarity(draw, outline, size, margin, transform, reflect):
    """The 2x3 matrix taking the canonical placement to this image's placement."""
    middle = 0.5 * (size - 1)
    linear = np.diag([-1.0, 1.0]) if reflect and draw[4] < 0.5 else np.eye(2)
    offset = np.zeros(2)
    if transform:
        angle = math.radians(_lerp(-_MAX_ROTATION_DEG, _MAX_ROTATION_DEG, draw[0]))
        scale = _lerp(_MIN_SCALE, 1.0, draw[1])
        c, s = math.cos(angle), math.sin(angle)
        linear = scale * np.array([[c, -s], [s, c]]) @ linear
        moved = (outline - middle) @ linear.T
        low = margin + 1.0 - (middle + moved.min(0))
        high = size - 2.0 - margin - (middle + moved.max(0))
        offset = low + draw[2:4] * np.maximum(high - low, 0.0)
    return np.hstack([linear, (middle + offset - linear @ [middle, middle])[:, None]])


class _Canvas:
    """Buffers reused from image to image.

    Fresh arrays of a few hundred kilobytes are served by new pages from the
    system, and touching those pages cost more than the painting itself did.
    Painting is planar, (3, size, size): a (size, size) layer then broadcasts
    over whole rows, several times faster than over a trailing axis of 3.
    """

    def __init__(self, size):
        self.size = size
        self.supersample = 4 if size <= 512 else 2
        middle = 0.5 * (size - 1)
        axis = (np.arange(size, dtype=np.float32) - np.float32(middle)) / np.float32(middle)
        self.x, self.y = np.meshgrid(axis, axis)
        self.rows = self.cols = np.arange(size, dtype=np.float32)
        k = self.supersample
        self.fine = np.empty((size * k, size * k), np.uint8)
        self.coverage = np.empty((size, size), np.float32)
        self.rest = np.empty((size, size), np.float32)
        self.image = np.empty((3, size, size), np.float32)
        self.mix = np.empty((3, size, size), np.float32)
        self.layer = np.empty((size, size), np.float32)
        self.layer2 = np.empty((size, size), np.float32)
        self.noise = np.empty((size, size), np.float32)
        self.ink = np.empty((size, size), np.uint8)
        self.interleaved = np.empty((size, size, 3), np.float32)
        self.obj = np.empty((size, size, 3), np.uint8)
        self.warped = np.empty((size, size, 3), np.uint8)
        self.black = np.zeros((size, size, 3), np.uint8)
        self.white = np.full((size, size, 3), 255, np.uint8)


def _is_identity(matrix):
    return np.array_equal(matrix, np.eye(2, 3))


def _coverage(canvas, polygon):
    """Fraction of each pixel covered by the polygon, from a supersampled fill."""
    size, k = canvas.size, canvas.supersample
    # Only the polygon's bounding box is rasterised; pixel centres sit at
    # integer coordinates at both resolutions.
    x0, y0 = np.maximum(np.floor(polygon.min(0)).astype(int) - 1, 0)
    x1, y1 = np.minimum(np.ceil(polygon.max(0)).astype(int) + 2, size)
    fine = canvas.fine[: (y1 - y0) * k, : (x1 - x0) * k]
    fine[:] = 0
    cv2.fillPoly(
        fine,
        [_fixed((polygon - [x0, y0] + 0.5) * k - 0.5)],
        255,
        cv2.LINE_8,
        shift=_FIXED_POINT_BITS,
    )
    # Each linear halving averages exact 2x2 blocks, and costs a tenth of the
    # one area resize that would do the same.
    small = fine
    while small.shape[0] > y1 - y0:
        half = (small.shape[1] // 2, small.shape[0] // 2)
        small = cv2.resize(small, half, interpolation=cv2.INTER_LINEAR)
    canvas.coverage[:] = 0.0
    np.multiply(small, np.float32(1.0 / 255.0), out=canvas.coverage[y0:y1, x0:x1])
    return canvas.coverage


def _fixed(points):
    """Pixel coordinates as the fixed-point integers cv2's drawing functions take."""
    return np.rint(np.asarray(points) * (1 << _FIXED_POINT_BITS)).astype(np.int32)


# --- appearance ------------------------------------------------------------------------


def _paint(canvas, family, geometry, placement, params, draws, matrix):
    """The object's colours as a uint8 (size, size, 3) image, moved by ``matrix``."""
    draw, noise_grid = draws[:6], draws[6:].reshape(6, 6)
    rgb = _base_colour(family, params, draw)
    # Cubic interpolation of unit normals stays within about +-2.5.
    _smooth_field(noise_grid, canvas.size, canvas.noise)
    canvas.noise *= np.float32(0.4)
    _PAINTERS[family](canvas, geometry, placement, rgb, draw)
    np.clip(canvas.image, _OBJECT_MIN, _OBJECT_MAX, out=canvas.image)
    cv2.merge(list(canvas.image), dst=canvas.interleaved)
    obj = cv2.convertScaleAbs(canvas.interleaved, dst=canvas.obj)
    if _is_identity(matrix):
        return obj
    # The texture is painted in the canonical frame and moved with the shape;
    # the border is replicated so the rim samples stay object-coloured.
    return cv2.warpAffine(
        obj,
        matrix,
        (canvas.size, canvas.size),
        dst=canvas.warped,
        flags=cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_REPLICATE,
    )


def _base_colour(family, p, draw):
    """The object's RGB colour: a smooth function of the parameters plus an offset."""
    hue_jitter, sat_jitter, val_jitter = 0.015 * draw[0], 0.04 * draw[1], 0.04 * draw[2]
    if family == "leaf":
        aspect, base, tip, lobing = p
        hue = 0.30 - 0.17 * lobing + 0.03 * (aspect - 0.5)
        sat = 0.62 + 0.12 * (base - 0.5)
        val = 0.50 + 0.12 * (tip - 0.5)
    elif family == "fish":
        depth, fork, fins = p
        hue = 0.58 - 0.50 * depth + 0.03 * (fork - 0.5)
        sat = 0.45 + 0.25 * fins
        val = 0.62
    else:
        neck, shoulder, width, _ = p
        hue = 0.36 - 0.28 * neck + 0.10 * (width - 0.5)
        sat = 0.75
        val = 0.42 + 0.15 * shoulder
    sat = min(max(sat + sat_jitter, 0.1), 0.95)
    val = min(max(val + val_jitter, 0.2), 0.8)
    return _column(colorsys.hsv_to_rgb((hue + hue_jitter) % 1.0, sat, val)) * np.float32(255.0)


def _column(colour):
    return np.asarray(colour, np.float32).reshape(3, 1, 1)


def _blend(canvas, layer, colour):
    """Mix ``colour`` into the planar image, in place, by ``layer`` (0 to 1)."""
    np.subtract(colour, canvas.image, out=canvas.mix)
    canvas.mix *= layer
    canvas.image += canvas.mix


def _ink(canvas, strength):
    """The last drawing (``canvas.ink``, 0 to 255) as a layer of 0 to ``strength``."""
    return np.multiply(canvas.ink, np.float32(strength / 255.0), out=canvas.layer)


def _draw_lines(canvas, polylines, thickness):
    canvas.ink[:] = 0
    cv2.polylines(
        canvas.ink,
        [_fixed(p) for p in polylines],
        False,
        255,
        thickness,
        cv2.LINE_AA,
        _FIXED_POINT_BITS,
    )


def _draw_disc(canvas, centre, radius):
    canvas.ink[:] = 0
    cv2.circle(
        canvas.ink,
        tuple(int(v) for v in _fixed(centre)),
        int(_fixed(radius)),
        255,
        -1,
        cv2.LINE_AA,
        _FIXED_POINT_BITS,
    )


def _shading(canvas, draw, amount):
    """Soft light from a random direction plus the noise, as a layer around 1."""
    angle = -2.3 + 0.4 * float(draw[3])
    cv2.addWeighted(
        canvas.x,
        amount * math.cos(angle),
        canvas.y,
        amount * math.sin(angle),
        1.0,
        dst=canvas.layer,
    )
    return cv2.scaleAdd(canvas.noise, 0.10, canvas.layer, dst=canvas.layer)


def _paint_leaf(canvas, geometry, placement, rgb, draw):
    np.multiply(rgb, _shading(canvas, draw, 0.22), out=canvas.image)
    thin = max(1, round(canvas.size / 256))
    veins = [placement.points(v) for v in geometry.features["veins"]]
    vein_colour = np.minimum(rgb * 1.25 + _column([28.0, 26.0, 4.0]), _OBJECT_MAX)
    _draw_lines(canvas, veins[:1], 2 * thin)
    _blend(canvas, _ink(canvas, 0.75), vein_colour)
    _draw_lines(canvas, veins[1:], thin)
    _blend(canvas, _ink(canvas, 0.45), vein_colour)


def _paint_fish(canvas, geometry, placement, rgb, draw):
    features = geometry.features
    # Countershading: a dark back over a pale, silvery belly.
    across = (canvas.rows - np.float32(placement.row(0.0))) / np.float32(
        features["depth"] * placement.scale
    )
    belly = _smoothstep((across + 0.15) / 0.9)[:, None]
    np.multiply(canvas.noise, np.float32(0.1), out=canvas.layer)
    canvas.layer += np.float32(0.78)
    np.multiply(rgb, canvas.layer, out=canvas.image)
    _blend(canvas, belly * np.float32(0.65), _column([196.0, 198.0, 190.0]))
    # Dark bars across the back that fade towards the belly.
    along = (canvas.cols - np.float32(placement.column(0.0))) / np.float32(placement.scale)
    bars = 0.5 + 0.5 * np.cos(np.float32(14.0 * np.pi) * along + np.float32(draw[4]))
    np.multiply((belly - 1.0) * np.float32(0.22), bars[None, :], out=canvas.layer)
    canvas.layer += np.float32(1.0)
    canvas.image *= canvas.layer
    # Fins are lighter than the body.
    canvas.ink[:] = 0
    cv2.fillPoly(
        canvas.ink,
        [_fixed(placement.points(features["body"]))],
        255,
        cv2.LINE_AA,
        shift=_FIXED_POINT_BITS,
    )
    np.multiply(canvas.ink, np.float32(-0.55 / 255.0), out=canvas.layer)
    canvas.layer += np.float32(0.55)
    _blend(canvas, canvas.layer, np.minimum(rgb * 1.15 + 25.0, _OBJECT_MAX))
    _draw_lines(canvas, [placement.points(features["gill"])], max(1, round(canvas.size / 256)))
    _blend(canvas, _ink(canvas, 0.6), rgb * 0.45)
    eye = placement.points(features["eye"])
    radius = features["eye_radius"] * placement.scale
    _draw_disc(canvas, eye, radius)
    _blend(canvas, _ink(canvas, 1.0), _column([190.0, 186.0, 150.0]))
    _draw_disc(canvas, eye, 0.55 * radius)
    _blend(canvas, _ink(canvas, 1.0), _column([18.0, 18.0, 24.0]))


def _paint_bottle(canvas, geometry, placement, rgb, draw):
    y, r = geometry.features["profile"]
    # The bottle is upright here, so each row has one radius; shading it as a
    # cylinder of that radius makes body, shoulder and neck all look round.
    row_radius = np.interp(canvas.rows, placement.row(y)[::-1], (r * placement.scale)[::-1])
    across = canvas.layer
    np.divide(
        (canvas.cols - np.float32(placement.column(0.0)))[None, :],
        np.maximum(row_radius, 1.0).astype(np.float32)[:, None],
        out=across,
    )
    np.clip(across, -1.0, 1.0, out=across)
    facing = np.multiply(across, across, out=canvas.layer2)
    np.subtract(np.float32(1.0), facing, out=facing)
    np.sqrt(facing, out=facing)
    shade = cv2.addWeighted(across, -0.225, facing, 0.375, 0.55, dst=canvas.layer2)
    cv2.scaleAdd(canvas.noise, 0.08, shade, dst=shade)
    np.multiply(rgb, shade, out=canvas.image)
    # A paper label: rows of the upright bottle between two heights.
    low, high = np.sort(placement.row(np.asarray(geometry.features["label"])))
    top, bottom = int(math.ceil(low)), int(math.floor(high)) + 1
    paper = _column(colorsys.hsv_to_rgb(0.11 + 0.02 * float(draw[5]), 0.25, 0.80)) * 232.0
    np.multiply(paper, shade[top:bottom], out=canvas.image[:, top:bottom])
    # A highlight down the left flank, dimmer on the label.
    highlight = across
    highlight += np.float32(0.5)
    highlight *= np.float32(1.0 / 0.13)
    np.square(highlight, out=highlight)
    np.negative(highlight, out=highlight)
    np.exp(highlight, out=highlight)
    highlight *= np.float32(0.55)
    highlight[top:bottom] *= np.float32(0.4)
    _blend(canvas, highlight, np.float32(_OBJECT_MAX))


_PAINTERS = {"leaf": _paint_leaf, "bottle": _paint_bottle, "fish": _paint_fish}


def _smooth_field(grid, size, dst=None):
    """A random grid interpolated smoothly up to (size, size)."""
    # Cubic up to an eighth of the size, then linear: as smooth to the eye as
    # cubic all the way, at a tenth of the cost.
    step = _cubic(grid, max(size // 8, grid.shape[0]))
    return cv2.resize(step, (size, size), dst=dst, interpolation=cv2.INTER_LINEAR)


def _cubic(grid, side):
    return cv2.resize(grid.astype(np.float32), (side, side), interpolation=cv2.INTER_CUBIC)


def _textured_background(rng, size):
    """Coloured low-frequency noise: mostly lightness, with some drift in hue."""
    base = np.array(colorsys.hsv_to_rgb(rng.random(), 0.22, 0.80), np.float32) * 255.0
    # Built at an eighth of the size and enlarged once, as _smooth_field does.
    side = max(size // 8, 14)
    light = _cubic(rng.standard_normal((5, 5)), side) * np.float32(26.0)
    light += _cubic(rng.standard_normal((14, 14)), side) * np.float32(8.0)
    colour = _cubic(rng.standard_normal((3, 3, 3)), side) * np.float32(14.0)
    colour += base
    colour += light[..., None]
    return cv2.resize(cv2.convertScaleAbs(colour), (size, size), interpolation=cv2.INTER_LINEAR)
