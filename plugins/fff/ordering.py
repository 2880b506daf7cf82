"""Print order: a consistent seam for loops, nearest neighbour for everything else."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def seam_first(ring: np.ndarray, seam: np.ndarray) -> np.ndarray:
    """The closed ring rolled to start at its vertex nearest the seam point.

    The seam point is fixed for a whole job, so every layer's loops start
    at the same place (a consistent seam).
    """
    k = int(np.argmin(((ring - seam) ** 2).sum(axis=1)))
    return np.roll(ring, -k, axis=0) if k else ring


def nearest_order(
    starts: np.ndarray, ends: np.ndarray | None, pos: np.ndarray
) -> list[tuple[int, bool]]:
    """Greedy nearest-neighbour tour from ``pos``: [(index, reversed), ...].

    Item i can start at ``starts[i]`` or, when ``ends`` is given (open
    polylines), be reversed and start at ``ends[i]``; a loop returns to its start.
    """
    n = len(starts)
    out: list[tuple[int, bool]] = []
    left = np.ones(n, bool)
    p = np.asarray(pos, dtype=np.float64)
    for _ in range(n):
        d = ((starts - p) ** 2).sum(axis=1)
        d[~left] = np.inf
        i = int(np.argmin(d))
        rev = False
        if ends is not None:
            de = ((ends - p) ** 2).sum(axis=1)
            de[~left] = np.inf
            k = int(np.argmin(de))
            if de[k] < d[i]:
                i, rev = k, True
        left[i] = False
        out.append((i, rev))
        p = (starts[i] if rev else ends[i]) if ends is not None else starts[i]
    return out


def order_loops(rings: Sequence[np.ndarray], pos: np.ndarray) -> list[np.ndarray]:
    """Closed loops (already seam-rolled) in nearest-neighbour order of their seams."""
    if not rings:
        return []
    starts = np.array([r[0] for r in rings])
    return [rings[i] for i, _ in nearest_order(starts, None, pos)]
