"""Combing: a travel whose straight line leaves the part goes round inside its island.

PrusaSlicer's "avoid crossing perimeters", lite. Where the straight travel leaves the
island's inner offset (``INSET`` line widths in, mitred), the route follows that offset's
boundary from the exit to the re-entry the shorter way round; then it is pulled tight:
from each point it goes straight to the farthest later point it sees (a leg covered by
the island, shapely). An island's offset is made once per layer, when a travel first
needs it. A layer's travels are routed together: each step is one shapely call over all
of them (``Comber.routes``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import shapely

#: how far inside its island a route runs, in line widths (the outer perimeter's centre
#: is half a line width in: the route lies between it and the next perimeter)
INSET = 1.0
#: a route longer than this many times the straight travel retracts instead
DETOUR = 2.0


def _seen(islands: np.ndarray | shapely.Geometry, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Whether each segment a[i]–b[i] lies in its island (``islands``: one, prepared, or one
    per segment)."""
    return shapely.covers(islands, shapely.linestrings(np.stack([a, b], axis=1)))


@dataclass
class _Ring:
    """A closed ring of an inner offset (its first point repeated last), its LineString,
    and each vertex's arc position along it."""

    points: np.ndarray
    line: shapely.LineString
    at: np.ndarray
    total: float

    @classmethod
    def of(cls, points: np.ndarray) -> _Ring:
        step = np.hypot(*np.diff(points, axis=0).T)
        at = np.concatenate([[0.0], np.cumsum(step)])[:-1]
        return cls(points, shapely.LineString(points), at, float(step.sum()))

    def around(self, s1: np.ndarray, s2: np.ndarray) -> list[np.ndarray]:
        """Per pair of arc positions s1[j], s2[j], the vertices met walking along the ring
        from s1[j] to s2[j], the shorter way round."""
        total = self.total
        if total <= 0:
            return [self.points[:0]] * len(s1)
        ahead = (self.at[None, :] - s1[:, None]) % total
        back = (s1[:, None] - self.at[None, :]) % total
        forward = (s2 - s1) % total <= total / 2
        key = np.where(forward[:, None], ahead, back)
        keep = key < np.where(forward, (s2 - s1) % total, (s1 - s2) % total)[:, None]
        order = np.argsort(np.where(keep, key, np.inf), axis=1, kind="stable")
        vertices = self.points[:-1]
        return [vertices[o[:n]] for o, n in zip(order, keep.sum(axis=1).tolist(), strict=True)]


@dataclass
class _Inner:
    """An island's inner offset (prepared), its rings and their LineStrings (prepared)."""

    shape: shapely.Geometry
    rings: list[_Ring]
    lines: np.ndarray


def _spans(counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For groups of ``counts`` rows: each row's group and its index within the group."""
    group = np.repeat(np.arange(len(counts)), counts)
    return group, np.arange(len(group)) - np.repeat(np.cumsum(counts) - counts, counts)


def pull_all(
    islands: Sequence[shapely.Geometry], polylines: Sequence[np.ndarray]
) -> list[np.ndarray | None]:
    """Each polyline pulled tight inside its island: from each point straight on to the
    farthest later one it sees; None when a point sees not even the next. All of them step
    together, one shapely test per step."""
    tight: list[list[np.ndarray] | None] = [[p[0]] for p in polylines]
    at = np.zeros(len(polylines), np.int64)
    sizes = np.array([len(p) for p in polylines], np.int64)
    starts = np.cumsum(sizes) - sizes
    points = np.concatenate(polylines) if polylines else np.zeros((0, 2))
    owner = np.array(islands, dtype=object)
    live = np.flatnonzero(at < sizes - 1)
    while len(live):
        later = sizes[live] - 1 - at[live]  # how many later points each live one tests
        group, k = _spans(later)
        src = starts[live][group] + at[live][group]
        seen = _seen(owner[live][group], points[src], points[src + 1 + k])
        last = np.full(len(live), -1)
        np.maximum.at(last, group, np.where(seen, k, -1))
        for j, t in enumerate(live.tolist()):
            if last[j] < 0:
                tight[t] = None
                sizes[t] = 0  # done
                continue
            at[t] += 1 + last[j]
            tight[t].append(polylines[t][at[t]])
        live = live[at[live] < sizes[live] - 1]
    return [None if t is None else np.array(t) for t in tight]


def pull(island: shapely.Geometry, points: np.ndarray) -> np.ndarray | None:
    """The polyline ``points`` pulled tight inside ``island`` (``pull_all`` of one)."""
    return pull_all([island], [points])[0]


class Comber:
    """Routes inside a layer's islands (``parts``) for a line width ``width``."""

    def __init__(self, parts: Sequence[shapely.Polygon], width: float) -> None:
        self.parts = np.array(list(parts), dtype=object)
        shapely.prepare(self.parts)
        self.inset = INSET * width
        self._inner: dict[int, _Inner] = {}

    def islands(self, travels: np.ndarray) -> np.ndarray:
        """Per travel (n, 2, 2), the index of the first island holding both its ends (-1:
        none)."""
        x, y = travels[..., 0], travels[..., 1]
        found = np.full(len(travels), -1)
        for i, poly in enumerate(self.parts):
            todo = np.flatnonzero(found < 0)
            if not len(todo):
                break
            found[todo[shapely.intersects_xy(poly, x[todo], y[todo]).all(axis=1)]] = i
        return found

    def inner(self, i: int) -> _Inner:
        """Island i's inner offset (made once)."""
        if i not in self._inner:
            shape = shapely.buffer(self.parts[i], -self.inset, join_style="mitre", mitre_limit=2)
            rings = [_Ring.of(np.asarray(r.coords)) for r in shapely.get_rings(shape)]
            lines = np.array([r.line for r in rings], dtype=object)
            shapely.prepare(shape)
            shapely.prepare(lines)
            self._inner[i] = _Inner(shape, rings, lines)
        return self._inner[i]

    def route(self, a: np.ndarray, b: np.ndarray) -> np.ndarray | None:
        """The route of one travel from ``a`` to ``b`` (``routes``)."""
        return self.routes(np.array([[a, b]], dtype=float))[0]

    def routes(self, travels: np.ndarray) -> list[np.ndarray | None]:
        """Per travel (n, 2, 2), the corners (k, 2) it turns at to stay inside the island
        holding its ends (none when the straight line does), or None: the ends are not on
        one island, or no route inside it was found."""
        found = self.islands(travels)
        out: list[np.ndarray | None] = [None] * len(travels)
        held = np.flatnonzero(found >= 0)
        straight = _seen(self.parts[found[held]], travels[held, 0], travels[held, 1])
        for k in held[straight].tolist():
            out[k] = np.zeros((0, 2))
        todo = held[~straight]
        walks: dict[int, np.ndarray] = {}
        for i in np.unique(found[todo]).tolist():
            inner = self.inner(i)
            if not inner.rings:
                continue
            ks = todo[found[todo] == i]
            walks.update(zip(ks.tolist(), self._walks(travels[ks], inner), strict=True))
        ks = [k for k, walk in walks.items() if walk is not None]
        pulled = pull_all([self.parts[found[k]] for k in ks], [walks[k] for k in ks])
        for k, tight in zip(ks, pulled, strict=True):
            out[k] = None if tight is None else tight[1:-1]
        return out

    @staticmethod
    def _walks(travels: np.ndarray, inner: _Inner) -> list[np.ndarray | None]:
        """Per travel (n, 2, 2) between points of the island: its ends, the points of the
        offset ``inner`` nearest to them, and between those the points of the straight line
        with each stretch outside the offset replaced by the ring between its exit and
        re-entry, the shorter way round; None when a stretch leaves by one ring and comes
        back by another."""
        n, lines = len(travels), inner.lines
        near = shapely.shortest_line(inner.shape, shapely.points(travels))
        ends = shapely.get_coordinates(near).reshape(n, 2, 2, 2)[:, :, 0]
        line = shapely.linestrings(ends)
        length = shapely.length(line)
        meet = shapely.intersects(lines[None, :], line[:, None])
        which, ring = np.nonzero(meet)
        hits, of = shapely.get_coordinates(
            shapely.intersection(line[which], lines[ring]), return_index=True
        )
        which = which[of]
        # each line's arc positions: its ends and where it crosses a ring, sorted, once each
        owner = np.concatenate([np.arange(n), np.arange(n), which])
        at = np.concatenate(
            [np.zeros(n), length, shapely.line_locate_point(line[which], shapely.points(hits))]
        )
        order = np.lexsort((at, owner))
        owner, at = owner[order], at[order]
        new = np.ones(len(at), bool)
        new[1:] = (owner[1:] != owner[:-1]) | (at[1:] != at[:-1])
        owner, at = owner[new], at[new]
        a, b = ends[owner, 0], ends[owner, 1]
        where = a + (b - a) * (at / length[owner])[:, None]
        # the stretches between consecutive positions of one line that lie outside
        pair = np.flatnonzero(owner[1:] == owner[:-1])
        mid = (where[pair] + where[pair + 1]) / 2
        pair = pair[~shapely.intersects_xy(inner.shape, mid[:, 0], mid[:, 1])]
        p, q = shapely.points(where[pair]), shapely.points(where[pair + 1])
        if len(lines) > 1:
            r = shapely.distance(lines[None, :], p[:, None]).argmin(axis=1)
            r2 = shapely.distance(lines[None, :], q[:, None]).argmin(axis=1)
        else:
            r = r2 = np.zeros(len(pair), np.int64)
        s1 = shapely.line_locate_point(lines[r], p)
        s2 = shapely.line_locate_point(lines[r], q)
        way: list[np.ndarray | None] = [None] * len(pair)
        for i, ring in enumerate(inner.rings):
            j = np.flatnonzero(r == i)
            for k, vertices in zip(j.tolist(), ring.around(s1[j], s2[j]), strict=True):
                way[k] = vertices
        parts: list[list[np.ndarray] | None] = [[travels[t, :1], ends[t, :1]] for t in range(n)]
        for j, k in enumerate(pair.tolist()):
            t = int(owner[k])
            if parts[t] is None:
                continue
            if r[j] != r2[j]:
                parts[t] = None
                continue
            parts[t] += [where[k : k + 1], way[j], where[k + 1 : k + 2]]
        for t, blocks in enumerate(parts):
            if blocks is not None:
                blocks += [ends[t, 1:], travels[t, 1:]]
        return [None if blocks is None else np.concatenate(blocks) for blocks in parts]
