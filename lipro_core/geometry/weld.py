"""Welding a mesh's vertices: exact copies as one point, then copies a little apart.

``exact_copies`` finds equal points (a triangle soup's corners: about six of each vertex)
with one hashed word per point, on float32 (an STL's own coordinates) or float64 points,
without a float64 copy of them; ``weld`` then joins the distinct points that lie within
a tolerance of each other on eight shifted grids. Both are vectorised numpy.
"""

from __future__ import annotations

import itertools

import numpy as np

#: the hash's multipliers (odd 64-bit constants)
_MIX = (0x9E3779B97F4A7C15, 0xC2B2AE3D27D4EB4F, 0x165667B19E3779F9)


def index_sort(key: np.ndarray, bits: int) -> tuple[np.ndarray, np.ndarray] | None:
    """(sorted keys, order), as ``np.argsort(key, kind="stable")`` gives them, for keys in
    0 .. 2^bits - 1: one ``np.sort`` of the keys with each one's index in their low bits
    (numpy's vectorised sort is several times faster than its argsort). None when the key
    and the index do not fit in 64 bits together."""
    shift = max(1, (len(key) - 1).bit_length())
    if bits + shift > 64:
        return None
    packed = np.left_shift(key.astype(np.uint64, copy=False), np.uint64(shift))
    packed |= np.arange(len(key), dtype=np.uint64)
    packed.sort()
    order = np.bitwise_and(packed, np.uint64((1 << shift) - 1)).view(np.int64)
    packed >>= np.uint64(shift)
    return packed, order


def run_starts(s: np.ndarray) -> np.ndarray:
    """Mask of the entries of the sorted ``s`` that differ from the one before."""
    new = np.empty(len(s), dtype=bool)
    new[:1] = True
    np.not_equal(s[1:], s[:-1], out=new[1:])
    return new


def groups(words: list[np.ndarray], key: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(order, new): the entries listed group by group, each group in index order, where a
    group is the entries equal in every one of ``words`` (equal-length arrays); ``new``
    marks where a group starts in ``order``. ``key`` is a uint64 hash of the words (equal
    for equal words): it is cut to leave room for the index beside it (``index_sort``) and
    the groups checked against the words; after a collision the hash is mixed again, and
    after three the entries are sorted by the words themselves (slower)."""
    n = len(key)
    shift = np.uint64(max(1, (n - 1).bit_length()))
    for attempt in range(3):
        if attempt:  # mix the whole word again: other bits are cut off
            key = (key ^ (key >> np.uint64(31))) * np.uint64(_MIX[attempt])
        s, order = index_sort(key >> shift, 64 - int(shift))
        new = run_starts(s)
        del s
        if all(_same_in_runs(w[order], new) for w in words):
            return order, new
    order = np.lexsort(words[::-1])
    new = np.zeros(n, dtype=bool)
    for w in words:
        new |= run_starts(w[order])
    return order, new


def _same_in_runs(values: np.ndarray, new: np.ndarray) -> bool:
    """Whether ``values`` are equal within each run (``new`` marks where one starts)."""
    return bool((new[1:] | (values[1:] == values[:-1])).all())


def _hashed(v: np.ndarray) -> np.ndarray:
    """One word per point, equal for points with equal bits (float32: x and y packed
    exactly, mixed with z; float64: the three words mixed)."""
    if v.dtype == np.float32:
        u = v.view(np.uint32)
        key = (u[:, 0].astype(np.uint64) << np.uint64(32)) | u[:, 1]
        key *= np.uint64(_MIX[0])
        key ^= u[:, 2].astype(np.uint64) * np.uint64(_MIX[1])
        return key
    u = v.view(np.uint64)
    key = u[:, 0] * np.uint64(_MIX[0])
    key ^= u[:, 1] * np.uint64(_MIX[1]) + (key >> np.uint64(29))
    key ^= u[:, 2] * np.uint64(_MIX[2]) + (key >> np.uint64(31))
    return key


def exact_copies(v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The points of ``v`` (float32 or float64, (n, 3)) with the same bits as one: (first
    index, last index) of each distinct point, in the order of their first index, and each
    point's distinct point. (-0.0 and 0.0 are two points here; ``weld`` joins them.)"""
    n = len(v)
    if not n:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty, empty
    v = np.ascontiguousarray(v)
    bits = v.view(np.uint32 if v.dtype == np.float32 else np.uint64)
    order, new = groups([bits[:, 0], bits[:, 1], bits[:, 2]], _hashed(v))
    start = np.flatnonzero(new)
    group = np.cumsum(new) - 1  # of each entry of order
    del new
    first = order[start]  # a group's entries are in index order: the first is first
    last = order[np.append(start[1:], n) - 1]
    by_first = index_sort(first, max(1, (n - 1).bit_length()))[1]
    rank = np.empty_like(by_first)
    rank[by_first] = np.arange(len(by_first))
    copy = np.empty(n, dtype=np.int64)
    copy[order] = rank[group]
    return first[by_first], last[by_first], copy


def weld(v: np.ndarray, tol: float) -> np.ndarray:
    """Group number of each point. Points in one cell of the grid of cell ``tol`` are
    one group; the first point of each cell is then binned on the seven grids shifted by
    ``tol`` / 2 along some axes and joined to the first of every cell it shares there, so
    copies of a vertex that a cell border splits are joined (two points less than
    ``tol`` / 2 apart per axis share a cell of at least one of the eight grids)."""
    if not len(v):
        return np.zeros(0, dtype=np.int64)
    q0 = (v - v.min(axis=0)) / tol  # < 2^20 + 1 per axis (tol >= WELD x diagonal)
    cell = first_in(_cell_key(q0))  # grid 0 first: exact duplicates share a cell
    own = np.flatnonzero(cell == np.arange(len(v)))
    a, b = [], []
    for shift in list(itertools.product((0.0, 0.5), repeat=3))[1:]:
        first = own[first_in(_cell_key(q0[own] + shift))]
        moved = first != own
        a.append(own[moved])
        b.append(first[moved])
    group = union(len(v), np.concatenate([np.arange(len(v)), *a]), np.concatenate([cell, *b]))
    return dense(group)


def dense(label: np.ndarray) -> np.ndarray:
    """Labels (ints in 0 .. len - 1) renumbered 0, 1, ... in their order, as
    ``np.unique(label, return_inverse=True)[1]``, without its sort."""
    used = np.zeros(len(label), dtype=bool)
    used[label] = True
    return (np.cumsum(used) - 1)[label]


def _cell_key(q: np.ndarray) -> np.ndarray:
    c = np.floor(q).astype(np.int64)
    return (c[:, 0] << 42) | (c[:, 1] << 21) | c[:, 2]


def first_in(key: np.ndarray) -> np.ndarray:
    """For each entry of the int64 ``key``, the index of the first entry with the same key."""
    if not len(key):
        return np.zeros(0, dtype=np.int64)
    mixed = key.view(np.uint64) * np.uint64(_MIX[0])
    mixed ^= mixed >> np.uint64(29)
    order, new = groups([key], mixed)
    out = np.empty(len(key), dtype=np.int64)
    out[order] = order[np.flatnonzero(new)][np.cumsum(new) - 1]
    return out


def union(n: int, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Connected components of n nodes joined by the pairs (a, b): each node's smallest
    member (union-find by hooking roots to the smaller root, then pointer jumping, until
    every pair agrees)."""
    label = np.arange(n)
    while True:
        la, lb = label[a], label[b]
        differ = la != lb
        if not differ.any():
            return label
        la, lb = la[differ], lb[differ]
        np.minimum.at(label, np.maximum(la, lb), np.minimum(la, lb))
        while True:
            nxt = label[label]
            if (nxt == label).all():
                break
            label = nxt
