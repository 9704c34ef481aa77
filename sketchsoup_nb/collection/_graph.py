"""The shape-similarity graph G: prefilter, exact IDSC on candidates, batched tasks.

Section 5.1 of the smooth-sequences paper keeps the 10 nearest neighbours of
every image by IDSC distance. All pairs would be quadratic, so a global
descriptor of each shape (cheap, computed with its IDSC) and scikit-learn's
``NearestNeighbors`` pick candidates, and only those pairs are matched
exactly. The exact matches run as batches of pairs: in a joblib (loky)
process pool on one machine, or as the same function on a Dask cluster.
"""

import math

import numpy as np
from joblib import Parallel, delayed, effective_n_jobs

from ..errors import InputError
from ..shape import Descriptor, match

__all__ = [
    "global_descriptor",
    "candidate_pairs",
    "coarse_rerank",
    "match_batch",
    "run_batches",
]

#: The coarse re-ranking keeps every COARSE_STEP-th histogram of a contour.
COARSE_STEP = 3
#: Global-descriptor neighbours per kept candidate that the coarse pass ranks.
WIDE = 4

#: Harmonics of the centroid-distance profile kept in the global descriptor.
_HARMONICS = 12


def global_descriptor(desc):
    """A fixed-length summary of one shape for the nearest-neighbour prefilter.

    Three blocks, each scaled to unit norm so none dominates: the square root
    of the mean IDSC histogram (Euclidean distance between square roots
    approximates the chi-square cost the matching uses, Hellinger-style);
    the magnitudes of the Fourier series of the contour's centroid distance,
    divided by its mean (invariant to start point, rotation and scale); and
    the second moments of the contour (elongation).

    Parameters
    ----------
    desc : Descriptor

    Returns
    -------
    ndarray of float64, (n_bins + _HARMONICS + 2,)
    """
    mean_hist = np.sqrt(desc.histograms.mean(axis=0))
    xy = desc.contour - desc.contour.mean(axis=0)
    r = np.hypot(xy[:, 0], xy[:, 1])
    spectrum = np.abs(np.fft.rfft(r / r.mean()))[1 : _HARMONICS + 1] / len(r)
    ev = np.linalg.eigvalsh(np.cov(xy.T))
    moments = np.array([ev[0] / ev[1], np.sqrt(ev[0] / ev[1])])
    blocks = [mean_hist, spectrum, moments]
    return np.concatenate([b / max(np.linalg.norm(b), 1e-12) for b in blocks])


#: Relative weights of the three blocks of :func:`global_descriptor`.
BLOCK_WEIGHTS = (1.0, 1.0, 0.5)


def _weighted(globals_, n_bins):
    w = np.concatenate(
        [
            np.full(n_bins, BLOCK_WEIGHTS[0]),
            np.full(_HARMONICS, BLOCK_WEIGHTS[1]),
            np.full(2, BLOCK_WEIGHTS[2]),
        ]
    )
    return globals_ * w


def candidate_pairs(globals_, n_bins, candidates):
    """Each image's ``candidates`` nearest by global descriptor, as pairs i < j.

    Returns
    -------
    pairs : ndarray of int64, (P, 2)
        Unique pairs, sorted.
    neighbours : ndarray of int64, (n, candidates)
        Candidate indices of every image (nearest first).
    """
    from sklearn.neighbors import NearestNeighbors

    x = _weighted(np.asarray(globals_), n_bins)
    n = len(x)
    c = min(candidates, n - 1)
    nn = NearestNeighbors(n_neighbors=c + 1).fit(x)
    _, idx = nn.kneighbors(x)
    # Drop the image itself (duplicates may come first in either order).
    neighbours = np.array(
        [[j for j in row if j != i][:c] for i, row in enumerate(idx)], dtype=np.int64
    )
    return neighbour_pairs(neighbours), neighbours


def coarse_rerank(hists, wide, keep, occlusion, *, scale=1.0, n_jobs=-1):
    """Keep each image's ``keep`` nearest of its ``wide`` candidates by a coarse IDSC match.

    The coarse match is the same dynamic programming matching on every
    :data:`COARSE_STEP`-th histogram of each contour (34 of 100 points: about
    17 times cheaper than the exact match), so it ranks candidates much as
    the exact distance does, far better than the global descriptor alone.
    Recall of the true 10 nearest on the 1,584 UCI leaves (80 random
    images): 50 candidates by global descriptor 0.86; the 50 nearest by
    coarse match of 200 by global descriptor 0.93 (every 4th point: 0.88).

    Parameters
    ----------
    hists : ndarray, (n, M, B)
        Every image's IDSC histograms, or their counts with ``scale``.
    wide : ndarray of int, (n, W)
        Candidate indices per image (nearest by global descriptor first).
    keep : int
        Candidates kept per image, <= W.
    occlusion : float
        Matching cost of an unmatched point.
    scale : float
        Multiplies ``hists`` (1 / (M - 1) for counts), applied to the kept
        points only.
    n_jobs : int
        Threads (the kernel releases the GIL).

    Returns
    -------
    ndarray of int64, (n, keep)
        The kept candidates per image, nearest by coarse distance first.
    """
    from ..shape import _kernels

    n, w = wide.shape
    if keep >= w:
        return wide
    coarse = np.ascontiguousarray(hists[:, ::COARSE_STEP], dtype=np.float32) * np.float32(scale)
    rows = np.repeat(np.arange(n), w)
    lo, hi = np.minimum(rows, wide.ravel()), np.maximum(rows, wide.ravel())
    unique, inverse = np.unique(lo * n + hi, return_inverse=True)
    pairs = np.column_stack([unique // n, unique % n]).astype(np.int64)
    out = np.empty(len(pairs))
    chunks = np.array_split(np.arange(len(pairs)), max(1, effective_n_jobs(n_jobs) * 4))

    def run(idx):
        part = np.empty(len(idx))
        _kernels.batch_distances(coarse, coarse, pairs[idx], np.float32(occlusion), False, part)
        out[idx] = part

    Parallel(n_jobs=n_jobs, prefer="threads")(delayed(run)(c) for c in chunks if len(c))
    d = out[inverse.reshape(-1)].reshape(n, w)
    order = np.argsort(d, axis=1, kind="stable")[:, :keep]
    return np.take_along_axis(wide, order, axis=1)


def neighbour_pairs(neighbours):
    """The unique pairs i < j of every image i and its listed neighbours."""
    n, c = neighbours.shape
    rows = np.repeat(np.arange(n), c)
    pairs = np.column_stack(
        [np.minimum(rows, neighbours.ravel()), np.maximum(rows, neighbours.ravel())]
    )
    return np.unique(pairs, axis=0)


def _descriptor(shape, m, kind, n_dist, n_theta, log_base):
    return Descriptor(
        kind=kind,
        histograms=shape["counts"] / float(m - 1),
        reflected=shape["reflected"] / float(m - 1),
        contour=shape["contour"],
        tangents=np.zeros(m),
        mean_distance=shape["mean_distance"],
        n_dist=n_dist,
        n_theta=n_theta,
        log_base=log_base,
    )


def match_batch(shapes, pairs, settings):
    """Match a batch of pairs: one task of the local pool or of a Dask worker.

    Parameters
    ----------
    shapes : dict
        {local index: shape row} for every shape the batch touches (contour
        and uint8 histogram counts, as in the store); carrying only these
        keeps a task small at any collection size.
    pairs : ndarray of int, (P, 2)
        Local indices to match, a against b.
    settings : dict
        M, kind, n_dist, n_theta, log_base, occlusion.

    Returns
    -------
    list of (distance, pairs) per pair, the correspondence as (K, 2) uint16.
    """
    m = settings["M"]
    args = (settings["kind"], settings["n_dist"], settings["n_theta"], settings["log_base"])
    descs = {k: _descriptor(s, m, *args) for k, s in shapes.items()}
    out = []
    for a, b in pairs:
        r = match(descs[int(a)], descs[int(b)], occlusion=settings["occlusion"])
        out.append((r.distance, r.pairs.astype(np.uint16)))
    return out


def make_batches(pairs, size):
    """Cut pairs (sorted by first index, so a batch touches few shapes) into batches."""
    order = np.lexsort((pairs[:, 1], pairs[:, 0]))
    pairs = pairs[order]
    return [pairs[s : s + size] for s in range(0, len(pairs), size)]


def batch_size(total, workers, *, per_worker=8, low=16, high=2000):
    """About ``per_worker`` batches per worker, within [low, high] pairs each."""
    return int(min(high, max(low, math.ceil(total / (per_worker * max(1, workers))))))


def _client(scheduler):
    try:
        from dask.distributed import Client
    except ImportError:
        raise InputError(
            "scheduler= needs dask.distributed: pip install 'sketchsoup_nb[dask]'"
        ) from None
    if isinstance(scheduler, Client):
        return scheduler, False
    if isinstance(scheduler, str):
        return Client(scheduler, set_as_default=False), True
    raise InputError(
        f"scheduler must be a 'tcp://host:port' address or a dask.distributed.Client, "
        f"got {type(scheduler).__name__}"
    )


def run_batches(func, tasks, *, n_jobs=-1, scheduler=None):
    """Run ``func(*task)`` for every task; yield (task index, result) as each finishes.

    ``scheduler`` None: in this process (n_jobs=1) or a joblib loky pool.
    Otherwise a Dask address or Client: one Dask task per batch.
    """
    if not tasks:
        return
    if scheduler is not None:
        client, own = _client(scheduler)
        try:
            from dask.distributed import as_completed

            futures = [client.submit(func, *t, pure=False) for t in tasks]
            index = {f.key: i for i, f in enumerate(futures)}
            for f in as_completed(futures):
                yield index[f.key], f.result()
                f.release()
        finally:
            if own:
                client.close()
        return
    workers = effective_n_jobs(n_jobs)
    if workers == 1 or len(tasks) == 1:
        for i, t in enumerate(tasks):
            yield i, func(*t)
        return
    results = Parallel(n_jobs=workers, backend="loky", return_as="generator_unordered")(
        delayed(_indexed)(func, i, t) for i, t in enumerate(tasks)
    )
    yield from results


def _indexed(func, i, task):
    return i, func(*task)
