"""Pictures of a collection's shape-similarity graph, as RGB arrays (no plotting library)."""

import cv2
import networkx as nx
import numpy as np

from .._images import UINT8_MAX, to_uint8

__all__ = ["graph_picture"]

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
