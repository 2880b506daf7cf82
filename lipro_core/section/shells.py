"""Which faces' winding the cut can trust: ``loose_shells(faces)``.

A shell is a set of faces connected across shared edges (any edge two or more faces
use). Its winding is trusted when it is *sealed*: every edge is used by exactly two of
its faces, in opposite directions (closed, manifold, consistently oriented). The faces
of every other shell are cut orientation-free (``lipro_core.section.cut``).
"""

from __future__ import annotations

import numpy as np

from lipro_core.geometry.repair import _union


def loose_shells(faces: np.ndarray) -> np.ndarray | None:
    """Per face: -1 in a sealed shell, else a shell number (>= 0); None if all are sealed.

    The shell number is the smallest face index of the shell, so faces of different
    shells never share one.
    """
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    m = len(f)
    if not m:
        return None
    a, b = f.ravel(), np.roll(f, -1, axis=1).ravel()  # slot 3i + k: corner k -> k + 1
    forward = a < b
    key = np.minimum(a, b) * (int(f.max()) + 1) + np.maximum(a, b)
    order = np.argsort(key, kind="stable")
    k = key[order]
    same = k[1:] == k[:-1]  # sorted neighbours on one edge
    new = np.ones(len(k), dtype=bool)
    new[1:] = ~same
    start = np.flatnonzero(new)
    size = np.diff(np.append(start, len(k)))
    bad = np.zeros(len(k), dtype=bool)  # per sorted slot
    bad[start[size != 2]] = True
    pair = start[size == 2]
    bad[pair[forward[order[pair]] == forward[order[pair + 1]]]] = True  # run the same way
    if not bad.any():
        return None
    face = order // 3
    label = _union(m, face[:-1][same], face[1:][same])
    loose = np.zeros(m, dtype=bool)
    loose[label[face[bad]]] = True
    return np.where(loose[label], label, -1)
