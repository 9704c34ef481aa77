"""Pictures of a collection, as RGB arrays (no plotting library needed).

The shape-similarity graph G with a path over it, and a sequence before and
after each stage (``Sequence.before_after_figure``); used by the CLI's demo
and the notebooks.
"""

import cv2
import networkx as nx
import numpy as np

from .. import io
from .._images import UINT8_MAX, to_uint8
from .._validate import check_int

__all__ = ["STAGES", "before_after_figure", "graph_picture", "local_smoothness"]

#: Blank border around the drawing, in pixels.
GRAPH_MARGIN = 30
#: Radius of a node disc, in pixels.
GRAPH_NODE_RADIUS = 7
#: Colours (RGB) of the graph's edges, of the path's edges, and of a node's rim.
GRAPH_EDGE, GRAPH_PATH, GRAPH_RIM = (190, 190, 190), (220, 30, 30), (60, 60, 60)
#: Line width of the path's edges, in pixels.
GRAPH_PATH_WIDTH = 3


def graph_picture(graph, values, path=(), *, size=720, seed=0):
    """A graph drawn with a spring layout, nodes coloured by a value, a path in red.

    Parameters
    ----------
    graph : networkx.Graph
        E.g. ``coll.graph``, the kNN graph G of section 4.
    values : dict
        A number in [0, 1] for every node, drawn with the viridis colour map
        (dark blue 0, yellow 1); e.g. ``data.values()`` of a generated
        collection, its hidden parameter.
    path : sequence of nodes
        Drawn over the edges in red (e.g. ``coll.smooth_path(a, b)``).
    size : int
        Side of the square picture in pixels.
    seed : int
        Seed of the spring layout (``networkx.spring_layout``, unweighted).

    Returns
    -------
    uint8 (size, size, 3)

    Examples
    --------
    >>> import networkx as nx
    >>> g = nx.path_graph(4)
    >>> graph_picture(g, {v: v / 3 for v in g}, [0, 1], size=120).shape
    (120, 120, 3)
    """
    pos = nx.spring_layout(graph, seed=seed, weight=None)
    xy = np.array([pos[v] for v in graph.nodes])
    lo, hi = xy.min(0), xy.max(0)
    scale = (size - 2 * GRAPH_MARGIN) / max(float((hi - lo).max()), 1e-9)
    px = {
        v: tuple(int(c) for c in (np.asarray(pos[v]) - lo) * scale + GRAPH_MARGIN)
        for v in graph.nodes
    }
    canvas = np.full((size, size, 3), UINT8_MAX, np.uint8)
    for u, v in graph.edges:
        cv2.line(canvas, px[u], px[v], GRAPH_EDGE, 1, cv2.LINE_AA)
    for u, v in zip(path, path[1:], strict=False):
        cv2.line(canvas, px[u], px[v], GRAPH_PATH, GRAPH_PATH_WIDTH, cv2.LINE_AA)
    # applyColorMap takes 8-bit levels and returns BGR.
    levels = to_uint8(np.array([[values[v] for v in graph.nodes]], np.float64))
    colours = cv2.applyColorMap(levels, cv2.COLORMAP_VIRIDIS)[0][:, ::-1]
    for v, c in zip(graph.nodes, colours, strict=True):
        cv2.circle(canvas, px[v], GRAPH_NODE_RADIUS, tuple(int(x) for x in c), -1, cv2.LINE_AA)
        cv2.circle(canvas, px[v], GRAPH_NODE_RADIUS, GRAPH_RIM, 1, cv2.LINE_AA)
    return canvas


#: Order of the stages in figures (any other stage comes after them).
STAGES = ("raw", "aligned", "dewobbled", "colour")


def local_smoothness(stage):
    """E_smooth (eq. 5) of every contour point: ``|p1 - 2 p2 + p3|^2`` (0 at the ends).

    Parameters
    ----------
    stage : Stage

    Returns
    -------
    ndarray of float64, (N, M)
    """
    n = len(stage.images)
    local = np.zeros((n, stage.contours.shape[1]))
    if n > 2:
        a, b, c = stage.triplets()
        local[1:-1] = ((a - 2 * b + c) ** 2).sum(-1)
    return local


def before_after_figure(seq, *, columns=8, cell=160, contours=True):
    """One row per stage (raw, aligned, de-wobbled, colour), like the paper's figures 5-7.

    Parameters
    ----------
    seq : Sequence
    columns : int
        Images shown per row (evenly chosen, ends included).
    cell : int
        Side of each picture.
    contours : bool
        Draw each contour's points, coloured by their local smoothness
        energy (eq. 5) from blue (smooth) to red, as the paper's figure 6;
        red is the 95th percentile of the first stage's.

    Returns
    -------
    ndarray of uint8, (H, W, 3)

    References
    ----------
    .. [1] Smooth image sequences paper, figures 5-7; eq. (5).
    """
    columns = check_int(columns, "columns", low=1)
    n = len(seq)
    pick = np.unique(np.rint(np.linspace(0, n - 1, min(columns, n))).astype(int))
    order = [s for s in STAGES if s in seq.stages] + [s for s in seq.stages if s not in STAGES]
    scale = 1.0
    if n > 2:
        scale = float(np.percentile(local_smoothness(seq.stages[order[0]])[1:-1], 95)) or 1.0
    cells, labels = [], []
    for name in order:
        st = seq.stages[name]
        local = local_smoothness(st)
        for k in pick:
            im = st.images[k].copy()
            if contours:
                radius = max(1, round(max(im.shape[:2]) / 150))
                for (x, y), v in zip(st.contours[k], local[k], strict=True):
                    u = min(1.0, v / scale)
                    colour = (int(255 * u), 60, int(255 * (1 - u)))
                    cv2.circle(im, (round(x), round(y)), radius, colour, -1, cv2.LINE_AA)
            cells.append(im)
            labels.append(f"{name}: {seq.names[k]}")
    return io.contact_sheet(cells, columns=len(pick), labels=labels, cell=cell)
