"""Match-warp registration of a set of sketches (SketchSoup section 3).

The algorithm and its state are in :mod:`._engine`; this is its entry point.
"""

from .. import io
from ._engine import Engine, RegistrationParams
from ._space import SketchSpace


def register(sketches, correspondences=None, *, progress=None, **params):
    """Register sketches to each other with cycle-consistent match-warp.

    Pre-process every sketch (3.1), match the samples of every ordered pair
    (3.2), then iterate cycle-consistency scores and transitive improvement
    (3.3, eq. 1), a shape-preserving mesh warp per pair (3.4, eqs. 2-4) and
    re-matching; last, refine every warp on the ink. User correspondences are
    made transitive, kept fixed and scored N - 2 (3.5).

    Parameters
    ----------
    sketches : folder, list of files, or list of arrays
        3 to 20 sketches of one concept (2 work, without cycle consistency),
        dark ink on white; see :func:`sketchsoup_nb.load_sketches`.
    correspondences : dict or path, optional
        User correspondences ``{(i, j): [(x_i, y_i, x_j, y_j), ...]}`` in
        canvas pixels (typically 3 to 5 between a representative sketch and
        each other one), or the JSON file the picker writes.
    progress : callable, tqdm or True, optional
        Reports every stage.
    **params
        Any field of :class:`RegistrationParams`, which documents them, with
        its default: ``cell=10.0, eps=0.02, w_c=5.0, w_s=6.0, iterations=3,
        appearance_weight=0.1, outlier_cost=0.6, distance_weight=0.5,
        max_match_distance=0.1, rgf_sigma_space=4.0, rgf_sigma_color=0.05,
        rgf_iterations=4, prealign=True, refine=10, refine_sigmas=(16.0, 8.0,
        4.0, 2.0), image_weight=3000.0, refine_from_identity=True,
        refine_relax=30.0, refine_damping=0.005, flow_start='none',
        refine_from_chain=0, refine_matches=True``. On
        views of one object 15 to 45 degrees apart, ``refine_matches=False,
        refine_from_chain=1`` halves the error of far pairs (issue 18).

    Returns
    -------
    SketchSpace
        Its :attr:`~SketchSpace.params` are the :class:`RegistrationParams`
        used.

    Raises
    ------
    InputError
        Fewer than 2 sketches, a blank sketch, an unknown keyword or a bad
        parameter value, or bad correspondences (unknown sketch, outside the
        image, NaN, contradictory).
    RegistrationError
        A sketch has too few samples to mesh.

    References
    ----------
    .. [1] R. Arora, I. Darolia, V. P. Namboodiri, K. Singh, A. Bousseau,
       "SketchSoup: Exploratory Ideation using Design Sketches", Computer
       Graphics Forum 36(8), 2017, section 3, eqs. (1)-(4).
    """
    params = RegistrationParams.from_keywords(params)
    sk = sketches if isinstance(sketches, io.Sketches) else io.load_sketches(sketches)
    engine = Engine(sk.shape, params)
    engine.register(sk, correspondences, progress=progress)
    return engine.to_space(SketchSpace)
