"""Pictures of a sequence, as RGB arrays (no plotting library needed).

Used by ``Sequence.before_after_figure``, the CLI and the notebooks.
"""

import cv2
import numpy as np

from .. import io
from .._validate import check_int

__all__ = ["STAGES", "before_after_figure", "local_smoothness"]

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
