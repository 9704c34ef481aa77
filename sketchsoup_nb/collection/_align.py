"""Global similarity alignment of a sequence (smooth-sequences paper, section 5.2, eq. 9).

Each of the N - 2 overlapping triplets (k - 1, k, k + 1) of a sequence
contributes M point trajectories: the M contour points of the middle shape k
and their partners on its two neighbours (the arc-length rule of section
4.2). One similarity ``p -> r_k p + t_k`` per image (complex
``r_k = a_k + i b_k``, eq. 6) is found for the whole sequence at once by
minimising

    sum_t sum_i  E(p~_i^t) + gamma sum_{k=1..3} |p~_{i,k}^t - p0_{i,k}^t|^2     (eq. 9)

with E = E_disp + lam E_smooth (eqs. 3-5). Every residual is linear in the
4 N unknowns (a_k, b_k, t_k), so the minimum is one sparse linear
least-squares solve.

The pullback term needs an "initial configuration" p0. The paper takes it
from the triplets' own optimal alignments (eq. 7), which are mutually
inconsistent; here they are made consistent by chaining the pairwise
similarity fits (``sketchsoup_nb.shape.fit_similarity``) of consecutive
images from the first one, and the result is moved by one global similarity
so that the images keep, on average, their size, orientation and place (so
the gauge stays near the input's). The pullback then only stops the solve
from collapsing or drifting, as the paper intends: a sequence of one shape
under similarity transforms starts, and ends, with zero energy.
"""

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import spsolve

from .._validate import check_finite, check_number
from ..errors import InputError
from ..shape import apply_similarity, compose_similarities, fit_similarity, similarity_matrix
from ._smoothness import LAMBDA

__all__ = ["GAMMA", "align_similarities", "chained_similarities"]

#: The paper's pullback weight ("gamma = 1 ... empirically determined").
GAMMA = 1.0


def _complex(p):
    return p[..., 0] + 1j * p[..., 1]


def chained_similarities(contours, backward):
    """Consistent initial poses: pairwise similarity fits chained along the sequence.

    Image k + 1 is mapped into the frame of image k by the fit of its contour
    onto its partners on k; the chain starts at the identity for image 0 and
    the whole chain is then turned and scaled so that the poses' mean rotation
    is 0 and their geometric mean scale 1, and shifted so that the centroid
    of all contours stays where it was (a least-squares gauge would shrink
    the sequence when shapes face different ways).

    Parameters
    ----------
    contours : ndarray, (N, M, 2)
    backward : ndarray, (N - 1, M, 2)
        ``backward[k][i]``: the partner on image k of point i of image k + 1.

    Returns
    -------
    ndarray of float64, (N, 2, 3)
    """
    n = len(contours)
    poses = [np.hstack([np.eye(2), np.zeros((2, 1))])]
    for k in range(n - 1):
        step = fit_similarity(contours[k + 1], backward[k])
        poses.append(compose_similarities(poses[k], step))
    # The gauge: undo the chain's mean rotation and (geometric) mean scale, then
    # put the centroid of all contours back where it was.
    r = np.array([complex(p[0, 0], p[1, 0]) for p in poses])
    turn = np.sum(r / np.maximum(np.abs(r), 1e-300))
    unit = turn / abs(turn) if abs(turn) > 0 else 1.0
    factor = np.exp(-np.mean(np.log(np.maximum(np.abs(r), 1e-300)))) / unit
    rotate = similarity_matrix(complex(factor), 0j)
    poses = [compose_similarities(rotate, p) for p in poses]
    moved = np.concatenate([apply_similarity(p, c) for p, c in zip(poses, contours, strict=True)])
    shift = np.concatenate(list(contours)).mean(0) - moved.mean(0)
    gauge = similarity_matrix(1.0 + 0j, complex(*shift))
    return np.stack([compose_similarities(gauge, p) for p in poses])


def _triplets(contours, forward, backward):
    """Trajectories (T, M, 3) complex of the N - 2 triplets and their shape indices (T, 3)."""
    n = len(contours)
    mid = np.arange(1, n - 1)
    pts = np.stack(
        [_complex(backward[mid - 1]), _complex(contours[mid]), _complex(forward[mid])], -1
    )
    shapes = np.stack([mid - 1, mid, mid + 1], -1)
    return pts, shapes


def align_similarities(contours, forward, backward, *, lam=LAMBDA, gamma=GAMMA, initial=None):
    """One similarity per image, from all overlapping triplets at once (eq. 9).

    Parameters
    ----------
    contours : array-like, (N, M, 2)
        The contour of every image of the sequence, in one pixel frame.
    forward : array-like, (N - 1, M, 2)
        ``forward[k][i]``: the partner on image k + 1 of point i of image k.
    backward : array-like, (N - 1, M, 2)
        ``backward[k][i]``: the partner on image k of point i of image k + 1.
    lam : float
        Weight of the second-order term E_smooth (eq. 3; paper: 4).
    gamma : float
        Weight of the pullback term (eq. 9; paper: 1).
    initial : array-like, (N, 2, 3), optional
        The configuration the pullback term holds the images near; by
        default :func:`chained_similarities`.

    Returns
    -------
    ndarray of float64, (N, 2, 3)
        ``transforms[k]`` maps image k's pixels into the aligned frame.

    Raises
    ------
    InputError
        Fewer than 2 images, inconsistent shapes or non-finite points.

    References
    ----------
    .. [1] Smooth image sequences paper, section 5.2, eqs. (8)-(9), with the
       energy of eqs. (3)-(6).

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0, 2 * np.pi, 30, endpoint=False)
    >>> ring = np.column_stack([30 * np.cos(t), 10 * np.sin(t)])
    >>> shapes = np.stack([ring + [40 * k, 0] for k in range(4)])
    >>> out = align_similarities(shapes, shapes[1:], shapes[:-1])
    >>> moved = [apply_similarity(m, c) for m, c in zip(out, shapes)]
    >>> bool(np.allclose(moved[0], moved[3]))
    True
    """
    lam = check_number(lam, "lam", low=0.0)
    gamma = check_number(gamma, "gamma", low=0.0)
    if gamma == 0:
        raise InputError(
            "gamma must be > 0: without the pullback term (eq. 9) the optimum shrinks every "
            "shape to a point"
        )
    c = check_finite(np.asarray(contours, np.float64), "contours")
    f = check_finite(np.asarray(forward, np.float64), "forward")
    b = check_finite(np.asarray(backward, np.float64), "backward")
    if c.ndim != 3 or c.shape[-1] != 2 or len(c) < 2:
        raise InputError(f"contours must be (N, M, 2) with N >= 2, got shape {c.shape}")
    n, m = c.shape[:2]
    if f.shape != (n - 1, m, 2) or b.shape != (n - 1, m, 2):
        raise InputError(
            f"forward and backward must be ({n - 1}, {m}, 2) for {n} contours of {m} points, "
            f"got {f.shape} and {b.shape}"
        )
    init = chained_similarities(c, b) if initial is None else np.asarray(initial, np.float64)
    if init.shape != (n, 2, 3):
        raise InputError(f"initial must be ({n}, 2, 3), got {init.shape}")
    if n == 2:
        return init
    # Work in a centred, unit-RMS frame so that a, b and t have similar scales.
    centre = c.reshape(-1, 2).mean(0)
    scale = float(np.sqrt(((c - centre) ** 2).sum(-1).mean())) or 1.0
    pts, shapes = _triplets((c - centre) / scale, (f - centre) / scale, (b - centre) / scale)
    t_count = len(pts)
    targets = np.empty_like(pts)
    for j in range(3):
        raw = np.stack([pts[:, :, j].real, pts[:, :, j].imag], -1) * scale + centre
        moved = (
            np.einsum("tab,tmb->tma", init[shapes[:, j], :, :2], raw)
            + init[shapes[:, j], None, :, 2]
        )
        targets[:, :, j] = _complex((moved - centre) / scale)
    sl, sg = np.sqrt(lam), np.sqrt(gamma)
    # Each term: coefficients on the triplet's three shapes, and whether it pulls back.
    terms = [((1, -1, 0), None), ((0, 1, -1), None), ((sl, -2 * sl, sl), None)]
    terms += [(tuple(sg if j == k else 0 for j in range(3)), k) for k in range(3)]
    rows, cols, vals, rhs = [], [], [], []
    base = 0
    for coefs, pulled in terms:
        row = base + np.arange(t_count * m).reshape(t_count, m)
        for j, coef in enumerate(coefs):
            if coef == 0:
                continue
            z = pts[:, :, j]
            k = np.broadcast_to(shapes[:, j, None], z.shape)
            x, y = z.real, z.imag
            one = np.ones_like(x)
            # real part: a x - b y + tx; imaginary part: b x + a y + ty (eq. 6).
            for part, entries in (
                (0, ((0, x), (1, -y), (2, one))),
                (1, ((0, y), (1, x), (3, one))),
            ):
                for var, v in entries:
                    rows.append((2 * row + part).ravel())
                    cols.append((4 * k + var).ravel())
                    vals.append((coef * v).ravel())
        goal = np.zeros((t_count, m), complex)
        if pulled is not None:
            goal = sg * targets[:, :, pulled]
        rhs.append(np.stack([goal.real, goal.imag], -1).ravel())
        base += t_count * m
    a = sp.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
        shape=(2 * base, 4 * n),
    )
    rhs = np.concatenate(rhs)
    normal = (a.T @ a).tocsc()
    # Images outside every triplet cannot occur (N >= 3 puts each in one), so
    # the normal matrix is positive definite whenever gamma > 0.
    sol = spsolve(normal + 1e-12 * sp.identity(4 * n, format="csc"), a.T @ rhs)
    out = np.empty((n, 2, 3))
    for k in range(n):
        ak, bk, tx, ty = sol[4 * k : 4 * k + 4]
        r, t = complex(ak, bk), complex(tx, ty) * scale
        zc = complex(*centre)
        # Undo the normalisation: p -> scale * (r (p - c) / scale + t') + c.
        out[k] = similarity_matrix(r, t - r * zc + zc)
    return out
