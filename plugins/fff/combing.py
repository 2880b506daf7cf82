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
    def of(cls, points: np.ndarray, line: shapely.LineString) -> _Ring:
        step = np.hypot(*np.diff(points, axis=0).T)
        at = np.concatenate([[0.0], np.cumsum(step)])[:-1]
        return cls(points, line, at, float(step.sum()))

    def around(self, s1: np.ndarray, s2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The vertices met walking along the ring from each arc position s1[j] to s2[j],
        the shorter way round: their indices, walk after walk, and each walk's count."""
        total = self.total
        if total <= 0:
            return np.zeros(0, np.int64), np.zeros(len(s1), np.int64)
        ahead = (self.at[None, :] - s1[:, None]) % total
        back = (s1[:, None] - self.at[None, :]) % total
        forward = (s2 - s1) % total <= total / 2
        key = np.where(forward[:, None], ahead, back)
        keep = key < np.where(forward, (s2 - s1) % total, (s1 - s2) % total)[:, None]
        order = np.argsort(np.where(keep, key, np.inf), axis=1, kind="stable")
        counts = keep.sum(axis=1)
        return order[np.arange(len(self.at))[None, :] < counts[:, None]], counts


@dataclass
class _Inner:
    """An island's inner offset (prepared), its rings and their LineStrings."""

    shape: shapely.Geometry
    rings: list[_Ring]
    lines: np.ndarray


def _spans(counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For groups of ``counts`` rows: each row's group and its index within the group."""
    group = np.repeat(np.arange(len(counts)), counts)
    return group, np.arange(len(group)) - np.repeat(np.cumsum(counts) - counts, counts)


def pull_all(islands: np.ndarray, points: np.ndarray, sizes: np.ndarray) -> list[np.ndarray | None]:
    """Polylines (``points``, ``sizes`` rows each) pulled tight, each inside its island
    (``islands``, prepared): from each point straight on to the farthest later one it
    sees; None when a point sees not even the next. All step together, one shapely test
    per step."""
    n = len(sizes)
    starts = np.cumsum(sizes) - sizes
    at = np.zeros(n, np.int64)
    taken = [(np.arange(n), at.copy())]  # (polyline, the index of the point it goes to)
    failed = np.zeros(n, bool)
    live = np.flatnonzero(sizes > 1)
    while len(live):
        later = sizes[live] - 1 - at[live]  # how many later points each live one tests
        group, k = _spans(later)
        src = (starts[live] + at[live])[group]
        seen = _seen(islands[live][group], points[src], points[src + 1 + k])
        last = np.maximum.reduceat(np.where(seen, k, -1), np.cumsum(later) - later)
        failed[live[last < 0]] = True
        live = live[last >= 0]
        at[live] += 1 + last[last >= 0]
        taken.append((live, at[live]))
        live = live[at[live] < sizes[live] - 1]
    which, index = (np.concatenate(t) for t in zip(*taken, strict=True))
    order = np.argsort(which, kind="stable")
    which, index = which[order], index[order]
    tight = np.split(points[starts[which] + index], np.cumsum(np.bincount(which, minlength=n))[:-1])
    return [None if bad else line for line, bad in zip(tight, failed.tolist(), strict=True)]


def pull(island: shapely.Geometry, points: np.ndarray) -> np.ndarray | None:
    """The polyline ``points`` pulled tight inside ``island`` (``pull_all`` of one)."""
    shapely.prepare(island)
    return pull_all(np.array([island], dtype=object), points, np.array([len(points)]))[0]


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
            coords, of = shapely.get_coordinates(shapely.get_rings(shape), return_index=True)
            lines, rings = np.zeros(0, object), []
            if len(of):
                lines = shapely.linestrings(coords, indices=of)
                each = np.split(coords, np.cumsum(np.bincount(of))[:-1])
                rings = [_Ring.of(c, line) for c, line in zip(each, lines, strict=True)]
            shapely.prepare(shape)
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
        walked, points, sizes = [], [], []
        for i in np.unique(found[todo]).tolist():
            inner = self.inner(i)
            if inner.rings:
                ks = todo[found[todo] == i]
                ok, walk, size = self._walks(travels[ks], inner)
                walked.append(ks[ok])
                points.append(walk)
                sizes.append(size)
        if walked:
            ks = np.concatenate(walked)
            pulled = pull_all(self.parts[found[ks]], np.concatenate(points), np.concatenate(sizes))
            for k, tight in zip(ks.tolist(), pulled, strict=True):
                out[k] = None if tight is None else tight[1:-1]
        return out

    @staticmethod
    def _walks(travels: np.ndarray, inner: _Inner) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per travel (n, 2, 2) between points of the island: its ends, the points of the
        offset ``inner`` nearest to them, and between those the points of the straight line
        with each stretch outside the offset replaced by the ring between its exit and
        re-entry, the shorter way round. Returns (which travels have a walk: not those with
        a stretch that leaves by one ring and comes back by another, their walks' points
        one after another, each walk's count)."""
        n, lines = len(travels), inner.lines
        # the nearest point of the offset: an end itself where it is in it (as GEOS gives)
        ends = travels.copy()
        out = ~shapely.intersects_xy(inner.shape, travels[..., 0], travels[..., 1])
        near = shapely.shortest_line(inner.shape, shapely.points(travels[out]))
        ends[out] = shapely.get_coordinates(near)[::2]
        line = shapely.linestrings(ends)
        length = shapely.length(line)
        crossed = shapely.intersection(line[:, None], lines[None, :]).ravel()
        hits, which = shapely.get_coordinates(crossed, return_index=True)
        which = which // len(lines)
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
        # a walk: the travel's start, its nearest point, per stretch its exit, the ring's
        # vertices and its re-entry, then the other nearest point and the travel's end
        count = np.zeros(len(pair), np.int64)  # ring vertices per stretch
        vertices, of, rank = [np.zeros((0, 2))], [np.zeros(0, np.int64)], [np.zeros(0, np.int64)]
        for i, ring in enumerate(inner.rings):
            j = np.flatnonzero(r == i)
            index, count[j] = ring.around(s1[j], s2[j])
            vertices.append(ring.points[index])
            of.append(np.repeat(j, count[j]))
            rank.append(_spans(count[j])[1])
        whose = owner[pair]  # sorted: stretches are in their lines' order
        size = 4 + np.bincount(whose, 2 + count, minlength=n).astype(np.int64)
        first = np.cumsum(size) - size
        before = np.cumsum(2 + count) - (2 + count)  # rows of the stretches before, all lines
        exit = first[whose] + 2 + before - before[np.searchsorted(whose, whose)]
        walk = np.empty((int(size.sum()), 2))
        walk[first], walk[first + 1] = travels[:, 0], ends[:, 0]
        walk[first + size - 2], walk[first + size - 1] = ends[:, 1], travels[:, 1]
        walk[exit], walk[exit + 1 + count] = where[pair], where[pair + 1]
        of = np.concatenate(of)
        walk[exit[of] + 1 + np.concatenate(rank)] = np.concatenate(vertices)
        ok = np.ones(n, bool)
        ok[whose[r != r2]] = False
        return ok, walk[np.repeat(ok, size)], size[ok]
