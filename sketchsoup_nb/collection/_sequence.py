"""``Sequence``: what turns an ordered list of images into something worth watching.

The stages of sections 5.2, 6 and 7 of the smooth-sequences paper, each a
method that returns a new :class:`Sequence` and keeps the earlier stages
(``seq.stages``) for before/after figures:

>>> import sketchsoup_nb.datasets as datasets
>>> data = datasets.synthetic_silhouettes(4, "bottle", seed=1, size=96, dims=1)
>>> seq = Sequence.from_images(data.images, M=60)
>>> final = seq.align().dewobble(iterations=1).stabilise_colour()
>>> list(final.stages)
['raw', 'aligned', 'dewobbled', 'colour']
>>> len(final.frames(steps=2))
7
"""

from dataclasses import dataclass, replace

import cv2
import numpy as np

from .._images import levels_to_uint8, to_uint8
from .._progress import Progress
from .._validate import check_array_image, check_choice, check_int, check_number
from ..errors import InputError
from ..shape import OCCLUSION, contour, descriptor, foreground_mask, match
from . import _align, _appearance, _morph, _pictures, _wobble
from ._smoothness import LAMBDA

__all__ = ["BINARY_SAMPLES", "CANVAS_MARGIN", "Sequence", "Stage", "trajectory_energy"]

#: Default ``max_distance`` as a share of the largest possible IDSC distance
#: (every point of both contours unmatched, 2 M x 0.6): random pairs of
#: horses score 0.37-0.72 of it, random leaves 0.30-0.97.
TOO_DIFFERENT = 0.75

#: The aligned canvas is this much wider and taller than the aligned shapes'
#: bounding box (plus 2 pixels): a 3 % margin on every side, so that no
#: aligned outline touches the border.
CANVAS_MARGIN = 1.06

#: Whether the inputs are binary masks is decided on a strided sample of
#: about this many rows and columns of each image, as cheap for a large image
#: as for a small one.
BINARY_SAMPLES = 128


def trajectory_energy(p1, p2, p3, *, lam=None):
    """Mean smoothness energy of point trajectories through three shapes, as they stand.

    Unlike ``smoothness_energy`` (eq. 7), nothing is minimised over
    similarity transforms: this measures how smooth the trajectories are in
    the frame they are drawn in, which is what alignment and wobble
    reduction improve.

    Parameters
    ----------
    p1, p2, p3 : array-like, (..., M, 2)
        Corresponding points on the first, middle and last shape.
    lam : float, optional
        None gives E_smooth (eq. 5), ``|p1 - 2 p2 + p3|^2``; a number gives
        the full E = E_disp + lam E_smooth (eqs. 3-4).

    Returns
    -------
    float
        Mean over the trajectories, squared pixels.

    References
    ----------
    .. [1] Smooth image sequences paper, section 4.2, eqs. (3)-(5).

    Examples
    --------
    >>> import numpy as np
    >>> p = np.zeros((5, 2))
    >>> trajectory_energy(p, p + 1, p + 2)
    0.0
    """
    a, b, c = (np.asarray(p, np.float64) for p in (p1, p2, p3))
    if a.size == 0:
        return 0.0
    smooth = ((a - 2 * b + c) ** 2).sum(-1)
    if lam is None:
        return float(smooth.mean())
    lam = check_number(lam, "lam", low=0.0)
    disp = ((a - b) ** 2).sum(-1) + ((b - c) ** 2).sum(-1)
    return float((disp + lam * smooth).mean())


@dataclass(frozen=True, eq=False)
class Stage:
    """The images of a sequence at one stage of processing, on a common canvas.

    Attributes
    ----------
    name : str
        ``"raw"``, ``"aligned"``, ``"dewobbled"`` or ``"colour"``.
    images : tuple of ndarray, (H, W, 3) uint8
    masks : tuple of ndarray, (H, W) bool
    contours : ndarray of float64, (N, M, 2)
        Canvas pixels, counter-clockwise on screen.
    forward : ndarray of float64, (N - 1, M, 2)
        ``forward[k][i]``: the partner on image k + 1 of contour point i of k.
    backward : ndarray of float64, (N - 1, M, 2)
        ``backward[k][i]``: the partner on image k of contour point i of k + 1.
    distances : ndarray of float64, (N - 1,)
        IDSC distance of each consecutive pair.
    """

    name: str
    images: tuple
    masks: tuple
    contours: np.ndarray
    forward: np.ndarray
    backward: np.ndarray
    distances: np.ndarray

    def triplets(self):
        """Trajectories (p1, p2, p3), each (N - 2, M, 2): middle points and their partners."""
        return self.backward[:-1], self.contours[1:-1], self.forward[1:]


def _to_rgb8(image, name):
    img = check_array_image(image, name)
    if img.ndim == 3 and img.shape[2] == 4:
        alpha = img[:, :, 3:]
        img = img[:, :, :3] * alpha + (1.0 - alpha)
    if img.ndim == 2:
        img = np.repeat(img[:, :, None], 3, axis=2)
    return to_uint8(img)


def _background(image, mask):
    outside = image[~mask]
    if len(outside) == 0:
        return np.full(3, 255.0)
    return np.median(outside, axis=0).astype(np.float64)


def _two_colours(img8):
    """True when a strided sample of an RGB image holds at most two colours."""
    step_y = max(1, img8.shape[0] // BINARY_SAMPLES)
    step_x = max(1, img8.shape[1] // BINARY_SAMPLES)
    return len(np.unique(img8[::step_y, ::step_x].reshape(-1, 3), axis=0)) <= 2


def _raster(poly, shape):
    mask = np.zeros(shape, np.uint8)
    cv2.fillPoly(mask, [np.rint(poly * 16).astype(np.int32)], 1, lineType=cv2.LINE_8, shift=4)
    return mask.astype(bool)


def _partners(m, reverse=False):
    """Full correspondence of a Match, or of the same match read from b to a."""
    if not reverse:
        return m.full_correspondence()
    pairs = m.pairs[:, ::-1]
    pairs = np.ascontiguousarray(pairs[np.argsort(pairs[:, 0], kind="stable")])
    flipped = replace(
        m,
        pairs=pairs,
        unmatched=m.unmatched[::-1],
        contour_a=m.contour_b,
        contour_b=m.contour_a,
    )
    return flipped.full_correspondence()


class Sequence:
    """An ordered sequence of segmented images and its processing stages.

    Build one with :meth:`from_images` (``Collection.sequence(ids)`` does so
    with the collection's images). :meth:`align`, :meth:`dewobble` and
    :meth:`stabilise_colour` each return a **new** Sequence with one more
    stage; the one they were called on is unchanged, and every earlier stage
    stays available in :attr:`stages` (the raw one included), for
    :meth:`before_after_figure`. :meth:`frames` morphs through the latest
    stage.

    Attributes
    ----------
    names : list of str
    stages : dict of str to Stage
        In the order they were computed.
    backgrounds : ndarray of float64, (N, 3)
        Each image's background colour (median of the pixels outside its mask).
    binary : bool
        True when the inputs are binary masks (no colour to stabilise).
    notes : tuple of str
        What was skipped and why (for example colour stabilisation of masks).
    settings : dict
        M, kind, max_distance: how contours were sampled and matched; after
        :meth:`dewobble`, ``"dewobble"`` (its ``mls`` and ``grid``), which
        :meth:`dewobble_report` reads.

    References
    ----------
    .. [1] Smooth image sequences paper (``001``), sections 5.2, 6 and 7.
    """

    def __init__(self, stages, *, names, backgrounds, binary, settings, notes=()):
        self.stages = dict(stages)
        self.names = list(names)
        self.backgrounds = np.asarray(backgrounds, np.float64)
        self.binary = bool(binary)
        self.settings = dict(settings)
        self.notes = tuple(notes)
        #: The similarities of the last :meth:`align` (N, 2, 3), from the
        #: stage before it to the aligned canvas; None before.
        self.alignment = None
        self._meshes = {}

    def __len__(self):
        return len(self.names)

    def __repr__(self):
        return f"Sequence({len(self)} images, stages {list(self.stages)})"

    @property
    def stage(self):
        """The latest Stage."""
        return next(reversed(self.stages.values()))

    @property
    def images(self):
        """The latest stage's images (list of (H, W, 3) uint8)."""
        return list(self.stage.images)

    @property
    def masks(self):
        return list(self.stage.masks)

    @property
    def contours(self):
        return self.stage.contours

    def _with(self, stage, notes=()):
        stages = {k: v for k, v in self.stages.items() if k != stage.name}
        stages[stage.name] = stage
        return Sequence(
            stages,
            names=self.names,
            backgrounds=self.backgrounds,
            binary=self.binary,
            settings=self.settings,
            notes=self.notes + tuple(notes),
        ).__with_alignment(self.alignment)

    def __with_alignment(self, alignment):
        self.alignment = alignment
        return self

    # ------------------------------------------------------------------ build

    @classmethod
    def from_images(
        cls,
        images,
        *,
        masks=None,
        names=None,
        M=100,
        max_distance=None,
        kind="idsc",
        progress=None,
    ):
        """A sequence from images in order: masks, contours, descriptors, consecutive matches.

        Parameters
        ----------
        images : sequence of ndarray
            Foreground-segmented images (RGB, RGBA, grey or binary masks;
            uint8 or float in [0, 1]), at least 2. They may differ in size:
            each is centred on a canvas as large as the largest.
        masks : sequence of ndarray of bool, optional
            The objects; by default ``shape.foreground_mask`` of each image.
        names : sequence of str, optional
            Ids for messages and figures (default "0", "1", ...).
        M : int
            Contour samples (paper section 4.1: 100).
        max_distance : float, optional
            Largest IDSC distance of a consecutive pair; beyond it the pair is
            "too different to correspond". Default ``0.75 * 2 * 0.6 * M``
            (three quarters of the distance of two shapes with nothing matched).
        kind : {"idsc", "sc"}
            Shape context used for matching.
        progress : callable or tqdm, optional

        Returns
        -------
        Sequence
            With one stage, ``"raw"``.

        Raises
        ------
        InputError
            Fewer than 2 images; an image that is not a silhouette; masks of
            the wrong number or size; a consecutive pair too different to
            correspond (the message names the pair and its distance).
        """
        images = list(images)
        if len(images) < 2:
            raise InputError(
                f"a sequence needs at least 2 images, got {len(images)}: pass the images "
                "in order, first to last"
            )
        n = len(images)
        M = check_int(M, "M", low=8)
        check_choice(kind, "kind", ("idsc", "sc"))
        names = [str(i) for i in range(n)] if names is None else [str(x) for x in names]
        if len(names) != n:
            raise InputError(f"names has {len(names)} entries for {n} images")
        if masks is not None:
            masks = list(masks)
            if len(masks) != n:
                raise InputError(f"masks has {len(masks)} entries for {n} images")
        limit = 2 * OCCLUSION * M * TOO_DIFFERENT if max_distance is None else max_distance
        limit = check_number(limit, "max_distance", low=0.0)
        rgb, own_masks, binary = [], [], True
        for k, im in enumerate(images):
            where = f"images[{k}] ({names[k]!r})"
            arr = np.asarray(im)
            img8 = _to_rgb8(arr, where)
            binary &= _two_colours(img8)
            if masks is None:
                mask = foreground_mask(arr, name=where)
            else:
                mask = np.asarray(masks[k]).astype(bool)
                if mask.shape != img8.shape[:2]:
                    raise InputError(
                        f"masks[{k}] is {mask.shape[1]}x{mask.shape[0]} but {where} is "
                        f"{img8.shape[1]}x{img8.shape[0]}"
                    )
            rgb.append(img8)
            own_masks.append(mask)
        h = max(im.shape[0] for im in rgb)
        w = max(im.shape[1] for im in rgb)
        backgrounds = np.stack([_background(im, m) for im, m in zip(rgb, own_masks, strict=True)])
        canvas_images, canvas_masks = [], []
        for im, m, bg in zip(rgb, own_masks, backgrounds, strict=True):
            y0, x0 = (h - im.shape[0]) // 2, (w - im.shape[1]) // 2
            c = np.empty((h, w, 3), np.uint8)
            c[:] = levels_to_uint8(bg)
            c[y0 : y0 + im.shape[0], x0 : x0 + im.shape[1]] = im
            cm = np.zeros((h, w), bool)
            cm[y0 : y0 + im.shape[0], x0 : x0 + im.shape[1]] = m
            canvas_images.append(c)
            canvas_masks.append(cm)
        settings = {"M": M, "kind": kind, "max_distance": limit}
        with Progress(progress, 2 * n - 1, "contours") as bar:
            contours, descs = [], []
            for k, m in enumerate(canvas_masks):
                try:
                    xy = contour(m, M)
                except InputError as exc:
                    raise InputError(f"images[{k}] ({names[k]!r}): {exc}") from None
                contours.append(xy)
                descs.append(descriptor(xy, m, kind))
                bar.step(stage="contours")
            forward, backward, distances = _match_chain(descs, bar)
        for k, d in enumerate(distances):
            if d > limit:
                raise InputError(
                    f"images {names[k]!r} and {names[k + 1]!r} (positions {k} and {k + 1}) are "
                    f"too different to correspond: their IDSC distance is {d:.1f}, above "
                    f"max_distance={limit:.1f}; put images in between or raise max_distance"
                )
        stage = Stage(
            "raw",
            tuple(canvas_images),
            tuple(canvas_masks),
            np.stack(contours),
            forward,
            backward,
            distances,
        )
        return cls(
            {"raw": stage},
            names=names,
            backgrounds=backgrounds,
            binary=binary,
            settings=settings,
        )

    def _rematch(self, contours, shape, fixed=None):
        """Correspondence of new contours (their masks are the filled polygons)."""
        fixed = {} if fixed is None else fixed
        descs = []
        for k, c in enumerate(contours):
            if k in fixed:
                descs.append(fixed[k])
            else:
                descs.append(descriptor(c, _raster(c, shape), self.settings["kind"]))
        return _match_chain(descs)

    # ----------------------------------------------------------------- stages

    def align(self, *, lam=LAMBDA, gamma=_align.GAMMA):
        """Globally align the sequence with one similarity per image (section 5.2, eq. 9).

        Parameters
        ----------
        lam : float
            Weight of E_smooth in E (eq. 3; paper: 4).
        gamma : float
            Pullback weight (eq. 9; paper: 1).

        Returns
        -------
        Sequence
            A new sequence with the stage ``"aligned"`` added; the images are
            warped from the latest stage and the whole result is shifted to
            the middle of the canvas, which grows if the aligned shapes need
            more room (no scaling: energies stay in the same pixels).
        """
        st = self.stage
        transforms = _align.align_similarities(
            st.contours, st.forward, st.backward, lam=lam, gamma=gamma
        )
        h, w = st.images[0].shape[:2]
        moved = np.stack(
            [_align.apply_similarity(t, c) for t, c in zip(transforms, st.contours, strict=True)]
        )
        lo, hi = moved.reshape(-1, 2).min(0), moved.reshape(-1, 2).max(0)
        # The canvas grows to hold the aligned shapes rather than shrinking them,
        # so that energies of the stages are in the same pixels.
        w, h = (int(v) for v in np.maximum([w, h], np.ceil(CANVAS_MARGIN * (hi - lo)) + 2))
        centre = 0.5 * (lo + hi)
        # Then a translation to the middle of the canvas: only the last column moves.
        transforms = np.array(transforms, dtype=np.float64)
        transforms[:, :, 2] += [(w - 1) / 2 - centre[0], (h - 1) / 2 - centre[1]]
        images, masks = [], []
        for k, t in enumerate(transforms):
            bg = tuple(float(v) for v in self.backgrounds[k])
            images.append(
                cv2.warpAffine(st.images[k], t, (w, h), flags=cv2.INTER_LINEAR, borderValue=bg)
            )
            m = cv2.warpAffine(
                st.masks[k].astype(np.uint8) * 255, t, (w, h), flags=cv2.INTER_LINEAR
            )
            masks.append(m > 127)
        n = len(self)
        stage = Stage(
            "aligned",
            tuple(images),
            tuple(masks),
            np.stack([_align.apply_similarity(transforms[k], st.contours[k]) for k in range(n)]),
            np.stack(
                [_align.apply_similarity(transforms[k + 1], st.forward[k]) for k in range(n - 1)]
            ),
            np.stack(
                [_align.apply_similarity(transforms[k], st.backward[k]) for k in range(n - 1)]
            ),
            st.distances.copy(),
        )
        return self._with(stage).__with_alignment(transforms)

    def dewobble(
        self,
        *,
        iterations=_wobble.ITERATIONS,
        mls="rigid",
        grid=8,
        max_stretch=_wobble.MAX_STRETCH,
        min_iou=_wobble.MIN_IOU,
        progress=None,
    ):
        """Reduce residual wobble: 1:2:1 trajectory filter, then a bounded MLS warp (section 6.1).

        The contour trajectories are low-passed as in the paper (10 passes,
        resampling and re-matching after each). Then each inner image is
        warped by moving least squares from its contour towards where the
        filter took it (after its first pass, or after all of them), but only
        so far that its shape stays whole: all of its displacements are scaled
        down together until the warp stretches or shortens no segment by more
        than ``max_stretch`` and its mask keeps an IoU of at least ``min_iou``
        with the mask before (``_wobble.bounded_targets``; the paper's figure
        9 shows what unbounded warps do on short paths with large pose
        changes). Among the fractions 0, 1/4, ..., 1 of these bounded moves,
        each image takes the one that makes the trajectories smoothest (eq.
        5), the correspondences carried through the warps as :meth:`align`
        carries them through its similarities (``_wobble.settle``): the energy
        never rises. The new stage's contours are the warped contour points,
        so the stage shows what its images show; its pair distances are those
        of the stage before.

        Parameters
        ----------
        iterations : int
            Filter passes, each followed by resampling and re-matching
            (paper: 10).
        mls : {"rigid", "similarity"}
            Moving-least-squares deformation of the interior (Schaefer et al.).
            Rigid scales nothing locally; within the bounds the two measured
            alike (``benchmarks/dewobble.py``).
        grid : int
            Pixels between the nodes the inverse MLS map is evaluated on.
        max_stretch : float
            Largest local stretch of each warp (see :meth:`dewobble_report`).
        min_iou : float
            Smallest IoU of each de-wobbled mask with the mask before.
        progress : callable or tqdm, optional

        Returns
        -------
        Sequence
            A new sequence with the stage ``"dewobbled"`` added; the first and
            last images are unchanged. The warp's options are kept in
            ``settings["dewobble"]`` for :meth:`dewobble_report`.

        References
        ----------
        .. [1] Smooth image sequences paper, section 6.1 and figure 9;
           Schaefer, McPhail and Warren, SIGGRAPH 2006.
        """
        check_choice(mls, "mls", ("similarity", "rigid"))
        iterations = check_int(iterations, "iterations", low=0)
        grid = check_int(grid, "grid", low=1)
        st = self.stage
        shape = st.images[0].shape[:2]
        n = len(self)
        ends = {
            0: descriptor(st.contours[0], st.masks[0], self.settings["kind"]),
            n - 1: descriptor(st.contours[-1], st.masks[-1], self.settings["kind"]),
        }
        with Progress(progress, iterations + max(n - 2, 0), "de-wobbling") as bar:

            def rematch(c):
                bar.step(stage="de-wobbling")
                return self._rematch(c, shape, ends)

            _, tracked, _, _, _ = _wobble.dewobble_contours(
                st.contours, st.forward, st.backward, rematch, iterations=iterations
            )
            # Where the filter takes each point after its first pass (the stage's own
            # correspondences) and after all passes (re-matched after each): each
            # image may go part of the way to either, within the bounds.
            first = _wobble.smoothing_step(st.contours, st.forward, st.backward)
            candidates = [st.contours[0][None]]
            for k in range(1, n - 1):
                goals = tracked[k][None] if iterations == 0 else np.stack([first[k], tracked[k]])
                candidates.append(
                    _wobble.candidate_contours(
                        st.masks[k],
                        st.contours[k],
                        goals,
                        kind=mls,
                        grid=grid,
                        max_stretch=max_stretch,
                        min_iou=min_iou,
                    )
                )
            candidates.append(st.contours[-1][None])
            # How far each image goes: the smoothest trajectories (eq. 5) with the
            # correspondences carried through the warps, as align() carries them.
            _, contours, fwd, bwd = _wobble.settle(
                st.contours, st.forward, st.backward, candidates, kind=mls
            )
            images, masks = list(st.images), list(st.masks)
            for k in range(1, n - 1):
                bg = tuple(float(v) for v in self.backgrounds[k])
                images[k] = _wobble.mls_warp(
                    st.images[k], st.contours[k], contours[k], kind=mls, grid=grid, border_value=bg
                )
                masks[k] = _wobble.warp_mask(
                    st.masks[k], st.contours[k], contours[k], kind=mls, grid=grid
                )
                bar.step(stage="warping")
        stage = Stage(
            "dewobbled",
            tuple(images),
            tuple(masks),
            contours,
            fwd,
            bwd,
            st.distances.copy(),
        )
        out = self._with(stage)
        out.settings["dewobble"] = {"mls": mls, "grid": grid}
        return out

    def dewobble_report(self):
        """How much de-wobbling changed each image: mask IoU and the warp's largest stretch.

        Returns
        -------
        dict of str to ndarray of float64, (N,)
            ``"iou"``: intersection over union of each de-wobbled mask with
            its mask in the stage before de-wobbling (usually ``"aligned"``).
            ``"stretch"``: the largest local stretch of the image's MLS warp
            over the de-wobbled shape, ``max(s1, 1 / s2)`` with ``s1 >= s2``
            the singular values of the warp's Jacobian, taken on each cell of
            the grid the warp is evaluated on that touches the shape (1 for a
            rigid motion, infinite for a fold; the same for the warp and its
            inverse). The first and last images are not warped: 1.0 and 1.0.

        Raises
        ------
        InputError
            The sequence has no ``"dewobbled"`` stage.

        References
        ----------
        .. [1] Smooth image sequences paper, section 6.1; issue 15's bounds
           (IoU >= 0.95, stretch <= 1.5).
        """
        names = list(self.stages)
        if "dewobbled" not in names:
            raise InputError(
                f"this sequence has no 'dewobbled' stage (stages {names}): call dewobble() first"
            )
        after = self.stages["dewobbled"]
        before = self.stages[names[names.index("dewobbled") - 1]]
        opts = self.settings["dewobble"]
        n = len(self)
        iou, stretch = np.ones(n), np.ones(n)
        for k in range(1, n - 1):
            iou[k] = _wobble.mask_iou(after.masks[k], before.masks[k])
            stretch[k] = _wobble.warp_stretch(
                after.masks[k],
                before.contours[k],
                after.contours[k],
                kind=opts["mls"],
                grid=opts["grid"],
            )
        return {"iou": iou, "stretch": stretch}

    def stabilise_colour(self):
        """Carry the end images' colours to the inner ones (section 6.2).

        Returns
        -------
        Sequence
            A new sequence with the stage ``"colour"`` added. For binary masks
            there is no colour to stabilise: the stage is a copy and a note
            saying so is added to :attr:`notes` (no error, no warning).
        """
        st = self.stage
        if self.binary:
            note = "colour stabilisation skipped: the images are binary masks, there is no colour"
            return self._with(replace(st, name="colour"), notes=(note,))
        images = _appearance.stabilise_colours(
            list(st.images), list(st.masks), st.contours, st.forward, st.backward
        )
        return self._with(replace(st, name="colour", images=tuple(images)))

    # --------------------------------------------------------------- measures

    def _stage(self, stage):
        if stage is None:
            return self.stage
        if stage not in self.stages:
            raise InputError(f"stage must be one of {list(self.stages)}, got {stage!r}")
        return self.stages[stage]

    def energy(self, stage=None, *, lam=None):
        """Mean smoothness energy of the contour trajectories (eq. 5; eq. 3 with ``lam``).

        Over every triplet of consecutive images: the middle image's contour
        points and their partners on its neighbours, as drawn in the stage
        (see :func:`trajectory_energy`). 0 for a sequence of 2 images.
        """
        return trajectory_energy(*self._stage(stage).triplets(), lam=lam)

    def chroma_jumps(self, stage=None):
        """CIELAB chroma change between consecutive images.

        Returns
        -------
        ndarray of float64, (N - 1,)
            The distance between the mean (a, b) chroma of the objects of
            images k and k + 1.
        """
        st = self._stage(stage)
        means = np.stack(
            [
                _appearance.to_lab(im)[m][:, 1:].mean(0) if m.any() else np.zeros(2)
                for im, m in zip(st.images, st.masks, strict=True)
            ]
        )
        return np.linalg.norm(np.diff(means, axis=0), axis=1)

    # ------------------------------------------------------------------ morph

    def mesh(self, k):
        """The forward triangulation of pair (k, k + 1): on image k's shape, towards k + 1."""
        return self.meshes(k)[0]

    def meshes(self, k):
        """Both triangulations of pair (k, k + 1) of the latest stage (built once).

        Returns
        -------
        (PairMesh, PairMesh)
            On image k's shape towards k + 1 (the forward partners), and on
            image k + 1's towards k (the backward partners).
        """
        k = check_int(k, "k", low=0, high=len(self) - 2)
        if k not in self._meshes:
            st = self.stage
            shape = st.images[0].shape
            self._meshes[k] = (
                _two_sided_half(shape, st.contours[k], st.forward[k], st.masks[k]),
                _two_sided_half(shape, st.contours[k + 1], st.backward[k], st.masks[k + 1]),
            )
        return self._meshes[k]

    def iter_frames(self, steps=8, textures="all", *, rgba=False):
        """Frames of the data-driven morph through the sequence, one at a time (section 7.1).

        Each pair is meshed from both sides (:meth:`meshes`); each side warps
        its own image and silhouette, and the two are composited with
        weights (1 - t, t), so a part that one image has and the other has
        not fades in or out rather than snapping (``_morph`` explains).

        Parameters
        ----------
        steps : int
            Frames per consecutive pair; frame ``k * steps`` is image k itself
            with ``textures="all"``.
        textures : "all", "ends" or int
            Whose textures are shown: every image (the N-step morph), only the
            two ends carried along the chain (the direct morph), or that many
            evenly chosen images.
        rgba : bool
            Yield RGBA frames: the fourth channel is the drawn object's
            coverage, for laying the morph over another background.

        Yields
        ------
        ndarray of uint8, (H, W, 3) or (H, W, 4)
            ``(N - 1) * steps + 1`` frames; pass the generator to
            ``io.save_animation`` to stream a long morph to the file.
        """
        steps = check_int(steps, "steps", low=1)
        _morph.texture_anchors(textures, len(self))
        return _morph.iter_morph(
            self.images,
            self.masks,
            self.meshes,
            self.backgrounds,
            steps=steps,
            textures=textures,
            rgba=bool(rgba),
        )

    def frames(self, steps=8, textures="all", *, rgba=False):
        """The morph's frames as a list; see :meth:`iter_frames`."""
        return list(self.iter_frames(steps=steps, textures=textures, rgba=rgba))

    def direct_mesh(self):
        """The forward triangulation of the direct morph; see :meth:`direct_meshes`."""
        return self.direct_meshes()[0]

    def direct_meshes(self):
        """Both triangulations of the direct morph from the first image to the last.

        The baseline of the paper's figure 8 (bottom row): one two-image
        triangulation morph from the end-to-end IDSC correspondence, ignoring
        the images in between (built once), rendered as the pair morphs are.
        """
        if "direct" not in self._meshes:
            st = self.stage
            kind = self.settings["kind"]
            a = descriptor(st.contours[0], st.masks[0], kind)
            b = descriptor(st.contours[-1], st.masks[-1], kind)
            m = match(a, b)
            shape = st.images[0].shape
            self._meshes["direct"] = (
                _two_sided_half(shape, st.contours[0], _partners(m), st.masks[0]),
                _two_sided_half(shape, st.contours[-1], _partners(m, True), st.masks[-1]),
            )
        return self._meshes["direct"]

    def direct_frames(self, steps=8):
        """Frames of the direct two-image morph (see :meth:`direct_meshes`), for comparison.

        Returns
        -------
        list of ndarray of uint8, (H, W, 3)
            ``steps + 1`` frames from the first image to the last.
        """
        steps = check_int(steps, "steps", low=1)
        meshes = self.direct_meshes()
        a = _morph.image_layer(self.images[0], self.masks[0], self.backgrounds[0])
        b = _morph.image_layer(self.images[-1], self.masks[-1], self.backgrounds[-1])
        bg0, bg1 = self.backgrounds[0], self.backgrounds[-1]
        frames = [self.images[0]]
        for i in range(1, steps):
            t = i / steps
            frames.append(_morph.render(meshes, t, a, b, (1 - t) * bg0 + t * bg1))
        return frames + [self.images[-1]]

    def fold_over(self, steps=8, *, direct=False):
        """Fraction of triangles folded over in each in-between frame of the morph.

        Over the triangles inside the contours of both sides of each pair
        (the forward mesh at t, the backward one at 1 - t).

        Parameters
        ----------
        steps : int
            Frames per pair.
        direct : bool
            Measure the direct two-image morph (:meth:`direct_meshes`) instead.

        Returns
        -------
        ndarray of float64
            ``((N - 1) * (steps - 1),)`` values, or ``(steps - 1,)`` with ``direct``.
        """
        steps = check_int(steps, "steps", low=2)
        if direct:
            pairs = [self.direct_meshes()]
        else:
            pairs = [self.meshes(k) for k in range(len(self) - 1)]
        return np.array([_folded(pair, i / steps) for pair in pairs for i in range(1, steps)])

    # ---------------------------------------------------------------- figures

    def before_after_figure(self, *, columns=8, cell=160, contours=True):
        """One row per stage, as the paper's figures 5-7; see ``_pictures.before_after_figure``."""
        return _pictures.before_after_figure(self, columns=columns, cell=cell, contours=contours)


def _two_sided_half(shape, contour, partners, mask):
    """One side of a pair morph: the mesh on ``mask``'s shape towards the partners."""
    field = _appearance.membrane_field(shape, contour, partners)
    return _morph.pair_mesh(contour, partners, mask, field)


def _folded(pair, t):
    """Share of the inside triangles of both sides of a pair turned over at time t."""
    forward, backward = pair
    counts = [len(forward.core_triangles), len(backward.core_triangles)]
    if sum(counts) == 0:
        return 0.0
    folded = counts[0] * _morph.fold_over_fraction(forward, t)
    folded += counts[1] * _morph.fold_over_fraction(backward, 1.0 - t)
    return float(folded / sum(counts))


def _match_chain(descs, bar=None):
    """Consecutive matches: forward and backward partners and distances."""
    n = len(descs)
    m = len(descs[0])
    forward = np.empty((n - 1, m, 2))
    backward = np.empty((n - 1, m, 2))
    distances = np.empty(n - 1)
    for k in range(n - 1):
        mt = match(descs[k], descs[k + 1])
        forward[k] = _partners(mt)
        backward[k] = _partners(mt, reverse=True)
        distances[k] = mt.distance
        if bar is not None:
            bar.step(stage="matching")
    return forward, backward, distances
