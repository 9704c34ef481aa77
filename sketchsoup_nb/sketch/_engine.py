"""The registration engine and its parameters (SketchSoup section 3).

Pre-process every sketch (3.1), match the samples of every ordered pair
(3.2), then iterate: cycle-consistency scores and transitive improvement
(3.3), a shape-preserving mesh warp per pair guided by the matches (3.4), and
re-description and re-matching of the low-quality samples against the warped
sketch; last, a dense refinement of each warp on the ink itself
(:mod:`._refine`, beyond the paper). User correspondences are made
transitive, kept fixed and scored N - 2 (3.5); the smooth map of a pair's
user points alone is one more start of its refinement, and a refined warp
that lets go of a user point loses to one that keeps them.

An :class:`Engine` holds what this needs per sketch (samples, shape
contexts, patches, mesh and its warper) and per ordered pair (matches,
costs, fixed user rows, scores, warped mesh), so it can grow by one sketch at
a time: the design loop of section 6 turns a space into an engine with
:meth:`Engine.from_space`, adds the new drawing with
:meth:`Engine.add_sketch` (only the pairs that involve it are matched and
warped; every pair's scores are updated) and turns it back with
:meth:`Engine.to_space`. The parameters are one frozen
:class:`RegistrationParams`, checked once and saved with the space.

References
----------
.. [1] R. Arora, I. Darolia, V. P. Namboodiri, K. Singh, A. Bousseau,
   "SketchSoup: Exploratory Ideation using Design Sketches", Computer
   Graphics Forum 36(8), 2017, section 3, eqs. (1)-(4), and section 6.
.. [2] T. Zhou, Y. J. Lee, S. X. Yu, A. A. Efros, "FlowWeb: Joint Image Set
   Alignment by Weaving Consistent, Pixel-wise Correspondences", CVPR 2015
   ([ZJLYE15] in [1]).
"""

import difflib
import math
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from .. import io
from .._progress import Progress
from .._validate import check_finite, check_int, check_number
from ..errors import FormatError, InputError
from ._cycles import MAX_SKETCHES, all_confirmations, improve, scores_from
from ._match import match_points, patch_descriptors, shape_contexts
from ._preprocess import PAPER_SIZE, preprocess
from ._refine import (
    FLOWS,
    chain_candidates,
    chain_energy,
    flow_field,
    image_energy,
    ink_pyramid,
    refine_dense,
    sample_field,
)
from ._warp import DenseInterpolator, MeshWarper, build_mesh, fit_points

__all__ = [
    "CLICK_FIRST_LEVEL",
    "CLICK_TOLERANCE",
    "CONTRADICTION",
    "HIGH_QUALITY",
    "MISSING_IN_OLD_FILES",
    "SAME_CLICK",
    "SAME_POINT",
    "USER_REFINE_WEIGHT",
    "USER_REPLACES",
    "Engine",
    "RegistrationParams",
    "check_correspondences",
]

#: Section 3.4: matches scoring at least this are high quality.
HIGH_QUALITY = 2

#: User points of one sketch closer than this (pixels) are one point (the
#: same row given twice, or for both orders of a pair).
SAME_POINT = 0.5

#: Clicks on one sketch closer than this (pixels) are meant as the same point
#: of the drawing: clicked for two partners, they join those partners
#: (transitivity, section 3.5), and two partners of them in one sketch must
#: agree. Different points of the object drawn farther apart than this are
#: never joined.
SAME_CLICK = 2.0

#: Two partners in one sketch of the same click (within :data:`SAME_CLICK`)
#: that lie farther apart than this (pixels) contradict each other; closer,
#: the second row repeats the first and only the first is kept.
CONTRADICTION = 8.0

#: A stroke sample closer than this many sample cells to a user point is
#: replaced by the user point (one mesh vertex, not two on top of each other).
USER_REPLACES = 0.25

#: With user points, the refinement from their smooth map (:func:`fit_points`)
#: starts at this level of ``refine_sigmas`` (0 is the coarsest).
CLICK_FIRST_LEVEL = 1

#: A refined warp must carry every user point within this many pixels of its
#: partner; one that does not loses to any that does.
CLICK_TOLERANCE = 1.0

#: During the refinement a user match weighs this many times ``image_weight``,
#: so that clicked points stay put against the (strong) image term too.
USER_REFINE_WEIGHT = 10.0

#: The value used for a parameter that a saved space lacks because it was
#: written before the parameter existed (format version 1 has always stored
#: the parameters as one JSON dict, and keys were only ever added). Each is the
#: value the reader of those files applied (it read them with
#: ``params.get(key, value)``), so a space loads, and grows with
#: :meth:`SketchSpace.add_sketch`, exactly as before. Every other parameter is
#: in every file ever written; a file without one is damaged.
MISSING_IN_OLD_FILES = {
    # Files from before the two-start refinement. Their pairs were refined
    # from the match-warp result only (the option did not exist), but the
    # reader applied True, so sketches added to them got both starts.
    "refine_from_identity": True,
    # Files from before the relaxed refinement. Their pairs were refined with
    # a constant image weight (relax 1) and damping 0.5, the values the reader
    # applied too; register() itself always wrote 30 and 0.005 since then.
    "refine_relax": 1.0,
    "refine_damping": 0.5,
    # Files from before the optical-flow start (issue 18): none.
    "flow_start": "none",
    # Files from before the chained refinement start (issue 18): off.
    "refine_from_chain": 0,
    # Files from before the refinement could drop the matches (issue 18).
    "refine_matches": True,
}


def _number(low=None, high=None):
    return lambda value, name: check_number(value, name, low=low, high=high)


def _integer(low=None, high=None):
    return lambda value, name: check_int(value, name, low=low, high=high)


def _flag(value, name):
    if not isinstance(value, bool | np.bool_):
        raise InputError(f"{name} must be True or False, got {value!r}")
    return bool(value)


def _choice(choices):
    def check(value, name):
        if not isinstance(value, str) or value not in choices:
            told = ", ".join(map(repr, choices))
            raise InputError(f"{name} must be one of {told}, got {value!r}")
        return value

    return check


def _sigmas(value, name):
    try:
        items = tuple(value)
    except TypeError:
        raise InputError(f"{name} must be a sequence of blurs in pixels, got {value!r}") from None
    return tuple(check_number(s, f"{name}[{k}]", low=0.0) for k, s in enumerate(items))


@dataclass(frozen=True)
class RegistrationParams:
    """The parameters of a registration, checked once (:func:`register`).

    The defaults are the paper's values where it gives one. A space keeps the
    parameters it was made with (:attr:`SketchSpace.params`, saved with it),
    and :meth:`SketchSpace.add_sketch` registers new drawings with them.

    Parameters
    ----------
    cell : float
        Sample grid cell at 500 px (paper: 10), scaled to the image.
    eps : float
        Cycle tolerance as a fraction of max(h, w) (paper: 0.02, eq. 1).
    w_c, w_s : float
        Weights of the correspondence and triangle-shape terms (eq. 2;
        paper: 5 and 6).
    iterations : int
        Match-warp iterations (paper: 3).
    appearance_weight : float
        Weight of the 9 x 9 patch cost against shape context.
    outlier_cost : float
        Cost of leaving a sample unmatched.
    distance_weight : float
        When re-matching against a warped sketch (section 3.4), weight of the
        squared residual distance in the matching cost, so that among points
        shape context cannot tell apart (along one smooth stroke) the nearest
        wins. Not used for the initial matches. 0 gives the paper's cost.
    max_match_distance : float
        Matches farther than ceil(this x min(h, w)) pixels are pruned
        (paper: 1/10).
    rgf_sigma_space, rgf_sigma_color, rgf_iterations : float, float, int
        Rolling guidance filter (section 3.1).
    prealign : bool
        Before the first matching, move each sketch's samples by the
        translation and uniform scale that bring their centroid and spread
        onto the other sketch's, so that the locality pruning of section 3.2
        measures residual motion, not a different framing of the drawing.
    refine : int
        Gauss-Newton steps per level of a final refinement that goes beyond
        the paper: the ink of each sketch, warped by its mesh, is aligned with
        the ink of the other sketch, coarse to fine, under the same
        shape-preserving energy and high-quality matches. Samples are a grid
        cell apart, so matches alone leave errors of a few pixels; this
        removes them. 0 gives the paper's algorithm exactly.
    refine_sigmas : sequence of float
        Blur of each refinement level, in pixels at 500 px, coarse to fine.
    image_weight : float
        Weight of the image term against the shape term during refinement,
        at the coarsest level.
    refine_from_identity : bool
        When fewer than half of a pair's matches are confirmed by cycles,
        also refine from no warp at all, and keep whichever start ends with
        the lower image misalignment.
    refine_relax : float
        How many times heavier the image term is at the finest level than at
        the coarsest (geometric in between): the shape term holds the coarse
        levels to a smooth, nearly similar warp, then lets the fine levels
        follow the strokes. Drawings of one design differ by warps that are
        far from locally similar; with a constant weight the refinement
        stopped short of them (on deformed shoe pairs at 10 %, the true warp
        had 2 to 3 times lower image misalignment at the finest level than
        the result, and 5 to 12 times the shape energy).
    refine_damping : float
        Levenberg-Marquardt damping of each Gauss-Newton step, as a fraction
        of the mean diagonal of the image term.
    flow_start : {"none", "dis", "deepflow"}
        Also refine every pair from the dense optical flow between the two
        filtered sketches (DIS or DeepFlow, sampled at the mesh vertices),
        beside the match-warp result, and keep the start that ends with the
        lower image misalignment. "none" (the default) is the pipeline
        without it.
    refine_from_chain : int
        Passes of a second refinement: each pair is refined again from the
        composition of the warps along a path through other sketches
        (:func:`chain_candidates`), when that chain aligns the ink better
        than the pair's warp at the coarsest refinement level, held by the
        user points only, and the result replaces the warp when it ends with
        the lower image misalignment: an in-between view carries a far pair
        (figure 10). 0 (the default) is the pipeline without it.
    refine_matches : bool
        Hold the refinement by the pair's high-quality matches (eq. 3), as
        the match-warp does (the default). False keeps only the user points:
        on views 15 to 45 degrees apart, the matches held the refinement
        near wrong warps (median error 6.5, 15 and 25 px at 15, 30 and 45
        degrees against 4.3, 9.6 and 19 px without them).

    Raises
    ------
    InputError
        A value of the wrong type or out of range (named in the message).

    Notes
    -----
    Registration involves no randomness, so there is no seed; the layout of
    the design space has its own (:class:`DesignSpace`).

    References
    ----------
    .. [1] Arora et al., SketchSoup, 2017, sections 3.1-3.4, eqs. (1)-(4).

    Examples
    --------
    >>> p = RegistrationParams(iterations=1)
    >>> p.iterations, p.refine_relax, p.refine_sigmas
    (1, 30.0, (16.0, 8.0, 4.0, 2.0))
    >>> RegistrationParams.from_saved(p.to_dict()) == p
    True
    """

    cell: float = 10.0
    eps: float = 0.02
    w_c: float = 5.0
    w_s: float = 6.0
    iterations: int = 3
    appearance_weight: float = 0.1
    outlier_cost: float = 0.6
    distance_weight: float = 0.5
    max_match_distance: float = 0.1
    rgf_sigma_space: float = 4.0
    rgf_sigma_color: float = 0.05
    rgf_iterations: int = 4
    prealign: bool = True
    refine: int = 10
    refine_sigmas: tuple = (16.0, 8.0, 4.0, 2.0)
    image_weight: float = 3000.0
    refine_from_identity: bool = True
    refine_relax: float = 30.0
    refine_damping: float = 0.005
    flow_start: str = "none"
    refine_from_chain: int = 0
    refine_matches: bool = True

    def __post_init__(self):
        for f in fields(self):
            check = _CHECKS.get(f.name, _number())
            object.__setattr__(self, f.name, check(getattr(self, f.name), f.name))
        if self.refine and not self.refine_sigmas:
            raise InputError("refine_sigmas is empty: give at least one level, or refine=0")

    @classmethod
    def names(cls):
        """The parameter names, in the order of the fields."""
        return tuple(f.name for f in fields(cls))

    @classmethod
    def from_keywords(cls, keywords):
        """Parameters from the keywords of :func:`register`.

        Raises
        ------
        InputError
            A keyword that is not a parameter (named, with the closest
            parameter name), or a bad value.

        Examples
        --------
        >>> RegistrationParams.from_keywords({"refine_relaxation": 3.0})  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        sketchsoup_nb.errors.InputError: unknown registration parameter 'refine_relaxation' (did you mean 'refine_relax'?); ...
        """  # noqa: E501
        names = cls.names()
        unknown = [k for k in keywords if k not in names]
        if unknown:
            told = []
            for k in unknown:
                close = difflib.get_close_matches(str(k), names, n=1)
                told.append(f"{k!r} (did you mean {close[0]!r}?)" if close else repr(k))
            raise InputError(
                f"unknown registration parameter{'s' if len(unknown) > 1 else ''} "
                f"{', '.join(told)}; the parameters are {', '.join(names)}"
            )
        return cls(**keywords)

    def to_dict(self):
        """The parameters as a JSON-ready dict (``refine_sigmas`` a list)."""
        out = {name: getattr(self, name) for name in self.names()}
        out["refine_sigmas"] = list(self.refine_sigmas)
        return out

    @classmethod
    def from_saved(cls, saved):
        """Parameters read back from :meth:`to_dict` as a saved space stores it.

        Keys that a space written before they existed lacks take the values
        of :data:`MISSING_IN_OLD_FILES`.

        Raises
        ------
        FormatError
            Not a dict, an unknown or missing parameter, or a bad value.
        """
        if not isinstance(saved, dict):
            raise FormatError(f"the parameters must be a dict, got {type(saved).__name__}")
        names = cls.names()
        unknown = sorted(k for k in saved if k not in names)
        if unknown:
            raise FormatError(
                f"unknown registration parameter(s) {', '.join(unknown)}: the space was "
                "written by another sketchsoup_nb"
            )
        values = {k: v for k, v in MISSING_IN_OLD_FILES.items() if k not in saved} | saved
        missing = [k for k in names if k not in values]
        if missing:
            raise FormatError(f"the parameters lack {', '.join(missing)}")
        try:
            return cls(**values)
        except InputError as exc:
            raise FormatError(f"bad registration parameter: {exc}") from None


_CHECKS = {
    "cell": _number(1.0, 200.0),
    "eps": _number(0.0, 1.0),
    "max_match_distance": _number(0.0, 1.0),
    "w_c": _number(1e-9),
    "w_s": _number(1e-9),
    "appearance_weight": _number(0.0),
    "outlier_cost": _number(0.0),
    "distance_weight": _number(0.0),
    "image_weight": _number(0.0),
    "refine_relax": _number(1e-9),
    "refine_damping": _number(0.0),
    "iterations": _integer(0, 20),
    "refine": _integer(0, 50),
    "rgf_iterations": _integer(0),
    "prealign": _flag,
    "refine_from_identity": _flag,
    "refine_from_chain": _integer(0, 5),
    "refine_matches": _flag,
    "refine_sigmas": _sigmas,
    "flow_start": _choice(FLOWS),
}


def check_correspondences(correspondences, n, shape):
    """Check user correspondences and return them as float64 arrays.

    Parameters
    ----------
    correspondences : dict, path or None
        ``{(i, j): [(x_i, y_i, x_j, y_j), ...]}`` in canvas pixels, or the
        JSON file the picker writes.
    n : int
        Number of sketches.
    shape : (H, W)
        The canvas.

    Returns
    -------
    dict
        ``{(i, j): float64 (K, 4)}``; rows given under one key twice are
        concatenated, empty lists dropped.

    Raises
    ------
    InputError
        Not a dict, a key that is not a pair of distinct sketch indices, rows
        that are not 4 numbers, NaN, or a point outside its sketch.

    References
    ----------
    .. [1] Arora et al., SketchSoup, 2017, section 3.5.

    Examples
    --------
    >>> c = check_correspondences({(0, 1): [(1, 2, 3, 4)]}, 2, (10, 10))
    >>> c[(0, 1)].tolist()
    [[1.0, 2.0, 3.0, 4.0]]
    """
    if correspondences is None:
        return {}
    if isinstance(correspondences, str | Path):
        correspondences = io.load_correspondences(correspondences)
    if not isinstance(correspondences, dict):
        raise InputError(
            "correspondences must be a dict {(i, j): [(x_i, y_i, x_j, y_j), ...]} or the path "
            f"of a correspondence JSON file; got {type(correspondences).__name__}"
        )
    h, w = shape
    out = {}
    for key, pts in correspondences.items():
        try:
            i, j = (int(k) for k in key)
        except (TypeError, ValueError):
            raise InputError(
                f"correspondences key {key!r} must be a pair of sketch indices (i, j)"
            ) from None
        for s in (i, j):
            if not 0 <= s < n:
                raise InputError(
                    f"correspondences[({i}, {j})] names sketch {s}, but there are only {n} "
                    f"sketches (indices 0 to {n - 1})"
                )
        if i == j:
            raise InputError(f"correspondences[({i}, {j})] joins sketch {i} to itself")
        a = np.asarray(pts, dtype=np.float64)
        if a.size == 0:
            continue
        if a.ndim != 2 or a.shape[1] != 4:
            raise InputError(
                f"correspondences[({i}, {j})] must be a list of (x_i, y_i, x_j, y_j); "
                f"got shape {a.shape}"
            )
        check_finite(a, f"correspondences[({i}, {j})]")
        for k, (xi, yi, xj, yj) in enumerate(a):
            for s, x, y in ((i, xi, yi), (j, xj, yj)):
                if not (-0.5 <= x <= w - 0.5 and -0.5 <= y <= h - 0.5):
                    raise InputError(
                        f"correspondences[({i}, {j})][{k}]: point ({x:g}, {y:g}) lies outside "
                        f"sketch {s}, which is {w}x{h} pixels"
                    )
        out[(i, j)] = a if (i, j) not in out else np.concatenate([out[(i, j)], a], 0)
    return out


def _prealign(a, b):
    """``a`` moved by the translation and scale that match its centroid and RMS
    radius to ``b``'s."""
    ca, cb = a.mean(0), b.mean(0)
    ra = np.sqrt(((a - ca) ** 2).sum(1).mean())
    rb = np.sqrt(((b - cb) ** 2).sum(1).mean())
    return (a - ca) * (rb / max(ra, 1e-9)) + cb


class _UserPoints:
    """User correspondences as samples and fixed matches (section 3.5).

    A click is a point of one sketch. Clicks within :data:`SAME_POINT` are
    one sample; clicks within :data:`SAME_CLICK` are the same point of the
    drawing, which joins their partners and must not have two partners far
    apart in one sketch. Different points of the object drawn a few pixels
    apart are neither: each keeps its own partner.
    """

    def __init__(self, n):
        self.points = [[] for _ in range(n)]  # extra samples per sketch (x, y)
        self.rows = {}  # (i, j) with i < j -> [(p_local, q_local), ...] as given
        self.direct = {}  # (i, j) -> {p_local: q_local}

    def add(self, s, xy):
        for k, p in enumerate(self.points[s]):
            if (p[0] - xy[0]) ** 2 + (p[1] - xy[1]) ** 2 <= SAME_POINT**2:
                return k
        self.points[s].append((float(xy[0]), float(xy[1])))
        return len(self.points[s]) - 1

    def link(self, i, j, p, q):
        """Record that point ``p`` of sketch i is point ``q`` of sketch j."""
        if i > j:
            i, j, p, q = j, i, q, p
        self.rows.setdefault((i, j), []).append((p, q))

    def _xy(self, s, idx):
        return np.asarray(self.points[s], np.float64).reshape(-1, 2)[np.asarray(idx, np.int64)]

    def settle(self):
        """Check the rows against each other and keep one partner per point.

        Raises
        ------
        InputError
            The same click (two points within :data:`SAME_CLICK`) has
            partners more than :data:`CONTRADICTION` pixels apart.
        """
        for (i, j), rows in sorted(self.rows.items()):
            p, q = np.array(rows, np.int64).T
            ends = ((i, j, self._xy(i, p), self._xy(j, q)), (j, i, self._xy(j, q), self._xy(i, p)))
            for a, b, here, there in ends:
                near = np.hypot(*(here[:, None] - here[None]).transpose(2, 0, 1)) <= SAME_CLICK
                apart = np.hypot(*(there[:, None] - there[None]).transpose(2, 0, 1))
                bad = np.argwhere(near & (apart > CONTRADICTION))
                if len(bad):
                    r1, r2 = bad[0]
                    (x, y), (u, v), (s, t) = here[r1], there[r1], there[r2]
                    raise InputError(
                        f"correspondences contradict each other: point ({x:g}, {y:g}) of "
                        f"sketch {a} is matched to both ({u:g}, {v:g}) and ({s:g}, {t:g}) in "
                        f"sketch {b}, {apart[r1, r2]:.3g} px apart (clicks within "
                        f"{SAME_CLICK:g} px are one point, which has one partner per sketch): "
                        "move or delete one of the two"
                    )
            fwd, back = self.direct.setdefault((i, j), {}), self.direct.setdefault((j, i), {})
            for pi, qj in rows:
                if pi not in fwd and qj not in back:  # else it repeats a row
                    fwd[pi], back[qj] = qj, pi

    def transitive(self, n):
        """Fixed matches between partners of a common sketch (through its points).

        Sketches a and b are matched where the same click on a third sketch
        r (points of r within :data:`SAME_CLICK`, the nearest) is matched to
        both; pairs with matches of their own are left as given.
        """
        derived = {}
        for r in range(n):
            partners = [b for (a, b) in self.direct if a == r and self.direct[(a, b)]]
            for a in partners:
                for b in partners:
                    if a == b or self.direct.get((a, b)):
                        continue
                    ra, rb = self.direct[(r, a)], self.direct[(r, b)]
                    pa, pb = list(ra), list(rb)
                    d = np.hypot(
                        *(self._xy(r, pa)[:, None] - self._xy(r, pb)[None]).transpose(2, 0, 1)
                    )
                    m = derived.setdefault((a, b), {})
                    for k, near in enumerate(d.argmin(1)):
                        if d[k, near] <= SAME_CLICK:
                            m.setdefault(ra[pa[k]], rb[pb[near]])
        for key, m in derived.items():
            if m:
                self.direct.setdefault(key, {})
                for p, q in m.items():
                    self.direct[key].setdefault(p, q)


class Engine:
    """The state of a registration, which can grow by one sketch at a time.

    Per sketch: image, name, filtered image and centre lines (section 3.1),
    sample positions (stroke samples, then user points), shape contexts,
    patches, mesh and its warper. Per ordered pair (i, j): match targets,
    costs, fixed (user) rows, scores and warped mesh vertices.

    Parameters
    ----------
    shape : (H, W)
        The common canvas.
    params : RegistrationParams

    Attributes
    ----------
    positions : list of float64 (K_i, 2)
        Samples of each sketch; the last ``K_i - n_strokes[i]`` are user points.
    target, cost, scores, warped : dict
        Per ordered pair ``(i, j)``: the match of every sample of i in j (-1
        unmatched), its matching cost, its cycle-consistency score (eq. 1)
        and the warped vertices of i's mesh.
    fixed : dict
        Per ordered pair with user matches: (rows in i, columns in j).
    history : list of dict
        Statistics of every match-warp iteration (and of every added sketch).

    References
    ----------
    .. [1] Arora et al., SketchSoup, 2017, sections 3.2-3.5 and 6.
    """

    def __init__(self, shape, params):
        if not isinstance(params, RegistrationParams):
            raise InputError(f"params must be a RegistrationParams, got {type(params).__name__}")
        h, w = shape
        self.shape = (h, w)
        self.params = params
        self.eps_px = params.eps * max(h, w)
        self.max_dist = math.ceil(params.max_match_distance * min(h, w))
        self.images, self.names, self.filtered, self.centerlines = [], [], [], []
        self.positions, self.is_junction, self.n_strokes, self.meshes = [], [], [], []
        self._hists, self._patches, self._warpers = [], [], []
        self.target, self.cost, self.fixed, self.scores, self.warped = {}, {}, {}, {}, {}
        self.history = []
        self._interps, self._levels = {}, {}

    @property
    def n(self):
        """Number of sketches."""
        return len(self.positions)

    # -- conversion to and from a space ---------------------------------------------------------

    @classmethod
    def from_space(cls, space):
        """An engine holding everything a :class:`SketchSpace` holds.

        The descriptors and warpers of the sketches are rebuilt from their
        samples and meshes; the matches, scores and warps are copied.
        """
        engine = cls(space.shape, space.params)
        engine.history = list(space.history)
        n = space.n
        for s in range(n):
            engine._append(
                space.images[s],
                space.names[s],
                space.filtered[s],
                space.centerlines[s],
                space.samples[s],
                space.is_junction[s],
                int(space.is_user[s].sum()),
                space.meshes[s],
            )
        for i in range(n):
            for j in range(n):
                if i != j:
                    key = (i, j)
                    target, scores, cost = space.match_indices(i, j)
                    engine.target[key], engine.scores[key], engine.cost[key] = target, scores, cost
                    engine.warped[key] = space.warped_vertices(i, j)
                    fixed = space.fixed_matches(i, j)
                    if fixed is not None:
                        engine.fixed[key] = fixed
        return engine

    def to_space(self, space_type):
        """The registration as a space.

        Parameters
        ----------
        space_type : type
            :class:`SketchSpace`. It is passed in rather than imported because
            ``SketchSpace.add_sketch`` builds an engine: importing the space
            here would make the two modules import each other.
        """
        return space_type(
            images=list(self.images),
            names=list(self.names),
            filtered=list(self.filtered),
            centerlines=list(self.centerlines),
            samples=[p.astype(np.float32) for p in self.positions],
            is_junction=list(self.is_junction),
            is_user=[
                np.arange(len(p)) >= k for p, k in zip(self.positions, self.n_strokes, strict=True)
            ],
            meshes=list(self.meshes),
            target=self._grid(self.target),
            scores=self._grid(self.scores),
            cost=self._grid(self.cost),
            fixed=self._grid(self.fixed),
            warped=self._grid(self.warped),
            params=self.params,
            history=list(self.history),
        )

    def _grid(self, d):
        n = self.n
        return [[d.get((i, j)) if i != j else None for j in range(n)] for i in range(n)]

    # -- growing --------------------------------------------------------------------------------

    def _append(
        self, image, name, filtered, centerline, positions, is_junction, n_user, mesh=None
    ):
        positions = np.asarray(positions, np.float64)
        self.images.append(np.asarray(image, np.float32))
        self.names.append(name)
        self.filtered.append(filtered)
        self.centerlines.append(centerline)
        self.positions.append(positions)
        self.is_junction.append(is_junction)
        self.n_strokes.append(len(positions) - n_user)
        self._hists.append(shape_contexts(positions)[0])
        self._patches.append(patch_descriptors(filtered, positions))
        if mesh is None:
            mesh = build_mesh(positions, self.shape)
        self.meshes.append(mesh)
        p = self.params
        self._warpers.append(MeshWarper(mesh, w_c=p.w_c, w_s=p.w_s))

    def set_fixed(self, i, j, rows, cols):
        """Keep the matches ``rows`` of i -> ``cols`` of j fixed (user matches)."""
        self.fixed[(i, j)] = (np.asarray(rows, np.int64), np.asarray(cols, np.int64))

    def _clear_of(self, samples, user):
        """Which stroke samples lie farther than :data:`USER_REPLACES` cells from every user point.

        The others are replaced by the user point: a sample on (or next to)
        a clicked point would be the same mesh vertex twice, and the
        triangulation keeps only one of them, so the click could be lost.
        """
        keep = np.ones(len(samples), bool)
        if len(user) and len(samples):
            h, w = self.shape
            r = USER_REPLACES * self.params.cell * max(h, w) / PAPER_SIZE
            d2 = ((np.asarray(samples, np.float64)[:, None] - user[None]) ** 2).sum(-1)
            keep = d2.min(1) > r * r
        return keep

    def _preprocess(self, image, name):
        p = self.params
        return preprocess(
            image,
            cell=p.cell,
            rgf_sigma_space=p.rgf_sigma_space,
            rgf_sigma_color=p.rgf_sigma_color,
            rgf_iterations=p.rgf_iterations,
            name=name,
        )

    def _steps(self, n_new, pairs):
        p = self.params
        per_pair = 1 + 2 * p.iterations + 1 + bool(p.refine)
        return n_new * 2 + len(pairs) * per_pair + p.iterations + 1

    def register(self, sketches, correspondences=None, *, progress=None):
        """Register a set of sketches to each other, on an empty engine.

        Parameters
        ----------
        sketches : io.Sketches
            The sketches on this engine's canvas.
        correspondences : dict or path, optional
            As for :func:`check_correspondences`; made transitive through
            the sketches they share and kept fixed (section 3.5).
        progress : callable, tqdm or True, optional

        Raises
        ------
        InputError
            More than :data:`MAX_SKETCHES` sketches, or bad correspondences.
        RegistrationError
            A sketch has too few samples to mesh.
        """
        n = len(sketches)
        if n > MAX_SKETCHES:
            raise InputError(f"at most {MAX_SKETCHES} sketches can be registered at once, got {n}")
        user = check_correspondences(correspondences, n, self.shape)
        pairs = [(i, j) for i in range(n) for j in range(n) if i != j]
        bar = Progress(progress, self._steps(n, pairs), "preprocess")
        pre = []
        for s in range(n):
            pre.append(self._preprocess(sketches[s], f"sketch {s} ({sketches.names[s]})"))
            bar.step(stage="preprocess")
        users = _UserPoints(n)
        for (i, j), pts in user.items():
            for xi, yi, xj, yj in pts:
                users.link(i, j, users.add(i, (xi, yi)), users.add(j, (xj, yj)))
        users.settle()
        users.transitive(n)
        for s, p in enumerate(pre):
            extra = np.asarray(users.points[s], np.float64).reshape(-1, 2)
            keep = self._clear_of(p.samples, extra)
            self._append(
                sketches[s],
                sketches.names[s],
                p.filtered,
                p.centerline,
                np.concatenate([p.samples[keep], extra], 0),
                np.r_[p.is_junction[keep], np.zeros(len(extra), bool)],
                len(extra),
            )
            bar.step(stage="describe and mesh")
        for i, j in pairs:
            fx = users.direct.get((i, j), {})
            oi, oj = self.n_strokes[i], self.n_strokes[j]
            self.set_fixed(i, j, [oi + p for p in fx], [oj + q for q in fx.values()])
        self.history = self.run(pairs, bar)
        bar.close()

    def add_sketch(self, image, correspondences=None, *, progress=None):
        """Register one new drawing against the sketches already here.

        Only the pairs that involve the new sketch are matched and warped;
        the cycle-consistency scores of every pair are updated (the new
        sketch can confirm old matches). Points given on an existing sketch
        snap to its nearest sample; points on the new one become samples.
        The engine is left half-grown when this raises.

        Parameters
        ----------
        image : array or path
            Brought to the canvas like :func:`sketchsoup_nb.load_sketches`.
        correspondences : dict, optional
            ``{(new, j): [(x_new, y_new, x_j, y_j), ...]}`` (or ``(j, new)``)
            with ``new = engine.n``.
        progress : callable, tqdm or True, optional

        Returns
        -------
        int
            The new sketch's index.

        Raises
        ------
        InputError
            A bad image, or correspondences that do not involve the new sketch.
        RegistrationError
            The drawing has too few samples to mesh.

        References
        ----------
        .. [1] Arora et al., SketchSoup, 2017, section 6 (the design loop)
           and section 3.5.
        """
        new = self.n
        if new >= MAX_SKETCHES:
            raise InputError(f"a space holds at most {MAX_SKETCHES} sketches; it is full")
        img, _ = io.fit_to_canvas(image, self.shape, name="image")
        user = check_correspondences(correspondences, new + 1, self.shape)
        for i, j in user:
            if new not in (i, j):
                raise InputError(
                    f"correspondences[({i}, {j})] does not involve the new sketch {new}; "
                    "add_sketch only takes correspondences of the new sketch"
                )
        pairs = [(new, j) for j in range(new)] + [(j, new) for j in range(new)]
        bar = Progress(progress, self._steps(1, pairs), "preprocess")
        pre = self._preprocess(img, f"the new sketch {new}")
        bar.step(stage="preprocess")
        extra, links = [], []
        for (i, j), pts in user.items():
            for xi, yi, xj, yj in pts:
                mine, other, o = ((xi, yi), (xj, yj), j) if i == new else ((xj, yj), (xi, yi), i)
                # Distances in float32, the precision a space stores its samples in.
                samples = self.positions[o].astype(np.float32)
                d = np.hypot(*(samples - np.array(other, np.float32)).T)
                extra.append(mine)
                links.append((o, int(np.argmin(d))))
        extra = np.asarray(extra, np.float64).reshape(-1, 2)
        keep = self._clear_of(pre.samples, extra)
        self._append(
            img,
            f"sketch_{new}",
            pre.filtered,
            pre.centerline,
            np.concatenate([pre.samples[keep], extra]),
            np.r_[pre.is_junction[keep], np.zeros(len(extra), bool)],
            len(extra),
        )
        bar.step(stage="describe and mesh")
        base = int(keep.sum())
        for o in range(new):
            rows = [base + k for k, (oo, _) in enumerate(links) if oo == o]
            cols = [q for oo, q in links if oo == o]
            if rows:
                self.set_fixed(new, o, rows, cols)
                self.set_fixed(o, new, cols, rows)
        stats = self.run(pairs, bar)
        bar.close()
        self.history.append({"added": new, **stats[-1]})
        return new

    # -- sections 3.2 to 3.4 and the refinement -------------------------------------------------

    def _fixed_rows(self, i, j):
        f = self.fixed.get((i, j))
        return f[0] if f is not None and len(f[0]) else None

    def _match(self, i, j, start, hist, rows, cols, distance_weight):
        return match_points(
            start,
            hist,
            self._patches[i],
            self.positions[j],
            self._hists[j],
            self._patches[j],
            max_dist=self.max_dist,
            appearance_weight=self.params.appearance_weight,
            outlier_cost=self.params.outlier_cost,
            distance_weight=distance_weight,
            rows=rows,
            cols=cols,
        )

    def _initial_matches(self, pairs, bar):
        for i, j in pairs:
            fp, fq = self.fixed.get((i, j), (np.zeros(0, np.int64), np.zeros(0, np.int64)))
            rows = np.setdiff1d(np.arange(len(self.positions[i])), fp)
            cols = np.setdiff1d(np.arange(len(self.positions[j])), fq)
            pi = self.positions[i]
            start = _prealign(pi, self.positions[j]) if self.params.prealign else pi
            m = self._match(i, j, start, self._hists[i], rows, cols, 0.0)
            m.target[fp] = fq
            m.cost[fp] = 0.0
            self.target[(i, j)], self.cost[(i, j)] = m.target, m.cost
            bar.step(stage="initial matches")

    def _cycle_scores(self):
        n = self.n
        target = self._grid(self.target)
        masks = all_confirmations(self.positions, target, self.eps_px)
        fixed = [[self._fixed_rows(i, j) for j in range(n)] for i in range(n)]
        return target, masks, scores_from(masks, fixed, n), fixed

    def run(self, pairs, bar):
        """Sections 3.2-3.4 and the refinement for ``pairs``.

        Every pair takes part in cycle consistency; only ``pairs`` are
        matched, improved, warped and refined.

        Parameters
        ----------
        pairs : list of (i, j)
        bar : Progress

        Returns
        -------
        list of dict
            Per iteration: ``iteration``, ``replaced`` (matches replaced by
            transitive alternatives), ``mean_score`` and ``matched``
            (fraction of samples with a match) over ``pairs``.

        References
        ----------
        .. [1] Arora et al., SketchSoup, 2017, sections 3.2-3.4, eqs. (1)-(4).
        """
        self._initial_matches(pairs, bar)
        iterations = self.params.iterations
        active = set(pairs)
        stats = []
        for it in range(iterations + 1):
            target, masks, scores, fixed = self._cycle_scores()
            n_replaced = 0
            if it < iterations:
                new, n_replaced = improve(self.positions, target, masks, scores, fixed)
                for key in active:
                    self.target[key] = new[key[0]][key[1]]
                target, masks, scores, fixed = self._cycle_scores()
            for i in range(self.n):
                for j in range(self.n):
                    if i != j:
                        self.scores[(i, j)] = scores[i][j]
            bar.step(stage="cycle consistency")
            for i, j in pairs:
                self._warp(i, j)
                bar.step(stage="warp")
            stats.append(self._stats(it, n_replaced, pairs))
            if it == iterations:
                break
            for i, j in pairs:
                self._rematch(i, j)
                bar.step(stage="re-match")
        if self.params.refine:
            for i, j in pairs:
                self._refine(i, j, unconstrained=not self.params.refine_matches)
                bar.step(stage="refine")
            for _ in range(self.params.refine_from_chain if self.n > 2 else 0):
                self._refine_from_chains(pairs)
        return stats

    def _stats(self, it, n_replaced, pairs):
        return {
            "iteration": it,
            "replaced": n_replaced,
            "mean_score": float(
                np.mean([self.scores[k][self.target[k] >= 0].mean() for k in pairs])
            ),
            "matched": float(np.mean([(self.target[k] >= 0).mean() for k in pairs])),
        }

    def _warp(self, i, j):
        # Eq. 3: high-quality matches weigh their score, the others their
        # matching confidence 1 - cost in [0, 1].
        t = self.target[(i, j)]
        sc = self.scores[(i, j)]
        weight = np.where(sc >= HIGH_QUALITY, sc.astype(np.float64), 1.0 - self.cost[(i, j)])
        ids = np.nonzero(t >= 0)[0]
        self.warped[(i, j)] = self._warpers[i].solve(ids, self.positions[j][t[ids]], weight[ids])

    def _rematch(self, i, j):
        sc, t = self.scores[(i, j)], self.target[(i, j)]
        wpos = self.warped[(i, j)][: len(self.positions[i])]
        hist_w, _ = shape_contexts(wpos)
        low = (sc < HIGH_QUALITY) | (t < 0)
        fx = self._fixed_rows(i, j)
        if fx is not None:
            low[fx] = False
        rows = np.nonzero(low)[0]
        cols = np.setdiff1d(np.arange(len(self.positions[j])), t[~low & (t >= 0)])
        m = self._match(i, j, wpos, hist_w, rows, cols, self.params.distance_weight)
        t[rows] = m.target[rows]
        self.cost[(i, j)][rows] = m.cost[rows]

    def _pyramid(self, s):
        if s not in self._levels:
            h, w = self.shape
            sigmas = [max(0.7, r * max(h, w) / PAPER_SIZE) for r in self.params.refine_sigmas]
            self._levels[s] = (sigmas, ink_pyramid(self.filtered[s], sigmas))
        return self._levels[s]

    def _refine(self, i, j, chained=None, *, unconstrained=False):
        """Refine the warp of (i, j) on the ink, from every start, and keep the best.

        With ``chained`` (vertices of i carried along a chain of warps), refine
        from that start only, held by the user points alone, and keep it if it
        beats the present warp. ``unconstrained`` drops the matches from the
        constraints of the other starts too.
        """
        p = self.params
        t, sc = self.target[(i, j)], self.scores[(i, j)]
        good = (t >= 0) & (sc >= HIGH_QUALITY)
        fx = self._fixed_rows(i, j)
        if fx is not None:
            good[fx] = True
        ids = np.nonzero(good)[0]
        weight = sc[ids].astype(np.float64)
        if fx is not None:
            weight[np.isin(ids, fx)] = USER_REFINE_WEIGHT * p.image_weight
        if i not in self._interps:
            self._interps[i] = DenseInterpolator(self.meshes[i])
        sigmas, levels_i = self._pyramid(i)
        _, levels_j = self._pyramid(j)
        if chained is not None or unconstrained:
            # From a chain, only the user points hold: the pair's own matches
            # are what the chain is to correct (they pull it back to the
            # direct warp, within a pixel).
            user = np.isin(ids, fx) if fx is not None else np.zeros(len(ids), bool)
            ids, weight = ids[user], weight[user]
        constraints = (ids, self.positions[j][t[ids]], weight)
        # Two starts when the cycle-consistent matches are few (a pair, or
        # sketches that disagree): the match-warp result and no warp at all,
        # which wins when the drawings differ by a small smooth warp and shape
        # context confuses neighbouring strokes. Keep the better fit.
        starts = [(self.warped[(i, j)], 0)]
        best = None
        matched = t >= 0
        confirmed = float((sc[matched] >= HIGH_QUALITY).mean()) if matched.any() else 0.0
        if chained is None and p.refine_from_identity and confirmed < 0.5:
            starts.append((self.meshes[i].vertices.copy(), 0))
        if chained is None and p.flow_start != "none":
            flow = flow_field(self.filtered[i], self.filtered[j], p.flow_start)
            rest = self.meshes[i].vertices
            starts.append((rest + sample_field(flow, rest), 0))
        click_targets = None if fx is None else self.positions[j][t[fx]]
        if chained is None and fx is not None:
            # With user points, also the smooth map of the clicks alone
            # (fit_points), refined from the second level on: the clicks
            # already align it coarsely, and the blurriest level can let
            # strokes drawn in one sketch (or hatching) pull a refinement that
            # started right into a wrong fit with a lower coarse energy. The
            # finest level's energy tells which refinement converged.
            clicked = fit_points(self.positions[i][fx], click_targets, self.meshes[i].vertices)
            starts.append((clicked, CLICK_FIRST_LEVEL))
        if chained is not None:
            w = self.warped[(i, j)]
            best = (self._refine_key(i, j, w, fx, click_targets), w)
            starts = [(chained, 0)]
        for start, first in starts:
            w = refine_dense(
                self._warpers[i],
                self._interps[i],
                start,
                levels_i,
                levels_j,
                sigmas,
                constraints,
                steps=p.refine,
                weight=p.image_weight,
                relax=p.refine_relax,
                damping=p.refine_damping,
                first_level=first,
            )
            key = self._refine_key(i, j, w, fx, click_targets)
            if best is None or key < best[0]:
                best = (key, w)
        self.warped[(i, j)] = best[1]

    def _refine_key(self, i, j, warped, fx, click_targets):
        finest_i, finest_j = self._pyramid(i)[1][-1], self._pyramid(j)[1][-1]
        e = image_energy(self._interps[i], warped, finest_i, finest_j)
        # A warp that lets go of a user point loses to one that keeps them.
        miss = 0.0 if fx is None else float(np.hypot(*(warped[fx] - click_targets).T).max())
        return (miss > CLICK_TOLERANCE, e)

    def _refine_from_chains(self, pairs):
        """Refine each pair again from the best chain of warps through other sketches.

        Only for pairs whose best chain (:func:`chain_candidates`, scored by
        :func:`chain_energy` at the coarsest refinement level) aligns the ink
        better than the direct warp; the refined chain replaces the warp when
        its final image energy is lower.

        References
        ----------
        .. [1] Arora et al., SketchSoup, 2017, figure 10 (far pairs through an
           in-between sketch).
        """
        n = self.n
        fields = {}
        for a in range(n):
            if a not in self._interps:
                self._interps[a] = DenseInterpolator(self.meshes[a])
            for b in range(n):
                if a != b:
                    fields[(a, b)] = self._interps[a].field(self.warped[(a, b)])
        coarse = [self._pyramid(s)[1][0] for s in range(n)]

        def energy(path):
            steps = [fields[(a, b)] for a, b in zip(path[:-1], path[1:], strict=True)]
            return chain_energy(steps, coarse[path[0]], coarse[path[-1]])

        edges = {key: energy(key) for key in fields}
        for i, j in pairs:
            best, best_path = edges[(i, j)], None
            for path in chain_candidates(n, i, j, edges):
                e = energy(path)
                if e < best:
                    best, best_path = e, path
            if best_path is None:
                continue
            x = self.meshes[i].vertices.copy()
            for a, b in zip(best_path[:-1], best_path[1:], strict=True):
                x = x + sample_field(fields[(a, b)], x)
            self._refine(i, j, chained=x)
