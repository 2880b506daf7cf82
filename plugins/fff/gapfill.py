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
offset by ``g/2``. A line that bends out of its strip (at a branch) keeps its
longest piece inside; one that is not simple is dropped: never a crossing path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pyclipper
import shapely
from lipro_fff.clip import SCALE, Region, islands, offset, to_mm
from lipro_fff.perimeters import ring_measures


@dataclass(frozen=True)
class CentreLine:
    """A centre line (mm) of a strip ``gap`` mm wide (closed: a loop)."""

    points: np.ndarray
    gap: float
    closed: bool = False


def _arclength(p: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))])


def _at(p: np.ndarray, s: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Points of polyline ``p`` (arc lengths ``s``) at arc lengths ``u``."""
    return np.column_stack([np.interp(u, s, p[:, 0]), np.interp(u, s, p[:, 1])])


def _trim(p: np.ndarray, cut: float) -> np.ndarray | None:
    """The polyline without ``cut`` mm at each end (None when nothing is left)."""
    s = _arclength(p)
    if s[-1] <= 2 * cut + 1e-9:
        return None
    inner = (s > cut + 1e-6) & (s < s[-1] - cut - 1e-6)
    return np.vstack([_at(p, s, [cut]), p[inner], _at(p, s, [s[-1] - cut])])


def midline(ring: np.ndarray, hull: np.ndarray | None = None) -> np.ndarray:
    """The average of the ring's two sides between its farthest-apart vertices.

    ``hull``: the ring's convex-hull vertices, when already known.
    """
    if hull is None:
        hull = np.asarray(shapely.convex_hull(shapely.multipoints(ring)).exterior.coords)
    d = ((hull[:, None, :] - hull[None, :, :]) ** 2).sum(axis=2)
    a, b = np.unravel_index(int(np.argmax(d)), d.shape)
    ia = int(np.argmin(((ring - hull[a]) ** 2).sum(axis=1)))
    ib = int(np.argmin(((ring - hull[b]) ** 2).sum(axis=1)))
    ia, ib = min(ia, ib), max(ia, ib)
    one = ring[ia : ib + 1]
    two = np.vstack([ring[ib:], ring[: ia + 1]])[::-1]
    s1, s2 = _arclength(one), _arclength(two)
    u = np.union1d(s1 / s1[-1], s2 / s2[-1])
    return (_at(one, s1 / s1[-1], u) + _at(two, s2 / s2[-1], u)) / 2


def _stack(lines: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    return np.concatenate(lines), np.repeat(np.arange(len(lines)), [len(q) for q in lines])


def _loops(isl: Region, g: float) -> list[CentreLine]:
    """The closed centre lines of a strip with holes (an annulus): its outline offset g/2."""
    shrunk = offset(isl, -g / 2 * 0.999)
    return [CentreLine(to_mm(r), g, True) for r in shrunk if pyclipper.Orientation(r)]


def _inside(line: np.ndarray, poly: shapely.Polygon, slack: float) -> np.ndarray | None:
    """The longest simple piece of ``line`` within ``slack`` of ``poly`` (None: none)."""
    room = (poly if poly.is_valid else shapely.make_valid(poly)).buffer(slack)
    parts = shapely.get_parts(shapely.intersection(shapely.LineString(line), room))
    parts = [q for q in parts if isinstance(q, shapely.LineString) and q.is_simple]
    best = max(parts, key=lambda q: q.length, default=None)
    return None if best is None or best.is_empty else np.asarray(best.coords)


def centre_lines(
    region: Region,
    min_gap: float,
    max_gap: float,
    min_length: float = 0.0,
    slack: float = 0.0,
    tolerance: float = 2e-3,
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
    hulls = shapely.convex_hull(polys)
    lines, keep = [], []
    for j, k in enumerate(todo):
        hull = shapely.get_coordinates(hulls[j])
        line = _trim(midline(outer[k], hull), float(g[k]) / math.sqrt(2))
        if line is not None and len(line) >= 2:
            lines.append(line)
            keep.append(j)
    if not lines:
        return out
    pts, owner = _stack(lines)
    far = np.zeros(len(lines))
    np.maximum.at(far, owner, shapely.distance(polys[np.asarray(keep)][owner], shapely.points(pts)))
    for i in np.nonzero(far > slack)[0]:  # a bend at a branch: keep the longest piece inside
        lines[i] = _inside(lines[i], polys[keep[i]], slack)
    pairs = [(j, q) for j, q in zip(keep, lines, strict=True) if q is not None and len(q) >= 2]
    if not pairs:
        return out
    keep, lines = [j for j, _ in pairs], [q for _, q in pairs]
    pts, owner = _stack(lines)
    geoms = shapely.simplify(shapely.linestrings(pts, indices=owner), tolerance)
    good = shapely.is_simple(geoms) & (shapely.length(geoms) >= max(min_length, 1e-6))
    for i in np.nonzero(good)[0]:
        out.append(CentreLine(shapely.get_coordinates(geoms[i]), float(g[todo[keep[i]]])))
    return out
