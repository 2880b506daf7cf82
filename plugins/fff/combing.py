"""Combing: a travel whose straight line leaves the part goes round inside its island.

PrusaSlicer's "avoid crossing perimeters", lite. Where the straight travel leaves the
island's inner offset (``INSET`` line widths in, mitred), the route follows that offset's
boundary from the exit to the re-entry the shorter way round; then it is pulled tight:
from each point it goes straight to the farthest later point it sees (a leg covered by
the island, shapely, vectorised). An island's offset is made once per layer, when a
travel first needs it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import shapely
from shapely.ops import nearest_points

#: how far inside its island a route runs, in line widths (the outer perimeter's centre
#: is half a line width in: the route lies between it and the next perimeter)
INSET = 1.0
#: a route longer than this many times the straight travel retracts instead
DETOUR = 2.0


def _seen(island: shapely.Geometry, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Whether each segment a[i]–b[i] lies in ``island`` (prepared)."""
    return shapely.covers(island, shapely.linestrings(np.stack([a, b], axis=1)))


def _around(ring: np.ndarray, s1: float, s2: float) -> np.ndarray:
    """The vertices of a closed ring (its first point repeated last) met walking along it
    from arc position ``s1`` to ``s2``, the shorter way round."""
    step = np.hypot(*np.diff(ring, axis=0).T)
    at = np.concatenate([[0.0], np.cumsum(step)])[:-1]  # each vertex's arc position
    total = float(step.sum())
    if total <= 0:
        return ring[:0]
    ahead, back = (at - s1) % total, (s1 - at) % total
    if (s2 - s1) % total <= total / 2:
        keep = ahead < (s2 - s1) % total
        order = np.argsort(ahead[keep], kind="stable")
    else:
        keep = back < (s1 - s2) % total
        order = np.argsort(back[keep], kind="stable")
    return ring[:-1][keep][order]


def pull(island: shapely.Geometry, points: np.ndarray) -> np.ndarray | None:
    """The polyline ``points`` pulled tight inside ``island``: from each point straight on
    to the farthest later one it sees; None when a point sees not even the next."""
    out, i = [points[0]], 0
    while i < len(points) - 1:
        later = points[i + 1 :]
        ok = np.flatnonzero(_seen(island, np.repeat(points[i : i + 1], len(later), 0), later))
        if not len(ok):
            return None
        i += 1 + int(ok[-1])
        out.append(points[i])
    return np.array(out)


class Comber:
    """Routes inside a layer's islands (``parts``) for a line width ``width``."""

    def __init__(self, parts: Sequence[shapely.Polygon], width: float) -> None:
        self.parts = list(parts)
        for poly in self.parts:
            shapely.prepare(poly)
        self.inset = INSET * width
        self._inner: dict[int, tuple[shapely.Geometry, list[np.ndarray], np.ndarray]] = {}

    def island(self, a: np.ndarray, b: np.ndarray) -> int:
        """Index of the island holding both points (-1: none)."""
        pts = shapely.points(np.stack([a, b]))
        for i, poly in enumerate(self.parts):
            if shapely.covers(poly, pts).all():
                return i
        return -1

    def inner(self, i: int) -> tuple[shapely.Geometry, list[np.ndarray], np.ndarray]:
        """Island i's inner offset, its rings (closed (n, 2) arrays) and their LineStrings."""
        if i not in self._inner:
            shape = shapely.buffer(self.parts[i], -self.inset, join_style="mitre", mitre_limit=2)
            rings = [np.asarray(r.coords) for r in shapely.get_rings(shape)] if shape else []
            shapely.prepare(shape)
            lines = np.array([shapely.LineString(r) for r in rings], dtype=object)
            self._inner[i] = (shape, rings, lines)
        return self._inner[i]

    def route(self, a: np.ndarray, b: np.ndarray) -> np.ndarray | None:
        """The corners (k, 2) a travel from ``a`` to ``b`` turns at to stay inside their
        island (none when the straight line does), or None: the ends are not on one
        island, or no route inside it was found."""
        i = self.island(a, b)
        if i < 0:
            return None
        poly = self.parts[i]
        if _seen(poly, a[None], b[None])[0]:
            return np.zeros((0, 2))
        shape, rings, lines = self.inner(i)
        if not rings:
            return None
        near = [nearest_points(shape, shapely.Point(p))[0] for p in (a, b)]
        ends = shapely.get_coordinates(near)
        walk = self._walk(ends[0], ends[1], shape, rings, lines)
        if walk is None:
            return None
        tight = pull(poly, np.vstack([a, ends[0], *walk, ends[1], b]))
        return None if tight is None else tight[1:-1]

    @staticmethod
    def _walk(
        a: np.ndarray,
        b: np.ndarray,
        shape: shapely.Geometry,
        rings: list[np.ndarray],
        lines: np.ndarray,
    ) -> list[np.ndarray] | None:
        """The points of the line a–b (both in the offset ``shape``) with each stretch
        outside it replaced by the boundary (``rings``, as LineStrings ``lines``) between
        its exit and re-entry, the shorter way round; None when a stretch leaves by one
        ring and comes back by another."""
        line = shapely.LineString([a, b])
        hits = shapely.points(shapely.get_coordinates(shapely.intersection(line, lines)))
        at = np.unique(np.concatenate([[0.0, line.length], shapely.line_locate_point(line, hits)]))
        where = a + (b - a) * (at / line.length)[:, None]
        out = ~shapely.covers(shape, shapely.points((where[:-1] + where[1:]) / 2))
        walk: list[np.ndarray] = []
        for k in np.flatnonzero(out).tolist():
            p, q = shapely.points(where[k : k + 2])
            r, r2 = (int(shapely.distance(lines, x).argmin()) for x in (p, q))
            if r != r2:
                return None
            s1, s2 = shapely.line_locate_point(lines[r], [p, q])
            walk += [where[k], *_around(rings[r], s1, s2), where[k + 1]]
        return walk
