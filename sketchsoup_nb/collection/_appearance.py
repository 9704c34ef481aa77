"""Dense correspondence and appearance stabilisation (smooth-sequences paper, section 6.2).

The contour correspondence of two consecutive images is spread over the
whole image plane by membrane (Laplace) interpolation of the contour
displacement: the displacement is harmonic away from the contour and equals
the contour's on it (the paper cites Poisson interpolation, Perez et al.
2003; with no guidance field that is this Laplace problem). The system is
solved on a coarse grid with ``scipy.sparse``.

Colour: in CIELAB, the (a, b) chroma of each inner image is mapped by the
2 x 3 affine A that best takes its pixels' chroma to the chroma of the
corresponding pixels of an end image (eq. 10), and its lightness L is
matched to the end image's in mean and variance; the results from the first
and from the last image are blended by position along the sequence, in LCh
(:func:`mix_lab`: lightness, chroma magnitude and hue along the shorter arc
apart), so that complementary end colours do not cancel to grey.
"""

import cv2
import numpy as np
import scipy.sparse as sp
from scipy.ndimage import map_coordinates
from scipy.sparse.linalg import splu

from .._images import UINT8_MAX, to_uint8
from .._validate import check_int
from ..errors import InputError

__all__ = [
    "DisplacementField",
    "chroma_affine",
    "from_lab",
    "membrane_field",
    "mix_lab",
    "mix_rgb",
    "stabilise_colours",
    "to_lab",
    "transfer_colour",
]

#: Longest side of the grid the membrane is solved on.
MEMBRANE_SIZE = 96

#: Most pixel pairs used to fit one chroma map (eq. 10).
MAX_PAIRS = 6000


class DisplacementField:
    """A displacement defined on a coarse grid over an image, sampled bilinearly.

    Attributes
    ----------
    field : ndarray of float64, (gh, gw, 2)
        Displacement (dx, dy) in pixels at grid node (row, column).
    step : float
        Pixels between grid nodes; node (r, c) sits at pixel (c * step, r * step).
    """

    def __init__(self, field, step):
        self.field = field
        self.step = float(step)

    def displacement(self, xy):
        """The displacement at (K, 2) pixel positions (clamped outside the grid)."""
        xy = np.asarray(xy, np.float64).reshape(-1, 2)
        coords = [xy[:, 1] / self.step, xy[:, 0] / self.step]
        return np.column_stack(
            [map_coordinates(self.field[..., c], coords, order=1, mode="nearest") for c in (0, 1)]
        )

    def __call__(self, xy):
        """Where (K, 2) pixel positions go: ``xy + displacement(xy)``."""
        xy = np.asarray(xy, np.float64).reshape(-1, 2)
        return xy + self.displacement(xy)


def _grid_laplacian(gh, gw):
    idx = np.arange(gh * gw).reshape(gh, gw)
    pairs = [
        (idx[:, :-1].ravel(), idx[:, 1:].ravel()),
        (idx[:-1, :].ravel(), idx[1:, :].ravel()),
    ]
    i = np.concatenate([p[0] for p in pairs])
    j = np.concatenate([p[1] for p in pairs])
    adj = sp.coo_matrix((np.ones(len(i)), (i, j)), shape=(gh * gw, gh * gw))
    adj = (adj + adj.T).tocsr()
    return sp.diags(np.asarray(adj.sum(1)).ravel()) - adj


def membrane_field(shape, contour, partners, *, size=MEMBRANE_SIZE, density=4):
    """Dense displacement from a contour correspondence by membrane interpolation.

    Solves ``Laplace(d) = 0`` on a grid over the image with ``d`` fixed on the
    grid nodes the contour passes through (the displacement
    ``partners - contour``, linear along each contour segment) and natural
    boundary conditions at the frame.

    Parameters
    ----------
    shape : tuple
        (H, W) of the image the contour lies in.
    contour : array-like, (M, 2)
        Closed contour, pixels.
    partners : array-like, (M, 2)
        Where each contour point goes (on the other image).
    size : int
        Longest side of the grid.
    density : int
        Samples per contour segment when rasterising the constraints.

    Returns
    -------
    DisplacementField

    References
    ----------
    .. [1] Smooth image sequences paper, section 6.2 (dense interior
       correspondence from the sparse contour constraints).
    """
    size = check_int(size, "size", low=4)
    h, w = shape[:2]
    step = max(1.0, (max(h, w) - 1) / (size - 1))
    gh, gw = int(np.ceil((h - 1) / step)) + 1, int(np.ceil((w - 1) / step)) + 1
    c = np.asarray(contour, np.float64)
    d = np.asarray(partners, np.float64) - c
    u = np.arange(density) / density
    nxt = np.roll(np.arange(len(c)), -1)
    pts = (c[:, None] * (1 - u[None, :, None]) + c[nxt][:, None] * u[None, :, None]).reshape(-1, 2)
    val = (d[:, None] * (1 - u[None, :, None]) + d[nxt][:, None] * u[None, :, None]).reshape(-1, 2)
    col = np.clip(np.rint(pts[:, 0] / step).astype(int), 0, gw - 1)
    row = np.clip(np.rint(pts[:, 1] / step).astype(int), 0, gh - 1)
    node = row * gw + col
    total = np.zeros((gh * gw, 2))
    count = np.zeros(gh * gw)
    np.add.at(total, node, val)
    np.add.at(count, node, 1.0)
    known = count > 0
    values = np.zeros((gh * gw, 2))
    values[known] = total[known] / count[known, None]
    free = ~known
    if free.any():
        lap = _grid_laplacian(gh, gw).tocsr()
        a = lap[free][:, free].tocsc()
        rhs = -(lap[free][:, known] @ values[known])
        lu = splu(a)
        values[free] = np.column_stack([lu.solve(rhs[:, k].copy()) for k in range(2)])
    return DisplacementField(values.reshape(gh, gw, 2), step)


def to_lab(image):
    """RGB (uint8, or float in [0, 1]) to float32 CIELAB (L in [0, 100]) via OpenCV."""
    img = np.asarray(image)
    f = img.astype(np.float32) / UINT8_MAX if img.dtype == np.uint8 else img.astype(np.float32)
    return cv2.cvtColor(f, cv2.COLOR_RGB2Lab)


def from_lab(lab):
    """float32 CIELAB to uint8 RGB (clipped to the gamut)."""
    rgb = cv2.cvtColor(np.asarray(lab, np.float32), cv2.COLOR_Lab2RGB)
    return to_uint8(rgb)


#: The longest hue turn :func:`mix_lab` takes to pass through a ``via`` hue (degrees):
#: between nearly opposite hues the two arcs are alike, and the colours the
#: image itself has tell which one the sequence really takes.
MAX_VIA_TURN = 240.0
#: Below this chroma a pixel's own hue is noise, and tells no direction.
VIA_MIN_CHROMA = 5.0


def mix_lab(lab_a, lab_b, w, *, via=None):
    """Mix two CIELAB colours in LCh: lightness, chroma magnitude and hue apart.

    ``L = (1 - w) L_a + w L_b``, ``C = (1 - w) C_a + w C_b`` and the hue
    turns from ``h_a`` to ``h_b`` along the shorter arc, by the chroma-weighted
    share ``s = w C_b / ((1 - w) C_a + w C_b)``. Unlike a linear mix of
    (a, b), whose chroma passes through 0 between complementary colours, the
    chroma of the mix is never below the smaller of the two; and because the
    hue follows the more colourful of the two, a near-grey pixel mixed with
    a coloured one takes that one's hue (as a linear mix does) instead of
    turning through hues that neither has. Two colours of equal chroma turn
    evenly (``s = w``).

    Parameters
    ----------
    lab_a, lab_b : array-like, (..., 3)
        CIELAB colours (L in [0, 100]).
    w : float or array-like broadcastable to (...)
        Share of ``lab_b``, in [0, 1].
    via : array-like of CIELAB, (..., 3), optional
        Colours whose hue the turn should pass through: where the two arcs
        from ``h_a`` to ``h_b`` are alike (the shorter over 120 degrees, see
        :data:`MAX_VIA_TURN`), the one holding the hue of ``via`` is taken
        rather than the shorter. Blue to brown turns through green or
        through magenta; an image of the sequence that is green says which.
        Pixels of ``via`` below :data:`VIA_MIN_CHROMA` say nothing.

    Returns
    -------
    ndarray of float32, (..., 3)

    Examples
    --------
    Blue and a brownish orange, nearly opposite in hue: the linear mix is
    almost grey, the LCh mix keeps its colour.

    >>> import numpy as np
    >>> blue, brown = np.array([40.0, 10.0, -45.0]), np.array([45.0, -8.0, 40.0])
    >>> round(float(np.hypot(*((blue + brown) / 2)[1:])), 1)
    2.7
    >>> mid = mix_lab(blue, brown, 0.5)
    >>> round(float(np.hypot(*mid[1:])), 1)
    43.4

    References
    ----------
    .. [1] Smooth image sequences paper, section 6.2 (colours carried from the
       two end images and blended by position along the sequence).
    """
    a = np.asarray(lab_a, np.float64)
    b = np.asarray(lab_b, np.float64)
    w = np.asarray(w, np.float64)
    ca, cb = np.hypot(a[..., 1], a[..., 2]), np.hypot(b[..., 1], b[..., 2])
    ha, hb = np.arctan2(a[..., 2], a[..., 1]), np.arctan2(b[..., 2], b[..., 1])
    turn = (hb - ha + np.pi) % (2 * np.pi) - np.pi
    if via is not None:
        v = np.asarray(via, np.float64)
        hv = np.arctan2(v[..., 2], v[..., 1])
        up = (hb - ha) % (2 * np.pi)
        through = np.where((hv - ha) % (2 * np.pi) < up, up, up - 2 * np.pi)
        use = (np.hypot(v[..., 1], v[..., 2]) >= VIA_MIN_CHROMA) & (
            np.abs(through) <= np.radians(MAX_VIA_TURN)
        )
        turn = np.where(use, through, turn)
    chroma = (1 - w) * ca + w * cb
    share = np.divide(
        w * cb, chroma, out=np.broadcast_to(w, chroma.shape).copy(), where=chroma > 1e-9
    )
    hue = ha + share * turn
    light = (1 - w) * a[..., 0] + w * b[..., 0]
    return np.stack([light, chroma * np.cos(hue), chroma * np.sin(hue)], -1).astype(np.float32)


def mix_rgb(rgb_a, rgb_b, w):
    """:func:`mix_lab` for RGB colours given as floats in [0, 255].

    Parameters
    ----------
    rgb_a, rgb_b : array-like, (K, 3)
    w : float or array-like, (K,)
        Share of ``rgb_b``.

    Returns
    -------
    ndarray of float32, (K, 3), in [0, 255]

    Examples
    --------
    >>> import numpy as np
    >>> mix_rgb(np.array([[200.0, 0, 0]]), np.array([[200.0, 0, 0]]), 0.3).round()
    array([[200.,   0.,   0.]], dtype=float32)
    """
    a = np.asarray(rgb_a, np.float32).reshape(-1, 1, 3) / UINT8_MAX
    b = np.asarray(rgb_b, np.float32).reshape(-1, 1, 3) / UINT8_MAX
    w = np.broadcast_to(np.asarray(w, np.float64), (a.shape[0],))[:, None]
    lab = mix_lab(to_lab(a), to_lab(b), w)
    rgb = cv2.cvtColor(lab, cv2.COLOR_Lab2RGB)
    return (np.clip(rgb, 0.0, 1.0) * UINT8_MAX).reshape(-1, 3)


def chroma_affine(source_ab, target_ab):
    """The 2 x 3 affine A minimising ``sum_k |v_s,k - A [v_t,k; 1]|^2`` (eq. 10).

    Parameters
    ----------
    source_ab, target_ab : array-like, (K, 2)
        (a, b) chroma of corresponding pixels of the source and the target.

    Returns
    -------
    ndarray of float64, (2, 3)

    References
    ----------
    .. [1] Smooth image sequences paper, section 6.2, eq. (10).
    """
    vs = np.asarray(source_ab, np.float64).reshape(-1, 2)
    vt = np.asarray(target_ab, np.float64).reshape(-1, 2)
    if len(vs) != len(vt) or len(vs) < 3:
        raise InputError(
            f"chroma_affine needs at least 3 corresponding pixels, got {len(vs)} and {len(vt)}"
        )
    design = np.column_stack([vt, np.ones(len(vt))])
    a, *_ = np.linalg.lstsq(design, vs, rcond=None)
    return a.T


def _sample(image, xy):
    coords = [xy[:, 1], xy[:, 0]]
    return np.column_stack(
        [
            map_coordinates(image[..., c], coords, order=1, mode="nearest")
            for c in range(image.shape[2])
        ]
    )


def transfer_lab(source_lab, target_lab, source_xy, target_xy, source_mask, target_mask):
    """The target's CIELAB after taking on the source's colours (eq. 10 and L statistics)."""
    a = chroma_affine(
        _sample(source_lab[..., 1:], source_xy), _sample(target_lab[..., 1:], target_xy)
    )
    out = target_lab.copy()
    ab = target_lab[target_mask][:, 1:].astype(np.float64)
    out[target_mask, 1:] = ab @ a[:, :2].T + a[:, 2]
    ls, lt = source_lab[source_mask, 0], target_lab[target_mask, 0]
    st = float(lt.std())
    gain = float(ls.std()) / st if st > 1e-6 else 1.0
    out[target_mask, 0] = (lt - lt.mean()) * gain + ls.mean()
    return out


def transfer_colour(source, target, source_xy, target_xy, *, source_mask=None, target_mask=None):
    """Give the target image the colours of the source (section 6.2).

    Parameters
    ----------
    source, target : ndarray, (H, W, 3) uint8
        RGB images.
    source_xy, target_xy : array-like, (K, 2)
        Corresponding pixel positions (x, y) in the source and the target.
    source_mask, target_mask : ndarray of bool, optional
        The objects; by default every pixel. Only the target's object is
        changed, and the lightness statistics are taken over the masks.

    Returns
    -------
    ndarray of uint8, (H, W, 3)

    References
    ----------
    .. [1] Smooth image sequences paper, section 6.2, eq. (10).
    """
    source_mask = np.ones(source.shape[:2], bool) if source_mask is None else source_mask
    target_mask = np.ones(target.shape[:2], bool) if target_mask is None else target_mask
    sxy = np.asarray(source_xy, np.float64).reshape(-1, 2)
    txy = np.asarray(target_xy, np.float64).reshape(-1, 2)
    lab = transfer_lab(to_lab(source), to_lab(target), sxy, txy, source_mask, target_mask)
    out = target.copy()
    out[target_mask] = from_lab(lab)[target_mask]
    return out


def _inside(mask, xy):
    col = np.rint(xy[:, 0]).astype(int)
    row = np.rint(xy[:, 1]).astype(int)
    ok = (col >= 0) & (row >= 0) & (col < mask.shape[1]) & (row < mask.shape[0])
    ok[ok] = mask[row[ok], col[ok]]
    return ok


def _mean_chroma(lab, mask):
    ab = lab[mask][:, 1:]
    return float(np.hypot(ab[:, 0], ab[:, 1]).mean()) if len(ab) else 0.0


def _keep_chroma(lab, mask, target):
    """Scale the object's (a, b) up, in place, so its mean chroma is at least ``target``.

    The colour transfers (eq. 10) are least-squares fits, which shrink the
    chroma of a poorly correlated pair; the mean chroma magnitude of each
    inner image is kept at least at the ends' interpolated by position, so
    the middle of a sequence is never greyer than its ends. The chroma is
    measured as the image will show it, after the 8-bit sRGB round trip that
    clips colours outside the gamut, and scaled again (a few times) until it
    holds.
    """
    for _ in range(KEEP_CHROMA_ROUNDS):
        have = _mean_chroma(to_lab(from_lab(lab)), mask)
        if not 0.0 < have < target:
            return
        lab[mask, 1:] *= target / have


#: How many times :func:`_keep_chroma` scales the chroma up against the gamut's clipping.
KEEP_CHROMA_ROUNDS = 4


def stabilise_colours(images, masks, contours, forward, backward, *, rng=0):
    """Propagate the colours of the first and last image to the inner ones.

    For inner image k, a sample of its object's pixels is followed along the
    chain of dense consecutive correspondences to the first image and to the
    last; each end's colours are transferred to image k (eq. 10, L mean and
    variance), and the two results are mixed with the share ``k / (N - 1)``
    of the last in LCh (:func:`mix_lab`), the hue turning through the hue of
    image k's mean colour where the ends' hues are nearly opposite. The
    object's mean chroma magnitude is then kept at least at the ends'
    interpolated by position (chroma scaled up about grey where the fits
    shrank it), so the middle of a sequence is never greyer than its ends.

    Parameters
    ----------
    images : list of ndarray, (H, W, 3) uint8
    masks : list of ndarray of bool, (H, W)
    contours : ndarray, (N, M, 2)
    forward, backward : ndarray, (N - 1, M, 2)
        Consecutive contour correspondences (see ``_wobble.smoothing_step``).
    rng : int
        Seed of the pixel sample.

    Returns
    -------
    list of ndarray, (H, W, 3) uint8
        The end images unchanged, the inner ones recoloured.

    References
    ----------
    .. [1] Smooth image sequences paper, section 6.2.
    """
    n = len(images)
    shape = images[0].shape[:2]
    ahead = [membrane_field(shape, contours[k], forward[k]) for k in range(n - 1)]
    behind = [membrane_field(shape, contours[k + 1], backward[k]) for k in range(n - 1)]
    labs = [to_lab(im) for im in images]
    end_chroma = [_mean_chroma(labs[e], masks[e]) for e in (0, n - 1)]
    gen = np.random.default_rng(rng)
    out = [images[0].copy()]
    for k in range(1, n - 1):
        rows, cols = np.nonzero(masks[k])
        if len(rows) == 0:
            out.append(images[k].copy())
            continue
        pick = gen.choice(len(rows), min(MAX_PAIRS, len(rows)), replace=False)
        txy = np.column_stack([cols[pick], rows[pick]]).astype(np.float64)
        results = []
        for end, steps in ((0, behind[k - 1 :: -1]), (n - 1, ahead[k:])):
            sxy = txy
            for field in steps:
                sxy = field(sxy)
            ok = _inside(masks[end], sxy)
            if ok.sum() < 3:
                results.append(labs[k])
                continue
            results.append(
                transfer_lab(labs[end], labs[k], sxy[ok], txy[ok], masks[end], masks[k])
            )
        # In LCh, so that complementary end colours do not grey out the middle.
        w = k / (n - 1)
        # The hue turns the way image k's own colours say (blue to brown via its
        # green): its object's mean colour, so pixel noise has no say.
        via = labs[k][masks[k]].mean(0)
        blended = mix_lab(results[0], results[1], w, via=via)
        _keep_chroma(blended, masks[k], (1 - w) * end_chroma[0] + w * end_chroma[1])
        im = images[k].copy()
        im[masks[k]] = from_lab(blended)[masks[k]]
        out.append(im)
    out.append(images[-1].copy())
    return out
