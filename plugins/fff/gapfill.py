"""Gap fill and thin walls: one line along the centre of each narrow area.

A narrow area (a strip between the two sides of a loop, a wall too thin for a
shell) gets a single bead along its centre whose *spacing* is the strip's
width ``g`` (bead width ``g + h·(1 − π/4)``, Slic3r's model), so it lays
exactly ``area × h`` of plastic, like every solid region.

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


@dataclass(frozen=True)
class CentreLine:
    """A centre line (mm) of a strip ``gap`` mm wide (closed: a loop)."""

    points: np.ndarray
    gap: float
    closed: bool = False


def strip_width(area: float, length: float, holes: bool) -> float:
    """Width of a strip from its area and outline length (exact for rectangles, annuli)."""
    if holes:
        return 2 * area / length
    half = length / 2  # a rectangle g × l: g + l = length/2, g·l = area
    disc = half * half - 4 * area
    return (half - math.sqrt(disc)) / 2 if disc > 0 else math.sqrt(max(area, 0.0))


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


def midline(ring: np.ndarray) -> np.ndarray:
    """The average of the ring's two sides between its farthest-apart vertices."""
    hull = np.asarray(shapely.convex_hull(shapely.multipoints(ring)).exterior.coords)[:-1]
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


def centre_lines(
    region: Region, min_gap: float, max_gap: float, min_length: float = 0.0, slack: float = 0.0
) -> list[CentreLine]:
    """Centre lines (at least ``min_length`` long) of the islands of ``region`` whose
    strip width is in [min_gap, max_gap], each within ``slack`` of its island."""
    out: list[CentreLine] = []
    least = (min_gap * SCALE) ** 2
    for isl in islands([r for r in region if abs(pyclipper.Area(r)) >= least]):
        rings = [to_mm(r) for r in isl]
        poly = shapely.Polygon(rings[0], rings[1:])
        if poly.area <= 0:
            continue
        g = strip_width(poly.area, poly.length, len(rings) > 1)
        if not min_gap <= g <= max_gap:
            continue
        if len(rings) > 1:
            shrunk = offset(isl, -g / 2 * 0.999)
            loops = [to_mm(r) for r in shrunk if pyclipper.Orientation(r)]
            out += [CentreLine(r, g, closed=True) for r in loops if len(r) >= 3]
            continue
        line = _trim(midline(rings[0]), g / math.sqrt(2))
        if line is None or _arclength(line)[-1] < min_length:
            continue
        geom = shapely.LineString(line)
        if shapely.distance(poly, shapely.points(line)).max() > slack:
            # a bend at a branch: keep the longest piece inside
            room = (poly if poly.is_valid else shapely.make_valid(poly)).buffer(slack)
            parts = shapely.get_parts(shapely.intersection(geom, room))
            parts = [q for q in parts if isinstance(q, shapely.LineString)]
            geom = max(parts, key=lambda q: q.length, default=shapely.LineString())
            line = np.asarray(geom.coords)
        if geom.is_simple and geom.length >= max(min_length, 1e-6):
            out.append(CentreLine(line, g))
    return out
