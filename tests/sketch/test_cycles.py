"""Cycle consistency of matches across sketches (paper section 3.3, eq. 1; section 3.5)."""

import numpy as np
import pytest

from sketchsoup_nb.sketch._cycles import (
    MAX_SKETCHES,
    all_confirmations,
    confirmations,
    improve,
    scores_from,
)


def _brute_force_scores(positions, target, eps):
    n = len(positions)
    out = {}
    for i in range(n):
        for j in range(n):
            if i == j:
                continue
            s = np.zeros(len(positions[i]), np.int64)
            for p, q in enumerate(target[i][j]):
                if q < 0:
                    continue
                t_ij = positions[j][q] - positions[i][p]
                for k in range(n):
                    r = target[i][k][p] if k not in (i, j) else -1
                    if r < 0 or target[k][j][r] < 0:
                        continue
                    t_ik = positions[k][r] - positions[i][p]
                    t_kj = positions[j][target[k][j][r]] - positions[k][r]
                    if np.linalg.norm(t_ij - (t_ik + t_kj)) < eps:
                        s[p] += 1
            out[(i, j)] = s
    return out


@pytest.mark.parametrize("seed", range(4))
def test_cycle_scores_match_brute_force(seed):
    rng = np.random.default_rng(seed)
    n, k = 5, 12
    base = rng.uniform(0, 50, size=(k, 2))
    positions = [base + rng.normal(0, 0.5, size=(k, 2)) for _ in range(n)]
    target = [[None] * n for _ in range(n)]
    for i in range(n):
        for j in range(n):
            if i != j:
                t = np.arange(k)
                flip = rng.random(k) < 0.3
                t[flip] = rng.integers(0, k, flip.sum())
                t[rng.random(k) < 0.1] = -1
                target[i][j] = t
    eps = 2.0
    masks = all_confirmations(positions, target, eps)
    scores = scores_from(masks, None, n)
    brute = _brute_force_scores(positions, target, eps)
    for (i, j), s in brute.items():
        np.testing.assert_array_equal(scores[i][j], s)
    new, replaced = improve(positions, target, masks, scores)
    assert replaced > 0
    # Improvement only ever raises the number of confirmed matches.
    masks2 = all_confirmations(positions, new, eps)
    scores2 = scores_from(masks2, None, n)
    assert sum(s.sum() for row in scores2 for s in row if s is not None) >= sum(
        s.sum() for row in scores for s in row if s is not None
    )


def _consistent(n, k=6, seed=0):
    """n sketches of the same k points, each moved by its own translation, all
    matched to one another: every cycle closes exactly."""
    rng = np.random.default_rng(seed)
    base = rng.uniform(0, 100, size=(k, 2))
    positions = [base + rng.uniform(-20, 20, size=2) for _ in range(n)]
    target = [[None if i == j else np.arange(k) for j in range(n)] for i in range(n)]
    return positions, target


def test_a_consistent_triple_confirms_every_match():
    positions, target = _consistent(3)
    masks = all_confirmations(positions, target, eps=1.0)
    scores = scores_from(masks)
    for i in range(3):
        for j in range(3):
            if i != j:
                k = 3 - i - j
                assert (masks[i][j] == np.uint64(1 << k)).all()
                np.testing.assert_array_equal(scores[i][j], np.ones(6, np.int64))


def test_an_inconsistent_match_is_not_confirmed():
    positions, target = _consistent(3)
    # Samples 2 and 5 of sketch 0 go to each other's partners in sketch 2, far
    # away; sample 4 of sketch 0 is unmatched in sketch 1, so nothing confirms
    # its match into sketch 2.
    target[0][2] = np.array([0, 1, 5, 3, 4, 2])
    target[0][1] = np.array([0, 1, 2, 3, -1, 5])
    scores = scores_from(all_confirmations(positions, target, eps=1.0))
    np.testing.assert_array_equal(scores[0][2], [1, 1, 0, 1, 0, 0])
    # The wrong matches also break the cycles of (1, 2) through sketch 0.
    np.testing.assert_array_equal(scores[1][2], [1, 1, 0, 1, 1, 0])


def test_a_cycle_closes_within_eps():
    """Going 0 -> 1 -> 2 lands on another sample than 0 -> 2 does, 0.6 px
    from it: a confirmation at eps = 1 px, none at eps = 0.5 px."""
    positions, target = _consistent(3)
    positions[2][1] = positions[2][0] + (0.6, 0.0)
    target[1][2] = np.array([1, 1, 2, 3, 4, 5])
    assert confirmations(positions, target, 0, 2, eps=1.0)[0] == np.uint64(1 << 1)
    assert confirmations(positions, target, 0, 2, eps=0.5)[0] == 0


def test_user_matches_score_n_minus_2_and_are_never_replaced():
    n = 4
    positions, target = _consistent(n)
    target[0][3] = np.array([1, 0, 2, 3, 4, 5])  # two wrong matches
    fixed = [[None] * n for _ in range(n)]
    fixed[0][3] = np.array([0])  # a user insists on the first
    masks = all_confirmations(positions, target, eps=1.0)
    scores = scores_from(masks, fixed, n)
    assert scores[0][3][0] == n - 2 and scores[0][3][1] == 0
    new, replaced = improve(positions, target, masks, scores, fixed)
    assert replaced == 1
    np.testing.assert_array_equal(new[0][3], [1, 1, 2, 3, 4, 5])


def test_improvement_repairs_a_wrong_match_through_a_third_sketch():
    """With four sketches, the match 0 -> 3 of sample 2 points at sample 5; the
    alternative through sketch 1 (or 2) is confirmed by the remaining sketch,
    so it wins and every cycle closes again."""
    n = 4
    positions, target = _consistent(n)
    target[0][3] = np.array([0, 1, 5, 3, 4, 5])
    masks = all_confirmations(positions, target, eps=1.0)
    scores = scores_from(masks)
    assert scores[0][3][2] == 0
    new, replaced = improve(positions, target, masks, scores)
    assert replaced == 1
    np.testing.assert_array_equal(new[0][3], np.arange(6))
    rescored = scores_from(all_confirmations(positions, new, eps=1.0))
    assert all((s == n - 2).all() for row in rescored for s in row if s is not None)
    # The input is not modified.
    assert target[0][3][2] == 5


def test_an_unmatched_sample_takes_a_confirmed_alternative():
    n = 4
    positions, target = _consistent(n)
    target[0][3] = np.array([0, -1, 2, 3, 4, 5])
    masks = all_confirmations(positions, target, eps=1.0)
    new, replaced = improve(positions, target, masks, scores_from(masks))
    assert replaced == 1 and new[0][3][1] == 1


def test_masks_have_room_for_max_sketches():
    assert MAX_SKETCHES == 64 == np.dtype(np.uint64).itemsize * 8
