"""Islands and overhangs: what of a layer rests on nothing, from two consecutive Sections.

An **island** of layer k is a piece of its section (an ExPolygon) that does not overlap
layer k−1's section; FFF allows a ``tolerance`` of one line width (a piece that close to
the layer below leans on it), DLP none. Layer 0 rests on the bed and has none.
An **overhang** of layer k is the part of its section farther than
``layer_height / tan(support_angle)`` outside layer k−1 (``overhang_distance``; the angle
from the horizontal, PrusaSlicer's overhang threshold).

``overhang_layers`` reads from the mesh which layers can overhang at all (facets flatter
than the angle), so that a support pass slices only up to the highest of them.
Both work on the core polygon kernel (``lipro_core.geometry.polygons``); a technology
passes Regions of its own grid. ``islands`` tests each piece with a point-in-polygon
first (a vertex of one inside the other proves the overlap), so the usual layer, whose
pieces all overlap the layer below, costs no Boolean. Jobs report what they found once:
``LayerPlan.info["islands"]`` holds a layer's ``Island`` list, and the runner's layer
watch (``lipro_core.checks``) warns once per job with ``describe``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from lipro_core.geometry.polygons import DIFFERENCE, INTERSECTION, UNION, Region, boolean, offset
from lipro_core.section import Section

#: islands named in the warning (the sim report lists them all)
SHOWN = 3
#: facets up to this much (of |n_z|) steeper than the angle still count (the layers' steps)
SLACK = 0.02


class IslandWarning(UserWarning):
    """A job has regions that start in mid-air (nothing under them on the layer below)."""


@dataclass(frozen=True)
class Island:
    """A piece of layer ``layer`` (cut at ``z``) with nothing under it: centroid, area."""

    layer: int
    z: float
    x: float
    y: float
    area: float

    def to_dict(self) -> dict:
        return {k: round(v, 4) if isinstance(v, float) else v for k, v in asdict(self).items()}


def overhang_distance(layer_height: float, support_angle: float) -> float:
    """How far (mm) a layer may reach beyond the one below before it overhangs."""
    return layer_height / math.tan(math.radians(support_angle))


def section_region(section: Section, cls: type[Region] = Region) -> Region:
    """A Section's rings as a Region on ``cls``'s grid (they are already normalised)."""
    from lipro_core.geometry.polygons import to_paths

    return cls(to_paths(section.rings(), cls.scale))


def overhangs(region: Region, below: Region, distance: float) -> Region:
    """The part of ``region`` farther than ``distance`` mm outside ``below``."""
    if not region:
        return region
    return boolean(region, offset(below, distance), DIFFERENCE)


def overhang_layers(model: Any, cut_z: np.ndarray, angle: float) -> np.ndarray:
    """The layers j >= 1 whose section may overhang layer j−1, sorted: those whose cut
    planes ``cut_z[j-1]..cut_z[j]`` meet a facet flatter than ``angle`` (degrees from the
    horizontal) facing down, or up in a difference component (either in an intersection)."""
    c = math.cos(math.radians(angle)) - SLACK
    hits = np.zeros(len(cut_z) + 1, np.int64)
    for comp in model.components:
        tri = np.asarray(comp.mesh.triangles, dtype=np.float64)
        if not len(tri):
            continue
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        nz = n[:, 2] / np.maximum(np.linalg.norm(n, axis=1), 1e-300)
        op = int(comp.op)
        flat = nz < -c if op == UNION else nz > c if op == DIFFERENCE else np.abs(nz) > c
        z = tri[flat][:, :, 2]
        if not len(z):
            continue
        lo = np.searchsorted(cut_z, z.min(axis=1), "left")  # first cut at or above the facet
        hi = np.searchsorted(cut_z, z.max(axis=1), "right") + 1  # the layer after its top
        np.add.at(hits, np.clip(lo, 0, len(cut_z)), 1)
        np.add.at(hits, np.clip(hi, 0, len(cut_z)), -1)
    layers = np.flatnonzero(np.cumsum(hits)[: len(cut_z)] > 0)
    return layers[layers >= 1]


def _inside(points: np.ndarray, polygons) -> np.ndarray:
    """Whether each point lies strictly inside one of the (prepared) shapely ``polygons``."""
    import shapely

    hit = np.zeros(len(points), bool)
    for poly in polygons:
        free = np.flatnonzero(~hit)
        if not len(free):
            break
        hit[free] = shapely.contains_xy(poly, points[free, 0], points[free, 1])
    return hit


def _shapes(expolygons: Sequence) -> np.ndarray:
    """ExPolygons as an array of prepared shapely polygons, built at once."""
    import shapely

    rings = [r for e in expolygons for r in (e.contour, *e.holes)]
    ring = np.repeat(np.arange(len(rings)), [len(r) for r in rings])
    owner = np.repeat(np.arange(len(expolygons)), [1 + len(e.holes) for e in expolygons])
    loops = shapely.linearrings(np.concatenate(rings)[:, :2], indices=ring)
    polys = shapely.polygons(loops, indices=owner)
    shapely.prepare(polys)
    return polys


def islands(
    section: Section,
    below: Section | None,
    tolerance: float = 0.0,
    layer: int | None = None,
    min_area: float = 0.0,
) -> list[Island]:
    """The pieces of ``section`` with no part of ``below`` within ``tolerance`` mm (those
    smaller than ``min_area`` mm² left out: too small to make).

    ``below`` None or ``layer`` 0 (the bed): none. A piece overlaps the layer below
    when one of its vertices lies inside it or one of the layer below's inside the
    piece (every piece's vertices tested at once); only the pieces neither test settles
    get the kernel's Boolean.
    """
    k = section.index if layer is None else layer
    if below is None or k == 0:
        return []
    pieces = [e for e in section.expolygons if e.area >= min_area]
    if below.is_empty or not pieces:
        return [_island(e, k, section.z) for e in pieces]
    lower_pts = np.concatenate([e.contour for e in below.expolygons])
    pts = np.concatenate([e.contour for e in pieces])
    owner = np.repeat(np.arange(len(pieces)), [len(e.contour) for e in pieces])
    touch = np.bincount(owner[_inside(pts, _shapes(below.expolygons))], minlength=len(pieces))
    out = []
    grown: Region | None = None
    for e, poly, touches in zip(pieces, _shapes(pieces), touch.tolist(), strict=True):
        if touches or _inside(lower_pts, [poly]).any():
            continue
        if grown is None:
            grown = section_region(below)
            grown = offset(grown, tolerance) if tolerance > 0 else grown
        mine = Region.from_rings([e.contour, *e.holes])
        if not boolean(mine, grown, INTERSECTION):
            out.append(_island(e, k, section.z))
    return out


def _island(e, k: int, z: float) -> Island:
    c = e.to_shapely().centroid
    return Island(k, round(float(z), 6), float(c.x), float(c.y), float(e.area))


def describe(found: Sequence[Island], source: str = "", shown: int = SHOWN) -> str:
    """One sentence: how many islands, the first few as layer, z, x, y and area."""
    first = "; ".join(
        f"layer {i.layer} z {i.z:.2f} at x {i.x:.2f} y {i.y:.2f} ({i.area:.2f} mm²)"
        for i in found[:shown]
    )
    more = f", and {len(found) - shown} more" if len(found) > shown else ""
    one = len(found) == 1
    return (
        f"{source or 'the part'}: {len(found)} island{'' if one else 's'} "
        f"{'starts' if one else 'start'} in mid-air, with nothing under {'it' if one else 'them'}"
        f": {first}{more}; add supports or turn the part"
    )
