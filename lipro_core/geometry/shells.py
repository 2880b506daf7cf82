"""A mesh's edges and shells: which faces share an edge, the connected shells, their
consistent orientation, the edges no other face of a shell shares, and which shells'
winding a plane cut can trust (``loose_shells``).

A shell is a set of faces connected across edges that exactly two faces use (a
non-manifold edge joins no shells). Its winding is trusted when it is *sealed*: every edge
of it is used by exactly two of its faces, in opposite directions (closed and consistently
oriented; two sealed solids touching along an edge stay sealed). The faces of every other
shell are cut orientation-free (``lipro_core.section.cut``).

An edge slot is ``3 · face + k``, the edge from corner k to corner k + 1 (mod 3). All of
it is vectorised numpy on the (m, 3) vertex indices.
"""

from __future__ import annotations

import numpy as np

from lipro_core.geometry.weld import first_in, index_sort, run_starts, union


def edge_keys(f: np.ndarray) -> np.ndarray:
    """One int64 per edge slot: the undirected edge (vertex pair), ordered as the pairs."""
    n = int(f.max()) + 1 if f.size else 1
    keys = np.empty((len(f), 3), dtype=np.int64)
    for k in range(3):
        a, b = f[:, k], f[:, (k + 1) % 3]
        keys[:, k] = np.minimum(a, b) * n + np.maximum(a, b)
    return keys.reshape(-1)


def _groups(keys: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(order, group starts, group sizes) of the equal values of ``keys`` (stably sorted)."""
    top = int(keys.max()) if len(keys) else 0
    fast = index_sort(keys, max(1, top.bit_length()))
    if fast is None:
        order = np.argsort(keys, kind="stable")
        s = keys[order]
    else:
        s, order = fast
    start = np.flatnonzero(run_starts(s))
    del s
    return order, start, np.diff(np.append(start, len(keys)))


def first_of_each(rows: np.ndarray) -> np.ndarray:
    """Mask of the first occurrence of each distinct row of sorted vertex triples."""
    if not len(rows):
        return np.zeros(0, dtype=bool)
    if rows.max() < 1 << 21:
        first = first_in((rows[:, 0] << 42) | (rows[:, 1] << 21) | rows[:, 2])
    else:
        _, inverse = np.unique(rows, axis=0, return_inverse=True)
        first = first_in(inverse.reshape(-1))
    return first == np.arange(len(rows))


def adjacency(f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per face and edge slot k: the neighbour across it (-1: none, or the edge is not
    shared by exactly two faces) and whether both run that edge the same way."""
    order, start, size = _groups(edge_keys(f))
    pair = start[size == 2]
    del start, size
    a, b = order[pair], order[pair + 1]
    del order, pair
    nb = np.full(3 * len(f), -1, dtype=np.int64)
    nb[a], nb[b] = b // 3, a // 3
    tail = f.reshape(-1)  # slot 3i + k starts at corner k of face i
    same = tail[a] == tail[b]
    par = np.zeros(3 * len(f), dtype=bool)
    par[a], par[b] = same, same
    return nb.reshape(-1, 3), par.reshape(-1, 3)


def components(nb: np.ndarray) -> np.ndarray:
    """Shell label of each face: the smallest face number of its shell."""
    face = np.arange(len(nb))
    pairs = [(np.flatnonzero(col > face), col[col > face]) for col in nb.T]  # each edge once
    return union(len(nb), *(np.concatenate(side) for side in zip(*pairs, strict=True)))


def orientation(nb: np.ndarray, par: np.ndarray, label: np.ndarray) -> np.ndarray:
    """Which faces to flip so that each shell agrees with its first face: a breadth-first
    walk from every shell's first face at once, one level per step."""
    m = len(nb)
    flip = np.zeros(m, dtype=bool)
    if not par.any():  # consistent already (a clean mesh): the walk would flip nothing
        return flip
    seen = np.zeros(m, dtype=bool)
    stamp = np.zeros(m, dtype=np.int64)
    front = np.flatnonzero(label == np.arange(m))
    seen[front] = True
    while len(front):
        nxt = nb[front].reshape(-1)
        want = (par[front] ^ flip[front][:, None]).reshape(-1)
        ok = nxt >= 0
        nxt, want = nxt[ok], want[ok]
        new = ~seen[nxt]
        nxt, want = nxt[new], want[new]
        stamp[nxt] = np.arange(len(nxt))  # the last of repeated faces wins: dedup in O(k)
        last = stamp[nxt] == np.arange(len(nxt))
        nxt, want = nxt[last], want[last]
        flip[nxt] = want
        seen[nxt] = True
        front = nxt
    return flip


def flip_faces(f: np.ndarray, which: np.ndarray) -> None:
    """Reverse the faces ``which`` (a mask) in place: corners 1 and 2 exchanged."""
    rows = np.flatnonzero(which)
    f[rows, 1], f[rows, 2] = f[rows, 2], f[rows, 1]


def once(f: np.ndarray, label: np.ndarray) -> np.ndarray:
    """Edge slots whose edge is used by no other face of the same shell (in the order of
    their edges, or of their slots where some edge has more than two faces)."""
    keys = edge_keys(f)
    order, start, size = _groups(keys)
    alone = order[start[size == 1]]
    many = start[size > 2]  # edges of more than two faces: in several shells, maybe once each
    if not len(many):
        return alone
    slots = np.concatenate([order[a : a + n] for a, n in zip(many, size[size > 2], strict=True)])
    key = keys[slots]
    per = np.lexsort((key, label[slots // 3]))
    k, lab = key[per], label[slots // 3][per]
    new = np.ones(len(k), dtype=bool)
    new[1:] = (k[1:] != k[:-1]) | (lab[1:] != lab[:-1])
    first = np.flatnonzero(new)
    single = first[np.diff(np.append(first, len(k))) == 1]
    return np.sort(np.concatenate([alone, slots[per[single]]]))


def loose_shells(faces: np.ndarray) -> np.ndarray | None:
    """Per face: -1 in a sealed shell, else a shell number (>= 0); None if all are sealed.

    The shell number is the smallest face index of the shell, so faces of different
    shells never share one.
    """
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    m = len(f)
    if not m:
        return None
    forward = f.ravel() < np.roll(f, -1, axis=1).ravel()  # slot 3i + k: corner k -> k + 1
    key = edge_keys(f)
    order, start, size = _groups(key)
    k = key[order]
    pair = start[size == 2]
    twisted = pair[forward[order[pair]] == forward[order[pair + 1]]]  # run the same way
    if not len(twisted) and np.all(size == 2):
        return None
    face = order // 3
    label = union(m, face[pair], face[pair + 1])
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
