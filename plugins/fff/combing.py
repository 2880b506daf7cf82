"""Combing: a travel whose straight line leaves the part goes round inside its island.

PrusaSlicer's "avoid crossing perimeters", lite. A route may turn only at the corners
of the island's inner offset (``INSET`` line widths in, mitred, simplified by a quarter of a
line width): its reflex vertices (the outline's concave ones, a hole's convex ones),
where a shortest path inside a polygon bends. The route is the shortest path from
the travel's start to its end over the visibility graph of those corners, each leg
covered by the island (shapely, vectorised; Dijkstra on the small dense graph). An
island's corners and the legs between them are found once per layer, when a travel
first needs them.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import shapely
from shapely.geometry.polygon import orient

#: how far inside its island a route turns, in line widths (the outer perimeter's centre
#: is half a line width in: a route's corners lie between it and the next perimeter)
INSET = 1.0
#: a route longer than this many times the straight travel retracts instead
DETOUR = 2.0


def corners(island: shapely.Polygon, inset: float) -> np.ndarray:
    """(n, 2) reflex vertices of ``island``'s inner offset by ``inset`` (simplified by
    inset / 4): the points a shortest path inside the island may bend at."""
    inner = shapely.buffer(island, -inset, join_style="mitre", mitre_limit=2.0)
    inner = shapely.simplify(inner, inset / 4)
    found = []
    for poly in shapely.get_parts(inner):
        if poly.is_empty:
            continue
        poly = orient(poly, 1.0)  # outline counter-clockwise, holes clockwise: inside on the left
        for ring in (poly.exterior, *poly.interiors):
            p = np.asarray(ring.coords)[:-1]
            if len(p) < 3:
                continue
            a, b = p - np.roll(p, 1, axis=0), np.roll(p, -1, axis=0) - p
            turn = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
            found.append(p[turn < 0])  # a right turn: the inside's angle is over 180°
    return np.concatenate(found) if found else np.zeros((0, 2))


def _visible(island: shapely.Geometry, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Whether each segment a[i]–b[i] lies in ``island`` (prepared)."""
    if not len(a):
        return np.zeros(0, bool)
    return shapely.covers(island, shapely.linestrings(np.stack([a, b], axis=1)))


def _shortest(dist: np.ndarray) -> list[int] | None:
    """Node indices of the shortest path from node 0 to node 1 in a dense distance
    matrix (inf: no edge), both ends included; None when node 1 is out of reach."""
    n = len(dist)
    best = np.full(n, np.inf)
    best[0] = 0.0
    prev = np.full(n, -1)
    done = np.zeros(n, bool)
    while True:
        left = np.where(done, np.inf, best)
        u = int(left.argmin())
        if not np.isfinite(left[u]) or u == 1:
            break
        done[u] = True
        via = best[u] + dist[u]
        better = (via < best) & ~done
        best[better], prev[better] = via[better], u
    if not np.isfinite(best[1]):
        return None
    path = [1]
    while path[-1] != 0:
        path.append(int(prev[path[-1]]))
    return path[::-1]


class Comber:
    """Routes inside a layer's islands (``parts``) for a line width ``width``."""

    def __init__(self, parts: Sequence[shapely.Polygon], width: float) -> None:
        self.parts = list(parts)
        self.inset = INSET * width
        self._graphs: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def island(self, a: np.ndarray, b: np.ndarray) -> int:
        """Index of the island holding both points (-1: none)."""
        pts = shapely.points(np.stack([a, b]))
        for i, poly in enumerate(self.parts):
            if shapely.covers(poly, pts).all():
                return i
        return -1

    def _graph(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Island i's corners and the distances between those that see each other."""
        if i not in self._graphs:
            poly = self.parts[i]
            shapely.prepare(poly)
            c = corners(poly, self.inset)
            n = len(c)
            dist = np.full((n, n), np.inf)
            u, v = np.triu_indices(n, 1)
            ok = _visible(poly, c[u], c[v])
            d = np.hypot(*(c[u[ok]] - c[v[ok]]).T)
            dist[u[ok], v[ok]] = dist[v[ok], u[ok]] = d
            self._graphs[i] = (c, dist)
        return self._graphs[i]

    def route(self, a: np.ndarray, b: np.ndarray) -> np.ndarray | None:
        """The corners (k, 2) a travel from ``a`` to ``b`` turns at to stay inside their
        island (none when the straight line does), or None: the ends are not on one
        island, or no route inside it joins them."""
        i = self.island(a, b)
        if i < 0:
            return None
        poly = self.parts[i]
        c, between = self._graph(i)
        ends = np.stack([a, b])
        if _visible(poly, ends[:1], ends[1:])[0]:
            return np.zeros((0, 2))
        n = len(c)
        dist = np.full((n + 2, n + 2), np.inf)
        dist[2:, 2:] = between
        for k, p in enumerate(ends):  # each end to every corner it sees
            ok = _visible(poly, np.repeat(p[None], n, axis=0), c)
            d = np.where(ok, np.hypot(*(c - p).T), np.inf)
            dist[k, 2:] = dist[2:, k] = d
        path = _shortest(dist)
        return None if path is None else c[np.array(path[1:-1], int) - 2].reshape(-1, 2)
