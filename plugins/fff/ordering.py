"""Print order: a consistent seam for loops, nearest neighbour for everything else."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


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
    k = hit[np.unique(owner[hit], return_index=True)[1]] - start  # first nearest per ring
    rolled = pts[start[owner] + (np.arange(len(pts)) - start[owner] + k[owner]) % counts[owner]]
    parts = np.split(rolled, start[1:])
    return [r if not s else q for r, s, q in zip(rings, k, parts, strict=True)]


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
    taken = np.zeros(len(cand), bool)
    out: list[tuple[int, bool]] = []
    p = np.asarray(pos, dtype=np.float64)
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
