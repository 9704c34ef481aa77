"""Cycle consistency of matches across many sketches (SketchSoup section 3.3).

Matches are stored per ordered pair (i, j) as ``target[i][j]``: for every
sample p of sketch i, the index of its match in sketch j, or -1. A match
p -> q is *confirmed* by a third sketch k when going p -> r in k and then
r -> q' in j lands within ``eps`` of q (eq. 1, since T_ik + T_kj = q' - p).

Confirmations are stored as one bit per third sketch in a ``uint64`` per
match: memory is N^2 x points x 8 bytes, never N^3 x points, and a score is
a population count. This caps a registration at 64 sketches.

References
----------
.. [1] R. Arora, I. Darolia, V. P. Namboodiri, K. Singh, A. Bousseau,
   "SketchSoup: Exploratory Ideation using Design Sketches", Computer
   Graphics Forum 36(8), 2017, sections 3.3 and 3.5, eq. (1).
.. [2] T. Zhou, Y. J. Lee, S. X. Yu, A. A. Efros, "FlowWeb: Joint Image Set
   Alignment by Weaving Consistent, Pixel-wise Correspondences", CVPR 2015
   ([ZJLYE15] in [1]).
"""

import numpy as np

#: One confirmation bit per third sketch in a uint64.
MAX_SKETCHES = 64


def _bit(k):
    return np.uint64(1) << np.uint64(k)


def confirmations(positions, target, i, j, eps):
    """Bit mask, per sample p of i, of the sketches k that confirm p -> target[i][j][p].

    Parameters
    ----------
    positions : list of (K_n, 2) arrays
        Sample positions of every sketch.
    target : list of lists of int arrays
        ``target[a][b]`` as described in the module docstring.
    i, j : int
    eps : float
        Tolerance in pixels (paper: 0.02 max(h, w)).

    Returns
    -------
    uint64 (K_i,)
        Bit k is set when sketch k confirms the match (0 for unmatched
        samples).

    References
    ----------
    .. [1] Arora et al., SketchSoup, 2017, section 3.3, eq. (1).

    Examples
    --------
    One sample per sketch, all matched to one another: going 0 -> 1 -> 2
    lands where 0 -> 2 does, so sketch 1 confirms the match (bit 1).

    >>> import numpy as np
    >>> positions = [np.array([[0.0, 0.0]]), np.array([[1.0, 0.0]]), np.array([[3.0, 0.0]])]
    >>> same = np.array([0])
    >>> target = [[None if a == b else same for b in range(3)] for a in range(3)]
    >>> confirmations(positions, target, 0, 2, eps=0.5).tolist()
    [2]
    """
    n = len(positions)
    q = target[i][j]
    mask = np.zeros(len(q), np.uint64)
    has = q >= 0
    for k in range(n):
        if k in (i, j):
            continue
        r = target[i][k]
        ok = has & (r >= 0)
        q2 = np.full(len(q), -1, np.int64)
        q2[ok] = target[k][j][r[ok]]
        ok &= q2 >= 0
        if not ok.any():
            continue
        d = positions[j][q[ok]] - positions[j][q2[ok]]
        close = np.zeros(len(q), bool)
        close[ok] = (d[:, 0] ** 2 + d[:, 1] ** 2) < eps * eps
        mask[close] |= _bit(k)
    return mask


def all_confirmations(positions, target, eps):
    """``masks[i][j]`` of :func:`confirmations` for every ordered pair (None on the diagonal).

    References
    ----------
    .. [1] Arora et al., SketchSoup, 2017, section 3.3, eq. (1).
    """
    n = len(positions)
    return [
        [None if i == j else confirmations(positions, target, i, j, eps) for j in range(n)]
        for i in range(n)
    ]


def scores_from(masks, fixed=None, n=None):
    """Cycle-consistency scores (eq. 1) from confirmation masks.

    Fixed (user) matches score ``N - 2``, the highest possible (section 3.5).

    Parameters
    ----------
    masks : list of lists of uint64 arrays
        From :func:`all_confirmations`.
    fixed : list of lists of int arrays or None, optional
        ``fixed[i][j]``: the rows of i whose matches into j are fixed.
    n : int, optional
        Number of sketches (default ``len(masks)``).

    Returns
    -------
    list of lists of int64 arrays
        ``scores[i][j][p]``: how many sketches confirm p's match (eq. 1).

    References
    ----------
    .. [1] Arora et al., SketchSoup, 2017, sections 3.3 and 3.5, eq. (1).

    Examples
    --------
    Four sketches of two samples each; sketch 2 confirms sample 0's match
    from sketch 0 into 1, and sample 1's match is a user's:

    >>> import numpy as np
    >>> masks = [[None if i == j else np.zeros(2, np.uint64) for j in range(4)] for i in range(4)]
    >>> masks[0][1][0] = 1 << 2
    >>> fixed = [[None] * 4 for _ in range(4)]
    >>> fixed[0][1] = np.array([1])
    >>> scores_from(masks, fixed)[0][1].tolist()
    [1, 2]
    """
    n = n or len(masks)
    out = [[None] * n for _ in range(n)]
    for i in range(n):
        for j in range(n):
            if i == j:
                continue
            s = np.bitwise_count(masks[i][j]).astype(np.int64)
            if fixed is not None and fixed[i][j] is not None:
                s[fixed[i][j]] = n - 2
            out[i][j] = s
    return out


def improve(positions, target, masks, scores, fixed=None):
    """Replace matches by transitive alternatives that score higher (section 3.3).

    For a match p -> q in (i, j) and a third sketch k, the alternative is
    q' = target[k][j][target[i][k][p]]; its score is the number of sketches
    l not in {i, j, k} that confirm both p -> r in (i, k) and r -> q' in
    (k, j). The best alternative replaces the match when it scores higher.
    Fixed matches are never replaced.

    Returns
    -------
    new_target : like ``target``
    n_replaced : int

    References
    ----------
    .. [1] Arora et al., SketchSoup, 2017, section 3.3 ("Cycle-consistency
       improvement"), after FlowWeb [ZJLYE15].
    """
    n = len(positions)
    new = [[None if t is None else t.copy() for t in row] for row in target]
    replaced = 0
    for i in range(n):
        for j in range(n):
            if i == j:
                continue
            kp = len(positions[i])
            best_score = scores[i][j].copy()
            best_q = target[i][j].copy()
            # An unmatched point has no score to beat: any confirmed
            # alternative (score >= 1) may fill it.
            best_score[target[i][j] < 0] = 0
            for k in range(n):
                if k in (i, j):
                    continue
                r = target[i][k]
                ok = r >= 0
                q2 = np.full(kp, -1, np.int64)
                q2[ok] = target[k][j][r[ok]]
                ok &= q2 >= 0
                if not ok.any():
                    continue
                both = np.zeros(kp, np.uint64)
                both[ok] = masks[i][k][ok] & masks[k][j][r[ok]]
                both &= ~(_bit(i) | _bit(j) | _bit(k))
                alt = np.bitwise_count(both).astype(np.int64)
                better = ok & (alt > best_score)
                best_score[better] = alt[better]
                best_q[better] = q2[better]
            change = best_q != target[i][j]
            if fixed is not None and fixed[i][j] is not None:
                change[fixed[i][j]] = False
            new[i][j][change] = best_q[change]
            replaced += int(change.sum())
    return new, replaced
