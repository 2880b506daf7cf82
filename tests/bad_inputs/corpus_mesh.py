"""A unit cube for the bad-input corpus scripts (imported from the script's folder)."""

import numpy as np

from lipro_core import Mesh

_V = np.array(
    [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], float
)
_F = np.array(
    [
        [0, 2, 1],
        [0, 3, 2],
        [4, 5, 6],
        [4, 6, 7],
        [0, 1, 5],
        [0, 5, 4],
        [1, 2, 6],
        [1, 6, 5],
        [2, 3, 7],
        [2, 7, 6],
        [3, 0, 4],
        [3, 4, 7],
    ]
)


def cube(size=1.0, at=(0.0, 0.0, 0.0)):
    return Mesh(_V * size + np.asarray(at, float), _F)
