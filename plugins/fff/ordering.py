"""Print order: a consistent seam for loops, nearest neighbour for everything else."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

#: tours of up to this many items are walked in plain Python (numpy's per-call cost dominates)
SMALL = 4


def seam_first(ring: np.ndarray, seam: np.ndarray) -> np.ndarray:
    """The closed ring rolled to start at its vertex nearest the seam point.

    The seam point is fixed for a whole job, so every layer's loops start
    at the same place (a consistent seam).
    """
    return seams_first([ring], seam)[0]


def seams_first(rings: Sequence[np.ndarray], seam: np.ndarray) -> list[np.ndarray]:
    """``seam_first`` of every ring, in one pass over the stacked vertices."""
    if not rings:
        return []
    counts = np.array([len(r) for r in rings])
    start = np.cumsum(counts) - counts
    pts = np.concatenate(rings)
    owner = np.repeat(np.arange(len(rings)), counts)
    d = ((pts - seam) ** 2).sum(axis=1)
    hit = np.flatnonzero(d == np.minimum.reduceat(d, start)[owner])
    first = np.ones(len(hit), bool)
    first[1:] = owner[hit[1:]] != owner[hit[:-1]]
    k = (hit[first] - start).tolist()  # first nearest vertex of each ring
    return [np.concatenate([r[s:], r[:s]]) if s else r for r, s in zip(rings, k, strict=True)]


def _square(a: list[float], b: list[float]) -> float:
    """Squared distance, rounded as numpy's ``((a - b) ** 2).sum()``."""
    dx, dy = a[0] - b[0], a[1] - b[1]
    return dx * dx + dy * dy


def _tour(
    cand: list[list[float]], exits: list[list[float]], n: int, p: list[float]
) -> list[tuple[int, bool]]:
    """``nearest_order`` on Python lists (``cand``: starts, then ends if reversible)."""
    left = list(range(len(cand)))  # ascending: the first of equal distances wins
    out: list[tuple[int, bool]] = []
    for _ in range(n):
        j = min(left, key=lambda c, p=p: _square(cand[c], p))
        i, rev = (j - n, True) if j >= n else (j, False)
        left.remove(i)
        if len(cand) > n:
            left.remove(i + n)
        out.append((i, rev))
        p = cand[i] if rev else exits[i]
    return out


def nearest_order(
    starts: np.ndarray, ends: np.ndarray | None, pos: np.ndarray
) -> list[tuple[int, bool]]:
    """Greedy nearest-neighbour tour from ``pos``: [(index, reversed), ...].

    Item i can start at ``starts[i]`` or, when ``ends`` is given (open
    polylines), be reversed and start at ``ends[i]`` (a start wins a tie);
    a loop returns to its start.
    """
    n = len(starts)
    if n == 0:
        return []
    # candidates: every start, then every end (reversed); one argmin per step
    cand = np.asarray(starts, dtype=np.float64)
    exits = cand
    if ends is not None:
        exits = np.asarray(ends, dtype=np.float64)
        cand = np.concatenate([cand, exits])
    p = np.asarray(pos, dtype=np.float64)
    if n <= SMALL:
        return _tour(cand.tolist(), exits.tolist(), n, p.tolist())
    taken = np.zeros(len(cand), bool)
    out: list[tuple[int, bool]] = []
    for _ in range(n):
        d = ((cand - p) ** 2).sum(axis=1)
        d[taken] = np.inf
        j = int(d.argmin())
        i, rev = (j - n, True) if j >= n else (j, False)
        taken[i] = True
        if ends is not None:
            taken[i + n] = True
        out.append((i, rev))
        p = cand[i] if rev else exits[i]
    return out


def order_loops(rings: Sequence[np.ndarray], pos: np.ndarray) -> list[np.ndarray]:
    """Closed loops (already seam-rolled) in nearest-neighbour order of their seams."""
    if len(rings) < 2:
        return list(rings)
    starts = np.array([r[0] for r in rings])
    return [rings[i] for i, _ in nearest_order(starts, None, pos)]
