"""Generalised warps and consistency-weighted non-linear blending (SketchSoup 4.1-4.2).

A frame is rendered from precomputed per-pair warp fields and confidence
maps, kept at a reduced resolution because both are smooth: for every
contributing sketch i, the generalised warp ``sum_j c_j W_ij`` (section 4.1)
is summed, inverted by a few fixed-point steps at low resolution, upsampled
to a backward map, and applied to the sketch and to its confidence map with
one ``cv2.remap`` each; the warped sketches are blended with the two-sigmoid
alpha of section 4.2 and the blend's contrast is normalised to the stroke
darkness of the sketches as warped into the frame, so that a frame next to a
vertex carries the ink of the sketch at the vertex (issue 14).

References
----------
.. [1] R. Arora, I. Darolia, V. P. Namboodiri, K. Singh, A. Bousseau,
   "SketchSoup: Exploratory Ideation using Design Sketches", Computer
   Graphics Forum 36(8), 2017, sections 4.1 (the generalised warp
   W^_i(p) = sum_j c_j W_ij(p)) and 4.2 (S = sum_i alpha_i (W^_i . S_i), the
   confidence conf(p) and the two-sigmoid alpha_i(p, c_i, k)).
.. [2] S. Lee, G. Wolberg, S. Y. Shin, "Polymorph: Morphing Among Multiple
   Images", IEEE CG&A 18(1), 1998 ([LWS98] in [1]).
"""

import cv2
import numpy as np
from scipy.special import expit

from .._images import UINT8_MAX
from .._validate import check_choice, check_int, check_number

#: Both branches of the blending function pass through (2/3, 2/3).
PIVOT = 2.0 / 3.0

#: a(p, k) = conf(p)^-k is clipped to this range so that exp() stays finite
#: and a sketch with zero confidence still has a (steep) blending curve.
A_RANGE = (1e-3, 1e4)


#: PNG settings for frames: no row filter and the run-length strategy, the
#: fastest encode here for sparse line drawings (2.5x faster than the
#: adaptive filters) and within 5 % of their size.
PNG_PARAMS = [
    cv2.IMWRITE_PNG_COMPRESSION,
    1,
    cv2.IMWRITE_PNG_STRATEGY,
    cv2.IMWRITE_PNG_STRATEGY_RLE,
    cv2.IMWRITE_PNG_FILTER,
    cv2.IMWRITE_PNG_FILTER_NONE,
]


def blend_constants(a):
    """m1, n1, m2, n2 of section 4.2 for steepness ``a`` (array or scalar).

    Chosen so that alpha(0) = 0 (second branch), alpha(1) = 1 (first branch)
    and both branches give 2/3 at c = 2/3.

    References
    ----------
    .. [1] Arora et al., SketchSoup, 2017, section 4.2 (the equation of
       alpha_i and the conditions on m_1, n_1, m_2, n_2).

    Examples
    --------
    >>> m1, n1, m2, n2 = blend_constants(3.0)
    >>> round(float(m2 * expit(3.0 * (0 - PIVOT)) + n2), 12)
    0.0
    """
    a = np.asarray(a, np.float64)
    s1 = expit(a * (1.0 - PIVOT))
    s0 = expit(a * (0.0 - PIVOT))
    m1 = (1.0 - PIVOT) / (s1 - 0.5)
    n1 = PIVOT - 0.5 * m1
    m2 = PIVOT / (0.5 - s0)
    n2 = -m2 * s0
    return m1, n1, m2, n2


def blend_alpha(c, a, is_max):
    """The two-sigmoid blending weight alpha_i(p, c_i, k) of section 4.2.

    Parameters
    ----------
    c : float
        The sketch's contribution c_i.
    a : array
        a(p, k) = conf(p)^-k per pixel.
    is_max : bool
        Whether the sketch has the largest contribution (first branch).

    Returns
    -------
    float64 array like ``a``

    References
    ----------
    .. [1] Arora et al., SketchSoup, 2017, section 4.2 (alpha_i(p, c_i, k)).

    Examples
    --------
    >>> [round(float(blend_alpha(c, 2.0, is_max=m)), 6) for c, m in ((0, False), (1, True))]
    [0.0, 1.0]
    """
    a = np.clip(np.asarray(a, np.float64), *A_RANGE)
    m1, n1, m2, n2 = blend_constants(a)
    s = expit(a * (c - PIVOT))
    return (m1 * s + n1) if is_max else (m2 * s + n2)


class Renderer:
    """Precomputed warps and confidences of a SketchSpace, for fast frames.

    Parameters
    ----------
    images : list of float32 (H, W)
    fields : callable (i, j) -> float32 (H, W, 2)
        The pairwise warp fields W_ij(p) - p.
    confidences : callable (i, j) -> float32 (H, W)
        Per-pixel cycle-consistency score of sketch i's matches into j,
        spread from the samples by linear interpolation.
    n_scores : int
        N - 2, the score normalisation (section 4.2).
    field_scale : float
        Resolution of the stored fields relative to the sketches.

    A frame costs, per contributing sketch, a few remaps at low resolution
    (the inversion of its generalised warp and the transport of its alpha),
    one resize of its backward map and one full-resolution remap of its ink;
    then one weighted sum, and for the contrast a histogram of the blend and
    one of each warped sketch.

    References
    ----------
    .. [1] Arora et al., SketchSoup, 2017, sections 4.1 and 4.2.
    """

    #: Steps of the alpha table in c (rows) and conf (columns).
    TABLE = 256

    def __init__(self, images, fields, confidences, n_scores, *, field_scale=0.25):
        self.images = [np.ascontiguousarray(im, np.float32) for im in images]
        self.inks = [np.ascontiguousarray(1.0 - im, np.float32) for im in self.images]
        self.n = len(images)
        h, w = self.images[0].shape
        self.shape = (h, w)
        self.low = (max(8, int(round(h * field_scale))), max(8, int(round(w * field_scale))))
        lh, lw = self.low
        self._sx, self._sy = w / lw, h / lh
        # Low-resolution displacements in low-resolution pixel units, as x and
        # y planes (two one-channel remaps are faster than one two-channel).
        self.fields = {}
        self.conf = {}
        for i in range(self.n):
            for j in range(self.n):
                if i == j:
                    continue
                f = cv2.resize(fields(i, j), (lw, lh), interpolation=cv2.INTER_AREA)
                self.fields[(i, j)] = (
                    np.ascontiguousarray(f[..., 0] / self._sx),
                    np.ascontiguousarray(f[..., 1] / self._sy),
                )
                c = confidences(i, j)
                self.conf[(i, j)] = cv2.resize(c, (lw, lh), interpolation=cv2.INTER_AREA)
        self.n_scores = n_scores
        ys, xs = np.mgrid[0:lh, 0:lw].astype(np.float32)
        self._gx, self._gy = xs, ys
        # Pixel centres: low-res x_l sits at full-res (x_l + 0.5) * s - 0.5.
        self._off = (0.5 * self._sx - 0.5, 0.5 * self._sy - 0.5)
        self.ink_level = [self._ink_level(ink) for ink in self.inks]
        self._tables = {}

    @staticmethod
    def _ink_level(ink):
        """A robust darkness of the strokes: the 99.5th percentile of ink, to
        1/1024, from a histogram of every 3rd row and column (it is called on
        every frame, and a histogram is 5x cheaper than a partition)."""
        sub = np.ascontiguousarray(ink[::3, ::3])
        hist = cv2.calcHist([sub], [0], None, [1024], [0.0, 1.0 + 1e-6])
        cum = hist.ravel().cumsum()
        b = int(cum.searchsorted(0.995 * cum[-1]))
        return (b + 0.5) / 1024.0

    def _field(self, i, weights):
        """The generalised warp sum_j c_j W_ij of sketch i, low resolution."""
        fx = np.zeros(self.low, np.float32)
        fy = np.zeros(self.low, np.float32)
        moved = False
        for j, c in enumerate(weights):
            if c and j != i:
                px, py = self.fields[(i, j)]
                cv2.scaleAdd(px, float(c), fx, dst=fx)
                cv2.scaleAdd(py, float(c), fy, dst=fy)
                moved = True
        return (fx, fy) if moved else None

    def _invert(self, field, iterations=3):
        """Backward map of p -> p + field(p), absolute, low resolution.

        Fixed point g(q) = -field(q + g(q)); three steps leave a median
        residual below 0.05 px at 512 px.
        """
        fx, fy = field
        mx, my = self._gx - fx, self._gy - fy
        for _ in range(iterations):
            ux = cv2.remap(fx, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
            uy = cv2.remap(fy, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
            mx, my = self._gx - ux, self._gy - uy
        return mx, my

    def _full_map(self, low):
        """The full-resolution map: a linear resize of an absolute map is
        exact for its affine part, so it is one resize in full-res units."""
        mx, my = low
        h, w = self.shape
        both = cv2.merge(
            [
                cv2.addWeighted(mx, self._sx, mx, 0.0, self._off[0]),
                cv2.addWeighted(my, self._sy, my, 0.0, self._off[1]),
            ]
        )
        return cv2.resize(both, (w, h), interpolation=cv2.INTER_LINEAR)

    def _warp_ink(self, i, full):
        return cv2.remap(
            self.inks[i], full, None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT
        )

    def _backward_map(self, i, weights):
        """(low-resolution map, full-resolution map) of sketch i's
        generalised warp, or None when it does not move."""
        field = self._field(i, weights)
        if field is None:
            return None
        low = self._invert(field)
        return low, self._full_map(low)

    def _confidence(self, i, weights):
        """conf(p in S_i) of section 4.2 at low resolution (before warping)."""
        conf = np.zeros(self.low, np.float32)
        for j, c in enumerate(weights):
            if c and j != i:
                cv2.scaleAdd(self.conf[(i, j)], float(c), conf, dst=conf)
        return cv2.multiply(conf, 1.0 / max(1, self.n_scores))

    def _alpha_table(self, c, k, is_max):
        """blend_alpha at contribution c for conf = 0 .. 1 in TABLE steps
        (a = conf^-k), interpolated between the rows of a table over c
        computed once per (k, branch); TABLE = 256 so that a uint8 index
        (one saturating cv2 conversion) addresses it."""
        key = (float(k), bool(is_max))
        grid = self._tables.get(key)
        if grid is None:
            conf = np.linspace(0.0, 1.0, self.TABLE)
            a = np.power(np.maximum(conf, 1e-6), -float(k))
            cs = np.linspace(0.0, 1.0, self.TABLE)[:, None]
            grid = blend_alpha(cs, a[None, :], is_max).astype(np.float32)
            self._tables[key] = grid
        t = float(np.clip(c, 0.0, 1.0)) * (self.TABLE - 1)
        r = min(int(t), self.TABLE - 2)
        f = np.float32(t - r)
        return grid[r] * (np.float32(1.0) - f) + grid[r + 1] * f

    def aligned(self, i, weights):
        """Sketch i warped to the interpolated shape, not blended."""
        return cv2.subtract(1.0, self._aligned_ink(i, weights))

    def _aligned_ink(self, i, weights):
        maps = self._backward_map(i, weights)
        return self.inks[i] if maps is None else self._warp_ink(i, maps[1])

    def render(self, weights, *, k=2.0, mode="blend", source=None, contrast=True):
        """One interpolated sketch for contributions ``weights`` (already checked)."""
        ink, scale = self._render(weights, k, mode, source, contrast)
        if scale != 1.0:
            ink = cv2.min(cv2.multiply(ink, scale), 1.0)
        return cv2.subtract(1.0, ink)

    def render_u8(self, weights, *, k=2.0, mode="blend", source=None, contrast=True):
        """:meth:`render` as uint8 (0 = black ink, 255 = paper), for encoding."""
        ink, scale = self._render(weights, k, mode, source, contrast)
        # 255 - 255 * scale * ink in one pass, rounded half to even and saturated
        # (OpenCV's saturate_cast): the rule of _images.to_uint8, fused for speed.
        top = float(UINT8_MAX)
        return cv2.addWeighted(ink, -top * scale, ink, 0.0, top, dtype=cv2.CV_8U)

    def _render(self, weights, k, mode, source, contrast):
        """The frame as (ink, contrast scale); ink is 1 - intensity."""
        check_number(k, "k", low=0.0, high=5.0)
        check_choice(mode, "mode", ("blend", "single"))
        weights = np.asarray(weights, np.float64)
        if mode == "single":
            if source is None:
                source = int(np.argmax(weights))
            source = check_int(source, "source", low=0, high=self.n - 1)
            return self._aligned_ink(source, weights), 1.0
        contributors = [int(i) for i in np.flatnonzero(weights > 0)]
        if len(contributors) == 1:
            return self.inks[contributors[0]], 1.0
        top = int(np.argmax(weights))
        plain = k == 0 or self.n_scores <= 0
        maps = {i: self._backward_map(i, weights) for i in contributors}
        if plain:
            # k = 0 is plain alpha blending (the limit a -> 0 of the
            # sigmoids); the contributions already sum to 1.
            alphas = {i: float(weights[i]) for i in contributors}
        else:
            alphas = self._alphas(weights, contributors, top, k, maps)
        h, w = self.shape
        ink_sum = None
        level = 0.0
        for i in contributors:
            if maps[i] is None:
                ink, own = self.inks[i], self.ink_level[i]
            else:
                ink = self._warp_ink(i, maps[i][1])
                own = self._ink_level(ink) if contrast else 0.0
            level += float(weights[i]) * own
            a = alphas[i]
            if not plain:
                a = cv2.resize(a, (w, h), interpolation=cv2.INTER_LINEAR)
            if ink_sum is None:
                ink_sum = cv2.multiply(ink, a)
            elif plain:
                cv2.scaleAdd(ink, a, ink_sum, dst=ink_sum)
            else:
                cv2.accumulateProduct(a, ink, ink_sum)
        scale = 1.0
        if contrast:
            # Misaligned strokes blend to grey; rescale so the darkest strokes
            # are as dark as the contributing sketches' strokes as they are
            # drawn in this frame (warped: resampling softens a thin stroke's
            # peak but keeps its ink), and the brightness does not pulse
            # while the pointer moves. Against the unwarped sketches' level,
            # the softened strokes of a frame next to a vertex were scaled up
            # to the crisp sketch's peak: up to 1.4x its ink, a jump at e_i.
            now = self._ink_level(ink_sum)
            if now > 1e-3:
                scale = level / now
        return ink_sum, scale

    def _alphas(self, weights, contributors, top, k, maps):
        """The blending alphas of section 4.2, normalised to sum to 1, at low
        resolution in the output frame.

        alpha depends on the pixel only through conf(p), which is smooth: it
        is evaluated through a table at low resolution in sketch i's frame,
        carried along with the sketch by its low-resolution backward map, and
        normalised there (the full-resolution alphas are linear resizes of
        these, so they sum to 1 too).
        """
        alphas = {}
        for i in contributors:
            table = self._alpha_table(float(weights[i]), k, i == top)
            conf = self._confidence(i, weights)
            alpha = table[cv2.convertScaleAbs(conf, alpha=float(self.TABLE - 1))]
            if maps[i] is not None:
                alpha = cv2.remap(
                    alpha,
                    *maps[i][0],
                    cv2.INTER_LINEAR,
                    borderMode=cv2.BORDER_CONSTANT,
                    borderValue=float(table[0]),
                )
            alphas[i] = alpha
        total = cv2.max(sum(alphas.values()), 1e-6)
        return {i: cv2.divide(a, total) for i, a in alphas.items()}
