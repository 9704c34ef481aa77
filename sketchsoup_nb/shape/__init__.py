"""Shape contours, shape contexts and contour matching, shared by both halves.

The pipeline of section 4.1 of the smooth-sequences paper, after Ling and
Jacobs' inner-distance shape context (PAMI 2007):

>>> import numpy as np
>>> import sketchsoup_nb.shape as shape
>>> mask = np.zeros((80, 80), bool)
>>> mask[20:60, 10:70] = True
>>> a = shape.descriptor(shape.contour(mask), mask)
>>> shape.match(a, a).distance
0.0

``contour`` samples M = 100 points of the outline, ``descriptor`` computes
the inner-distance (or plain) shape context of each, ``match`` aligns two
shapes by circular dynamic programming, and ``distances`` does many pairs
in parallel.
"""

from ._contour import contour, foreground_mask
from ._descriptors import Descriptor, descriptor, inner_distances, tangent_angles
from ._kernels import batch_distances
from ._match import OCCLUSION, Match, cost_matrix, distances, full_correspondence, match

__all__ = [
    "OCCLUSION",
    "Descriptor",
    "Match",
    "batch_distances",
    "contour",
    "cost_matrix",
    "descriptor",
    "distances",
    "foreground_mask",
    "full_correspondence",
    "inner_distances",
    "match",
    "tangent_angles",
]
