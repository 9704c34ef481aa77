"""Match-warp registration of a set of sketches (SketchSoup section 3).

Pre-process every sketch (3.1), match the samples of every ordered pair
(3.2), then iterate: cycle-consistency scores and transitive improvement
(3.3), a shape-preserving mesh warp per pair guided by the matches (3.4), and
re-description and re-matching of the low-quality samples against the warped
sketch. User correspondences are made transitive, kept fixed and scored
N - 2 (3.5).
"""

import math
from pathlib import Path

import numpy as np

from .. import io
from .._progress import Progress
from .._validate import check_finite, check_int, check_number
from ..errors import InputError
from ._cycles import MAX_SKETCHES, all_confirmations, improve, scores_from
from ._match import match_points, patch_descriptors, shape_contexts
from ._preprocess import preprocess
from ._refine import image_energy, ink_pyramid, refine_dense
from ._space import SketchSpace
from ._warp import DenseInterpolator, MeshWarper, build_mesh

#: Section 3.4: matches scoring at least this are high quality.
HIGH_QUALITY = 2

#: User points of one sketch closer than this are one point.
SAME_POINT = 0.5


def _check_correspondences(correspondences, n, shape):
    """Validate user correspondences; return {(i, j): float64 (K, 4)}."""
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
    """User correspondences as samples and fixed matches (section 3.5)."""

    def __init__(self, n):
        self.points = [[] for _ in range(n)]  # extra samples per sketch (x, y)
        self.direct = {}  # (i, j) -> {p_local: q_local}

    def add(self, s, xy):
        for k, p in enumerate(self.points[s]):
            if (p[0] - xy[0]) ** 2 + (p[1] - xy[1]) ** 2 <= SAME_POINT**2:
                return k
        self.points[s].append((float(xy[0]), float(xy[1])))
        return len(self.points[s]) - 1

    def link(self, i, j, p, q, eps):
        for a, b, x, y in ((i, j, p, q), (j, i, q, p)):
            m = self.direct.setdefault((a, b), {})
            if x in m and m[x] != y:
                old = np.array(self.points[b][m[x]])
                new = np.array(self.points[b][y])
                if np.hypot(*(old - new)) > eps:
                    xy = self.points[a][x]
                    raise InputError(
                        f"correspondences contradict each other: point ({xy[0]:g}, {xy[1]:g}) "
                        f"of sketch {a} is matched to both ({old[0]:g}, {old[1]:g}) and "
                        f"({new[0]:g}, {new[1]:g}) in sketch {b}"
                    )
            m[x] = y

    def transitive(self, n, eps):
        """Fixed matches between partners of a common sketch (through its points)."""
        derived = {}
        for r in range(n):
            partners = [b for (a, b) in self.direct if a == r]
            for a in partners:
                for b in partners:
                    if a == b or (a, b) in self.direct:
                        continue
                    ra = self.direct[(r, a)]
                    rb = self.direct[(r, b)]
                    for pr, qa in ra.items():
                        best, best_d = None, eps
                        pa = np.array(self.points[r][pr])
                        for pr2, qb in rb.items():
                            d = np.hypot(*(pa - np.array(self.points[r][pr2])))
                            if d < best_d:
                                best, best_d = qb, d
                        if best is not None:
                            derived.setdefault((a, b), {})[qa] = best
        for key, m in derived.items():
            self.direct.setdefault(key, {})
            for p, q in m.items():
                self.direct[key].setdefault(p, q)


def register(
    sketches,
    correspondences=None,
    *,
    cell=10.0,
    eps=0.02,
    w_c=5.0,
    w_s=6.0,
    iterations=3,
    appearance_weight=0.1,
    outlier_cost=0.6,
    distance_weight=0.5,
    max_match_distance=0.1,
    rgf_sigma_space=4.0,
    rgf_sigma_color=0.05,
    rgf_iterations=4,
    prealign=True,
    refine=10,
    refine_sigmas=(16.0, 8.0, 4.0, 2.0),
    image_weight=3000.0,
    refine_from_identity=True,
    refine_relax=30.0,
    refine_damping=0.005,
    progress=None,
):
    """Register sketches to each other with cycle-consistent match-warp.

    Parameters
    ----------
    sketches : folder, list of files, or list of arrays
        3 to 20 sketches of one concept (2 work, without cycle consistency),
        dark ink on white; see :func:`sketchsoup_nb.load_sketches`.
    correspondences : dict or path, optional
        User correspondences ``{(i, j): [(x_i, y_i, x_j, y_j), ...]}`` in
        canvas pixels (typically 3 to 5 between a representative sketch and
        each other one), or the JSON file the picker writes.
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
    refine_from_identity : bool
        When fewer than half of a pair's matches are confirmed by cycles,
        also refine from no warp at all, and keep whichever start ends with
        the lower image misalignment.
    progress : callable, tqdm or True, optional
        Reports every stage.

    Returns
    -------
    SketchSpace

    Raises
    ------
    InputError
        Fewer than 2 sketches, a blank sketch, or bad correspondences
        (unknown sketch, outside the image, NaN, contradictory).
    RegistrationError
        A sketch has too few samples to mesh.

    References
    ----------
    Arora et al., SketchSoup, CGF 2017, section 3, eqs. 1-4.
    """
    sk = sketches if isinstance(sketches, io.Sketches) else io.load_sketches(sketches)
    n = len(sk)
    params = {
        "cell": cell,
        "eps": eps,
        "w_c": w_c,
        "w_s": w_s,
        "iterations": iterations,
        "appearance_weight": appearance_weight,
        "outlier_cost": outlier_cost,
        "distance_weight": distance_weight,
        "max_match_distance": max_match_distance,
        "rgf_sigma_space": rgf_sigma_space,
        "rgf_sigma_color": rgf_sigma_color,
        "rgf_iterations": rgf_iterations,
        "prealign": prealign,
        "refine": refine,
        "refine_sigmas": list(refine_sigmas),
        "image_weight": image_weight,
        "refine_from_identity": refine_from_identity,
        "refine_relax": refine_relax,
        "refine_damping": refine_damping,
    }
    _check_params(params, n)
    h, w = sk.shape
    eps_px = eps * max(h, w)
    user_pts = _check_correspondences(correspondences, n, (h, w))
    pairs = [(i, j) for i in range(n) for j in range(n) if i != j]
    bar = Progress(progress, _steps(n, pairs, params), "preprocess")

    pre = []
    for s in range(n):
        pre.append(_preprocess(sk[s], params, f"sketch {s} ({sk.names[s]})"))
        bar.step(stage="preprocess")

    users = _UserPoints(n)
    for (i, j), pts in user_pts.items():
        for xi, yi, xj, yj in pts:
            users.link(i, j, users.add(i, (xi, yi)), users.add(j, (xj, yj)), eps_px)
    users.transitive(n, eps_px)

    eng = _Engine((h, w), params)
    for s in range(n):
        extra = np.asarray(users.points[s], np.float64).reshape(-1, 2)
        eng.add(pre[s].filtered, np.concatenate([pre[s].samples, extra], 0), len(extra))
        bar.step(stage="describe and mesh")
    for i, j in pairs:
        fx = users.direct.get((i, j), {})
        oi, oj = eng.n_strokes[i], eng.n_strokes[j]
        eng.set_fixed(i, j, [oi + p for p in fx], [oj + q for q in fx.values()])
    eng.run(pairs, bar)
    bar.close()
    return SketchSpace(
        images=[np.asarray(im, np.float32) for im in sk],
        names=list(sk.names),
        filtered=[p.filtered for p in pre],
        centerlines=[p.centerline for p in pre],
        samples=[p.astype(np.float32) for p in eng.positions],
        is_junction=[
            np.r_[p.is_junction, np.zeros(len(eng.positions[s]) - len(p.samples), bool)]
            for s, p in enumerate(pre)
        ],
        is_user=[np.arange(len(eng.positions[s])) >= eng.n_strokes[s] for s in range(n)],
        meshes=eng.meshes,
        target=eng.grid(eng.target),
        scores=eng.grid(eng.scores),
        cost=eng.grid(eng.cost),
        fixed=eng.grid(eng.fixed),
        warped=eng.grid(eng.warped),
        params=params,
        history=eng.history,
    )


def _check_params(params, n):
    if n > MAX_SKETCHES:
        raise InputError(f"at most {MAX_SKETCHES} sketches can be registered at once, got {n}")
    check_int(params["iterations"], "iterations", low=0, high=20)
    check_int(params["refine"], "refine", low=0, high=50)
    for name in ("eps", "max_match_distance"):
        check_number(params[name], name, low=0.0, high=1.0)
    for name in ("w_c", "w_s"):
        check_number(params[name], name, low=1e-9)


def _steps(n, pairs, params):
    per_pair = 1 + 2 * params["iterations"] + 1 + bool(params["refine"])
    return n * 2 + len(pairs) * per_pair + params["iterations"] + 1


def _preprocess(image, params, name):
    return preprocess(
        image,
        cell=params["cell"],
        rgf_sigma_space=params["rgf_sigma_space"],
        rgf_sigma_color=params["rgf_sigma_color"],
        rgf_iterations=params["rgf_iterations"],
        name=name,
    )


class _Engine:
    """The state of a registration, which can grow by one sketch at a time.

    Per sketch: filtered image, sample positions (stroke samples, then user
    points), shape contexts, patches, mesh and its warper. Per ordered pair
    (i, j): match targets, costs, fixed (user) rows, scores and warped mesh.
    :meth:`run` does sections 3.2 to 3.4 (and the refinement) for the given
    pairs, using every pair for cycle consistency.
    """

    def __init__(self, shape, params):
        self.shape = shape
        self.p = params
        h, w = shape
        self.eps_px = params["eps"] * max(h, w)
        self.max_dist = math.ceil(params["max_match_distance"] * min(h, w))
        self.filtered, self.positions, self.n_strokes = [], [], []
        self.hists, self.patches, self.meshes, self.warpers = [], [], [], []
        self.target, self.cost, self.fixed, self.scores, self.warped = {}, {}, {}, {}, {}
        self.history = []
        self._interps, self._levels = {}, {}

    @property
    def n(self):
        return len(self.positions)

    def add(self, filtered, positions, n_user=0, mesh=None):
        positions = np.asarray(positions, np.float64)
        self.filtered.append(filtered)
        self.positions.append(positions)
        self.n_strokes.append(len(positions) - n_user)
        self.hists.append(shape_contexts(positions)[0])
        self.patches.append(patch_descriptors(filtered, positions))
        mesh = mesh or build_mesh(positions, self.shape)
        self.meshes.append(mesh)
        self.warpers.append(MeshWarper(mesh, w_c=self.p["w_c"], w_s=self.p["w_s"]))

    def set_fixed(self, i, j, rows, cols):
        rows = np.asarray(rows, np.int64)
        self.fixed[(i, j)] = (rows, np.asarray(cols, np.int64))

    def grid(self, d):
        n = self.n
        return [[d.get((i, j)) if i != j else None for j in range(n)] for i in range(n)]

    def _fixed_rows(self, i, j):
        f = self.fixed.get((i, j))
        return f[0] if f is not None and len(f[0]) else None

    def _match(self, i, j, start, hist, rows, cols, distance_weight):
        return match_points(
            start,
            hist,
            self.patches[i],
            self.positions[j],
            self.hists[j],
            self.patches[j],
            max_dist=self.max_dist,
            appearance_weight=self.p["appearance_weight"],
            outlier_cost=self.p["outlier_cost"],
            distance_weight=distance_weight,
            rows=rows,
            cols=cols,
        )

    def initial_matches(self, pairs, bar):
        for i, j in pairs:
            fp, fq = self.fixed.get((i, j), (np.zeros(0, np.int64), np.zeros(0, np.int64)))
            rows = np.setdiff1d(np.arange(len(self.positions[i])), fp)
            cols = np.setdiff1d(np.arange(len(self.positions[j])), fq)
            pi = self.positions[i]
            start = _prealign(pi, self.positions[j]) if self.p["prealign"] else pi
            m = self._match(i, j, start, self.hists[i], rows, cols, 0.0)
            m.target[fp] = fq
            m.cost[fp] = 0.0
            self.target[(i, j)], self.cost[(i, j)] = m.target, m.cost
            bar.step(stage="initial matches")

    def _cycle_scores(self):
        n = self.n
        target = self.grid(self.target)
        masks = all_confirmations(self.positions, target, self.eps_px)
        fixed = [[self._fixed_rows(i, j) for j in range(n)] for i in range(n)]
        return target, masks, scores_from(masks, fixed, n), fixed

    def run(self, pairs, bar):
        """Sections 3.2-3.4 and the refinement for ``pairs``."""
        self.initial_matches(pairs, bar)
        iterations = self.p["iterations"]
        active = set(pairs)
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
            self.history.append(self._stats(it, n_replaced, pairs))
            if it == iterations:
                break
            for i, j in pairs:
                self._rematch(i, j)
                bar.step(stage="re-match")
        if self.p["refine"]:
            for i, j in pairs:
                self._refine(i, j)
                bar.step(stage="refine")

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
        t = self.target[(i, j)]
        sc = self.scores[(i, j)]
        weight = np.where(sc >= HIGH_QUALITY, sc.astype(np.float64), 1.0 - self.cost[(i, j)])
        ids = np.nonzero(t >= 0)[0]
        self.warped[(i, j)] = self.warpers[i].solve(ids, self.positions[j][t[ids]], weight[ids])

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
        m = self._match(i, j, wpos, hist_w, rows, cols, self.p["distance_weight"])
        t[rows] = m.target[rows]
        self.cost[(i, j)][rows] = m.cost[rows]

    def _pyramid(self, s):
        if s not in self._levels:
            h, w = self.shape
            sigmas = [max(0.7, r * max(h, w) / 500.0) for r in self.p["refine_sigmas"]]
            self._levels[s] = (sigmas, ink_pyramid(self.filtered[s], sigmas))
        return self._levels[s]

    def _refine(self, i, j):
        t, sc = self.target[(i, j)], self.scores[(i, j)]
        good = (t >= 0) & (sc >= HIGH_QUALITY)
        fx = self._fixed_rows(i, j)
        if fx is not None:
            good[fx] = True
        ids = np.nonzero(good)[0]
        weight = sc[ids].astype(np.float64)
        if fx is not None:
            # User points stay put against the (strong) image term too.
            weight[np.isin(ids, fx)] = 10.0 * self.p["image_weight"]
        if i not in self._interps:
            self._interps[i] = DenseInterpolator(self.meshes[i])
        sigmas, levels_i = self._pyramid(i)
        _, levels_j = self._pyramid(j)
        constraints = (ids, self.positions[j][t[ids]], weight)
        # Two starts when the cycle-consistent matches are few (a pair, or
        # sketches that disagree): the match-warp result and no warp at all,
        # which wins when the drawings differ by a small smooth warp and shape
        # context confuses neighbouring strokes. Keep the better fit.
        starts = [self.warped[(i, j)]]
        matched = t >= 0
        confirmed = float((sc[matched] >= HIGH_QUALITY).mean()) if matched.any() else 0.0
        if self.p.get("refine_from_identity", True) and confirmed < 0.5:
            starts.append(self.meshes[i].vertices.copy())
        best = None
        for start in starts:
            w = refine_dense(
                self.warpers[i],
                self._interps[i],
                start,
                levels_i,
                levels_j,
                sigmas,
                constraints,
                steps=self.p["refine"],
                weight=self.p["image_weight"],
                relax=self.p.get("refine_relax", 1.0),
                damping=self.p.get("refine_damping", 0.5),
            )
            e = image_energy(self._interps[i], w, levels_i[-1], levels_j[-1])
            if best is None or e < best[0]:
                best = (e, w)
        self.warped[(i, j)] = best[1]
