"""``knn_graph`` and ``triplet_energies`` against brute force on small sets."""

import itertools

import networkx as nx
import numpy as np
import pytest

from sketchsoup_nb.collection import knn_graph, smoothness_energy, triplet_energies
from sketchsoup_nb.collection._graph import lookup_energies, prefilter
from sketchsoup_nb.datasets import synthetic_silhouettes
from sketchsoup_nb.errors import InputError
from sketchsoup_nb.shape import (
    Match,
    contour,
    descriptor,
    foreground_mask,
    full_correspondence,
    match,
)


@pytest.fixture(scope="module")
def descs():
    data = synthetic_silhouettes(18, "leaf", seed=7, size=96, dims=2)
    out = []
    for image in data.images:
        mask = foreground_mask(image)
        out.append(descriptor(contour(mask, 40), mask))
    return out


@pytest.fixture(scope="module")
def exact(descs):
    """Every pair's exact distance, matched as (lower index, higher index)."""
    n = len(descs)
    d = np.full((n, n), np.inf)
    for i, j in itertools.combinations(range(n), 2):
        d[i, j] = d[j, i] = match(descs[i], descs[j]).distance
    return d


def _brute_knn(d, k):
    """Each node's k nearest (ties by index), joined both ways."""
    edges = set()
    for i in range(len(d)):
        others = sorted((d[i, j], j) for j in range(len(d)) if j != i)
        edges |= {(min(i, j), max(i, j)) for _, j in others[:k]}
    return edges


@pytest.mark.parametrize("k", [1, 3, 5])
def test_without_prefiltering_the_graph_is_the_exhaustive_knn(descs, exact, k):
    n = len(descs)
    g = knn_graph(descs, k=k, candidates=n - 1, n_jobs=1)
    assert list(g.nodes) == list(range(n))
    assert {(min(u, v), max(u, v)) for u, v in g.edges} == _brute_knn(exact, k)
    for u, v, dist in g.edges.data("distance"):
        assert dist == exact[u, v]
    assert g.graph == {"k": k, "candidates": n - 1, "pairs": n * (n - 1) // 2}


def test_prefiltered_graph_keeps_most_true_neighbours_with_exact_distances(descs, exact):
    n, k = len(descs), 3
    pairs = {tuple(p) for p in prefilter(descs, 6).tolist()}
    g = knn_graph(descs, k=k, candidates=6, n_jobs=2)
    assert g.graph["pairs"] == len(pairs) < n * (n - 1) // 2
    for u, v, dist in g.edges.data("distance"):
        assert (min(u, v), max(u, v)) in pairs and dist == exact[u, v]
    # Each node's k nearest among its candidates are its edges; most are the true nearest.
    true = _brute_knn(exact, k)
    found = {(min(u, v), max(u, v)) for u, v in g.edges}
    assert len(true & found) / len(true) >= 0.85


def test_order_cache_and_batches(descs, exact):
    n = len(descs)
    order = np.arange(n)[::-1]
    seen = []
    cached = {(1, 0): 123.0}
    g = knn_graph(
        descs,
        k=2,
        candidates=n - 1,
        nodes=[f"s{i}" for i in range(n)],
        order=order,
        cached=cached,
        on_batch=seen.extend,
        n_jobs=1,
    )
    # Every pair but the cached one is matched once, the later index first.
    assert sorted((i, j) for i, j, _, _ in seen) == sorted(
        (j, i) for i, j in itertools.combinations(range(n), 2) if (i, j) != (0, 1)
    )
    for i, j, dist, corr in seen:
        m = match(descs[i], descs[j])
        assert dist == m.distance and corr.dtype == np.uint16
        np.testing.assert_array_equal(corr, m.pairs)
    assert not g.has_edge("s0", "s1")
    u, v = next(iter(g.edges))
    a, b = int(u[1:]), int(v[1:])
    assert g.edges[u, v]["distance"] == match(descs[max(a, b)], descs[min(a, b)]).distance


def test_bad_k_and_nodes(descs):
    with pytest.raises(InputError, match="smaller than the number"):
        knn_graph(descs[:4], k=4)
    with pytest.raises(InputError, match="candidates"):
        knn_graph(descs, k=5, candidates=3)
    with pytest.raises(InputError, match="nodes has 2 entries"):
        knn_graph(descs[:4], k=1, nodes=["a", "b"])


def _ring(n, radius=10.0, wobble=0.0, phase=0.0):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    r = radius * (1 + wobble * np.cos(3 * t + phase))
    return np.column_stack([r * np.cos(t), r * np.sin(t)])


def test_triplet_energies_equal_smoothness_energy_of_each_triplet():
    m = 24
    g = nx.Graph([(0, 1), (1, 2), (1, 3), (2, 3), (3, 4)])
    contours = {v: _ring(m, 10 + v, 0.1 * v, v) for v in g}
    rng = np.random.default_rng(0)
    correspondences = {}
    for b, n in itertools.permutations(g, 2):
        if g.has_edge(b, n):
            # A monotone partial matching along b: every other point, shifted on n.
            keep = np.sort(rng.choice(m, m // 2, replace=False))
            correspondences[b, n] = np.column_stack([keep, (keep + b + n) % m])
    key = {0: 4, 1: 3, 2: 2, 3: 1, 4: 0}.__getitem__
    batches = []
    out = triplet_energies(
        g, contours, correspondences, lam=3.0, key=key, on_batch=batches.extend, n_jobs=1
    )
    assert set(out) == {1, 2, 3}
    assert sorted(r[0] for r in batches) == [1, 2, 3]
    for b, nbrs, energies in batches:
        assert nbrs == out[b][0] and energies is out[b][1]

    def partner(b, n):
        """Brute force: the arc-length rule of shape.full_correspondence on a Match."""
        pairs = correspondences[b, n]
        everything = np.arange(m)
        unmatched = (np.setdiff1d(everything, pairs[:, 0]), np.setdiff1d(everything, pairs[:, 1]))
        return full_correspondence(
            Match(0.0, pairs, unmatched, False, 0, contours[b], contours[n])
        )

    for b, (nbrs, energies) in out.items():
        assert list(nbrs) == sorted(g[b], key=key)
        for (i, j), e in zip(itertools.combinations(range(len(nbrs)), 2), energies, strict=True):
            want = smoothness_energy(
                partner(b, nbrs[i]), contours[b], partner(b, nbrs[j]), lam=3.0
            )
            assert e == pytest.approx(want, rel=1e-9)
    # The line graph's callback reads the same numbers back, whichever end comes first.
    nodes = list(g)
    pos = {v: i for i, v in enumerate(nodes)}
    triplets = [
        (pos[a], pos[b], pos[c]) for b in out for a, c in itertools.combinations(out[b][0], 2)
    ]
    want = [e for b in out for e in out[b][1]]
    np.testing.assert_array_equal(lookup_energies(g, out, triplets), want)
    swapped = [(c, b, a) for a, b, c in triplets]
    np.testing.assert_array_equal(lookup_energies(g, out, swapped), want)
    assert lookup_energies(g, out, np.empty((0, 3), int)).shape == (0,)


def test_triplet_energies_only_for_the_nodes_asked():
    g = nx.path_graph(4)
    ring = _ring(12)
    same = np.column_stack([np.arange(12), np.arange(12)])
    corr = {(b, n): same for b in g for n in g[b]}
    out = triplet_energies(g, {v: ring for v in g}, corr, nodes=[2], n_jobs=1)
    assert list(out) == [2] and out[2][0] == (1, 3)
