"""Gap fill and thin walls: one line along the centre of each narrow area.

A narrow area (a strip between the two sides of a loop, a wall too thin for a
shell) gets a single bead along its centre. Its width ``g`` is measured from
its area A and outline length L: ``g + l = L/2``, ``g·l = A`` (exact for a
rectangle g × l), ``2A/L`` with holes (exact for an annulus). The planner sizes
the bead from it (Slic3r's model, see ``planner._gap_lines``).

The centre line is a cheap medial-axis approximation: the strip's outline is
cut at its two farthest-apart points into two sides, both are walked at the
same fraction of their length and the midpoints joined; the ends are trimmed
by ``g/√2`` (exact for a rectangle, whose medial axis ends ``g/2`` from its
short sides). A strip with a hole (an annulus) gets a closed loop, its outline
outer ring offset by ``g/2``. A line that bends out of its strip (at a branch) keeps its
longest run of points inside; one that is not simple is dropped: never a crossing
path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pyclipper
import shapely
from lipro_fff.clip import SCALE, Region, islands, offset, to_mm
from lipro_fff.perimeters import ring_measures

_BATCH = 200_000  # entries of one padded hull-distance array


@dataclass(frozen=True)
class CentreLine:
    """A centre line (mm) of a strip ``gap`` mm wide (closed: a loop)."""

    points: np.ndarray
    gap: float
    closed: bool = False


def _arclength(p: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))])


def _trim(p: np.ndarray, cut: float) -> np.ndarray | None:
    """The polyline without ``cut`` mm at each end (None when nothing is left)."""
    s = _arclength(p)
    if s[-1] <= 2 * cut + 1e-9:
        return None
    inner = (s > cut + 1e-6) & (s < s[-1] - cut - 1e-6)
    u = [cut, s[-1] - cut]
    x, y = np.interp(u, s, p[:, 0]), np.interp(u, s, p[:, 1])
    return np.concatenate([[[x[0], y[0]]], p[inner], [[x[1], y[1]]]])


def _far_pairs(hulls: list[np.ndarray]) -> np.ndarray:
    """(n, 2) points: the farthest-apart vertices of each hull, the hulls padded into batches
    of (k, h, h) distance arrays of at most ``_BATCH`` entries (the first pair on ties)."""
    out = np.empty((len(hulls), 2, 2))
    order = np.argsort([len(q) for q in hulls], kind="stable")
    i = 0
    while i < len(order):
        j = i + 1
        while j < len(order) and (j + 1 - i) * len(hulls[order[j]]) ** 2 <= _BATCH:
            j += 1
        batch = order[i:j]
        h = len(hulls[batch[-1]])
        pad = np.zeros((len(batch), h, 2))
        valid = np.zeros((len(batch), h), bool)
        for k, m in enumerate(batch):
            pad[k, : len(hulls[m])] = hulls[m]
            valid[k, : len(hulls[m])] = True
        d = ((pad[:, :, None, :] - pad[:, None, :, :]) ** 2).sum(axis=3)
        d[~(valid[:, :, None] & valid[:, None, :])] = -1.0
        a, b = np.divmod(d.reshape(len(batch), h * h).argmax(axis=1), h)
        rows = np.arange(len(batch))
        out[batch, 0], out[batch, 1] = pad[rows, a], pad[rows, b]
        i = j
    return out


def _tips(rings: list[np.ndarray], hulls: list[np.ndarray]) -> np.ndarray:
    """(n, 2) indices (ascending) of each ring's vertices nearest its farthest-apart hull
    vertices (the first on ties), all rings at once."""
    tips = _far_pairs(hulls)
    pts, owner = _stack(rings)
    start = np.cumsum([0] + [len(r) for r in rings])[:-1]
    out = np.empty((len(rings), 2), np.int64)
    for j in (0, 1):
        dist = ((pts - tips[owner, j]) ** 2).sum(axis=1)
        hit = np.flatnonzero(dist == np.minimum.reduceat(dist, start)[owner])
        out[:, j] = hit[np.unique(owner[hit], return_index=True)[1]] - start
    return np.sort(out, axis=1)


def _params(chains: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """(u, points) of stacked polylines: u = 2·k + the fraction of chain k's length."""
    pts, owner = _stack(chains)
    seg = np.hypot(*np.diff(pts, axis=0).T)
    seg[owner[1:] != owner[:-1]] = 0.0
    s = np.concatenate([[0.0], np.cumsum(seg)])
    first = np.concatenate([[0], np.nonzero(owner[1:] != owner[:-1])[0] + 1])
    last = np.concatenate([first[1:] - 1, [len(pts) - 1]])
    s -= s[first][owner]
    return 2.0 * owner + s / np.maximum(s[last], 1e-12)[owner], pts


def midlines(rings: list[np.ndarray], hulls: list[np.ndarray]) -> list[np.ndarray]:
    """For each ring, the average of its two sides between its farthest-apart vertices
    (``hulls``: their convex-hull vertices); all rings in one pass."""
    ones, twos = [], []
    for ring, (ia, ib) in zip(rings, _tips(rings, hulls).tolist(), strict=True):
        ones.append(ring[ia : ib + 1])
        twos.append(np.vstack([ring[ib:], ring[: ia + 1]])[::-1])
    u1, p1 = _params(ones)
    u2, p2 = _params(twos)
    u = np.union1d(u1, u2)
    mid = np.column_stack(
        [(np.interp(u, u1, p1[:, i]) + np.interp(u, u2, p2[:, i])) / 2 for i in (0, 1)]
    )
    cuts = np.nonzero(np.diff(np.floor(u / 2)))[0] + 1
    return np.split(mid, cuts)


def _stack(lines: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    return np.concatenate(lines), np.repeat(np.arange(len(lines)), [len(q) for q in lines])


def _loops(isl: Region, g: float) -> list[CentreLine]:
    """The closed centre lines of a strip with holes (an annulus): its outer ring offset g/2."""
    shrunk = offset(isl[:1], -g / 2)
    return [CentreLine(to_mm(r), g, True) for r in shrunk if pyclipper.Orientation(r)]


def _longest_run(ok: np.ndarray) -> slice:
    """The longest run of True in ``ok``."""
    edges = np.diff(np.concatenate([[0], ok.astype(np.int8), [0]]))
    starts, stops = np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]
    if not len(starts):
        return slice(0, 0)
    k = int(np.argmax(stops - starts))
    return slice(int(starts[k]), int(stops[k]))


def centre_lines(
    region: Region,
    min_gap: float,
    max_gap: float,
    min_length: float = 0.0,
    slack: float = 0.0,
    tolerance: float = 5e-3,
) -> list[CentreLine]:
    """Centre lines (at least ``min_length`` long) of the islands of ``region`` whose
    strip width is in [min_gap, max_gap], each within ``slack`` of its island and
    simplified to ``tolerance`` mm."""
    least = (min_gap * SCALE) ** 2
    isls = islands([r for r in region if abs(pyclipper.Area(r)) >= least])
    if not isls:
        return []
    outer = [to_mm(isl[0]) for isl in isls]
    area, length, _ = ring_measures(outer)
    holes = np.array([len(isl) > 1 for isl in isls])
    for k in np.nonzero(holes)[0]:  # holes: their area and length count too
        hr = [to_mm(r) for r in isls[k][1:]]
        ha, hl, _ = ring_measures(hr)
        area[k] += ha.sum()
        length[k] += hl.sum()
    half = length / 2
    disc = half * half - 4 * area
    g = np.where(disc > 0, (half - np.sqrt(np.maximum(disc, 0))) / 2, np.sqrt(np.abs(area)))
    g = np.where(holes, 2 * area / length, g)
    ok = (g >= min_gap) & (g <= max_gap) & (area > 0)
    out: list[CentreLine] = []
    for k in np.nonzero(ok & holes)[0]:
        out += _loops(isls[k], float(g[k]))
    todo = np.nonzero(ok & ~holes)[0]
    if not len(todo):
        return out
    pts, owner = _stack([outer[k] for k in todo])
    polys = shapely.polygons(shapely.linearrings(pts, indices=owner))
    hull_pts, hull_of = shapely.get_coordinates(shapely.convex_hull(polys), return_index=True)
    hulls = np.split(hull_pts, np.nonzero(np.diff(hull_of))[0] + 1)
    lines, keep = [], []
    for j, mid in enumerate(midlines([outer[k] for k in todo], hulls)):
        line = _trim(mid, float(g[todo[j]]) / math.sqrt(2))
        if line is not None and len(line) >= 2:
            lines.append(line)
            keep.append(j)
    if not lines:
        return out
    pts, owner = _stack(lines)
    near = shapely.distance(polys[np.asarray(keep)][owner], shapely.points(pts)) <= slack
    first = np.cumsum([0] + [len(q) for q in lines])
    for i in np.nonzero(~np.logical_and.reduceat(near, first[:-1]))[0]:
        # a bend out of the strip (at a branch): keep the longest run of points inside
        lines[i] = lines[i][_longest_run(near[first[i] : first[i + 1]])]
    pairs = [(j, q) for j, q in zip(keep, lines, strict=True) if len(q) >= 2]
    if not pairs:
        return out
    keep, lines = [j for j, _ in pairs], [q for _, q in pairs]
    pts, owner = _stack(lines)
    geoms = shapely.simplify(shapely.linestrings(pts, indices=owner), tolerance)
    good = shapely.is_simple(geoms) & (shapely.length(geoms) >= max(min_length, 1e-6))
    for i in np.nonzero(good)[0]:
        out.append(CentreLine(shapely.get_coordinates(geoms[i]), float(g[todo[keep[i]]])))
    return out
