"""Similarity transforms of the plane: build, apply, compose, fit.

A similarity ``p -> r p + t`` with complex ``r = a + i b`` and ``t`` (eq. 6
of the smooth-sequences paper) is kept as the 2 x 3 real matrix
``[[a, -b, tx], [b, a, ty]]``, the layout ``cv2.warpAffine`` takes.
"""

import numpy as np

__all__ = ["apply_similarity", "compose_similarities", "fit_similarity", "similarity_matrix"]


def _complex(p):
    return p[..., 0] + 1j * p[..., 1]


def similarity_matrix(r, t):
    """The 2 x 3 real matrix of ``p -> r p + t`` (complex r, t).

    Examples
    --------
    >>> similarity_matrix(2j, 1 + 0j).tolist()
    [[0.0, -2.0, 1.0], [2.0, 0.0, 0.0]]
    """
    return np.array([[r.real, -r.imag, t.real], [r.imag, r.real, t.imag]])


def apply_similarity(matrix, points):
    """Apply a 2 x 3 affine (here similarity) matrix to (..., 2) points.

    Examples
    --------
    >>> apply_similarity(similarity_matrix(2j, 1 + 0j), [[1.0, 0.0]]).tolist()
    [[1.0, 2.0]]
    """
    p = np.asarray(points, dtype=np.float64)
    return p @ matrix[:, :2].T + matrix[:, 2]


def compose_similarities(outer, inner):
    """The 2 x 3 matrix of ``outer(inner(p))``.

    Examples
    --------
    >>> turn, shift = similarity_matrix(1j, 0j), similarity_matrix(1 + 0j, 1 + 0j)
    >>> compose_similarities(turn, shift).tolist()
    [[0.0, -1.0, 0.0], [1.0, 0.0, 1.0]]
    """
    return np.hstack(
        [outer[:, :2] @ inner[:, :2], (outer[:, :2] @ inner[:, 2] + outer[:, 2])[:, None]]
    )


def fit_similarity(source, target):
    """The similarity ``p -> r p + t`` that best maps ``source`` onto ``target``.

    Parameters
    ----------
    source, target : array-like, (K, 2)
        Corresponding points, K >= 2.

    Returns
    -------
    ndarray of float64, (2, 3)
        ``[[a, -b, tx], [b, a, ty]]`` minimising sum |R p + t - q|^2 (the
        E_disp term of eq. 4 for one pair, closed form in complex numbers).
        Coincident source points give the pure translation between the
        centroids.

    References
    ----------
    .. [1] Smooth image sequences paper, section 5.2, eqs. (4) and (6).

    Examples
    --------
    >>> import numpy as np
    >>> square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    >>> m = fit_similarity(square, apply_similarity(similarity_matrix(2j, 3 + 4j), square))
    >>> np.round(m, 12).tolist()
    [[0.0, -2.0, 3.0], [2.0, 0.0, 4.0]]
    """
    zs, zt = _complex(np.asarray(source, np.float64)), _complex(np.asarray(target, np.float64))
    cs, ct = zs.mean(), zt.mean()
    qs, qt = zs - cs, zt - ct
    denom = float((np.abs(qs) ** 2).sum())
    r = complex((qs.conj() * qt).sum() / denom) if denom > 0 else 1.0 + 0j
    return similarity_matrix(r, ct - r * cs)
