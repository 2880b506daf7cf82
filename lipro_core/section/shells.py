"""Which faces' winding the cut can trust: ``loose_shells(faces)``.

A shell is a set of faces connected across edges that exactly two faces use (as mesh
repair splits them: a non-manifold edge joins no shells). Its winding is trusted when it
is *sealed*: every edge of it is used by exactly two of its faces, in opposite directions
(closed and consistently oriented; two sealed solids touching along an edge stay sealed).
The faces of every other shell are cut orientation-free (``lipro_core.section.cut``).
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
    new = np.ones(len(k), dtype=bool)
    new[1:] = k[1:] != k[:-1]  # the first slot of each edge
    start = np.flatnonzero(new)
    size = np.diff(np.append(start, len(k)))
    pair = start[size == 2]
    twisted = pair[forward[order[pair]] == forward[order[pair + 1]]]  # run the same way
    if not len(twisted) and np.all(size == 2):
        return None
    face = order // 3
    label = _union(m, face[pair], face[pair + 1])
    bad = [face[twisted], face[start[size == 1]]]  # inconsistent, open
    many = np.flatnonzero(np.repeat(size > 2, size))  # sorted slots of non-manifold edges
    if len(many):  # each shell there must use the edge twice, both ways
        shell = label[face[many]]
        sub = np.lexsort((shell, k[many]))
        kk, ss, ff = k[many][sub], shell[sub], forward[order[many]][sub]
        first = np.ones(len(kk), dtype=bool)
        first[1:] = (kk[1:] != kk[:-1]) | (ss[1:] != ss[:-1])
        g = np.flatnonzero(first)
        n = np.diff(np.append(g, len(kk)))
        ok = (n == 2) & (ff[g] != ff[np.minimum(g + 1, len(ff) - 1)])
        bad.append(ss[g[~ok]])
    loose = np.zeros(m, dtype=bool)
    loose[label[np.concatenate(bad)]] = True
    if not loose.any():
        return None
    return np.where(loose[label], label, -1)
