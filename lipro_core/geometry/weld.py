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


def _hashed(v: np.ndarray) -> np.ndarray:
    """One word per point, equal for points with equal bits (float32: x and y packed
    exactly, mixed with z; float64: the three words mixed)."""
    if v.dtype == np.float32:
        u = v.view(np.uint32)
        key = (u[:, 0].astype(np.uint64) << np.uint64(32)) | u[:, 1]
        key *= np.uint64(_MIX[0])
        key ^= u[:, 2].astype(np.uint64) * np.uint64(_MIX[1])
        return key
    u = np.ascontiguousarray(v, dtype=np.float64).view(np.uint64)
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
    key = _hashed(v)  # one word per point (a hash) ...
    order = np.argsort(key)
    key = key[order]
    new = np.empty(n, dtype=bool)
    new[0] = True
    np.not_equal(key[1:], key[:-1], out=new[1:])
    del key
    start = np.flatnonzero(new)
    copy = np.empty(n, dtype=np.int64)
    copy[order] = np.cumsum(new) - 1
    del new
    first = np.minimum.reduceat(order, start)
    bits = v.view(np.uint32 if v.dtype == np.float32 else np.uint64)
    rep = first[copy]
    if not all((bits[:, k] == bits[rep, k]).all() for k in range(3)):
        # ... checked: a collision joined unequal points
        _, copy = np.unique(bits, axis=0, return_inverse=True)
        copy = copy.reshape(-1)
        order = np.argsort(copy)
        start = np.flatnonzero(np.diff(copy[order], prepend=-1))
        first = np.minimum.reduceat(order, start)
    del rep
    last = np.maximum.reduceat(order, start)
    del order
    by_first = np.argsort(first)
    rank = np.empty_like(by_first)
    rank[by_first] = np.arange(len(by_first))
    return first[by_first], last[by_first], rank[copy]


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
    return np.unique(group, return_inverse=True)[1].reshape(-1)


def _cell_key(q: np.ndarray) -> np.ndarray:
    c = np.floor(q).astype(np.int64)
    return (c[:, 0] << 42) | (c[:, 1] << 21) | c[:, 2]


def first_in(key: np.ndarray) -> np.ndarray:
    """For each entry, the index of the first entry with the same key."""
    _, inverse = np.unique(key, return_inverse=True)
    inverse = inverse.reshape(-1)
    first = np.full(int(inverse.max()) + 1, len(key), dtype=np.int64)
    np.minimum.at(first, inverse, np.arange(len(key)))
    return first[inverse]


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
