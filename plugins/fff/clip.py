"""pyclipper on integer coordinates: offsets and Booleans of sets of rings.

A *region* is a list of integer rings (lists of [x, y] in units of 1/SCALE mm,
outer rings counter-clockwise, holes clockwise), as pyclipper returns them.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from itertools import chain

import numpy as np
import pyclipper

from lipro_core.section import simplify_rings

SCALE = 100_000.0  # clipper units per mm (10 nm resolution)
MITER_LIMIT = 3.0
#: default largest distance (mm) a simplified outline strays from the section's
#: (Douglas-Peucker; PrusaSlicer's gcode_resolution); the ``resolution`` setting
RESOLUTION = 0.0125

Region = list  # list of integer rings

_OPS = {
    "union": pyclipper.CT_UNION,
    "difference": pyclipper.CT_DIFFERENCE,
    "intersection": pyclipper.CT_INTERSECTION,
}


def to_ints(rings: Sequence[np.ndarray]) -> Region:
    """Float rings (mm) as integer rings, one rounding pass; fewer than 3 points dropped.

    Lists, not arrays: pyclipper reads Python lists several times faster.
    """
    rings = [r for r in rings if len(r) >= 3]
    if not rings:
        return []
    flat = np.rint(np.concatenate(rings) * SCALE).astype(np.int64).tolist()
    return [flat[a:b] for a, b in _spans([len(r) for r in rings])]


def simplified(rings: Sequence[np.ndarray], resolution: float = RESOLUTION) -> Region:
    """Rings that already form a normalised region (a Section's: disjoint, oriented),
    simplified within ``resolution`` mm and scaled; no union."""
    return to_ints(simplify_rings(rings, resolution))


def to_region(rings: Iterable[np.ndarray], resolution: float = RESOLUTION) -> Region:
    """Any float rings (mm) as a normalised region: simplified, then a non-zero union."""
    ints = simplified([np.asarray(r, dtype=np.float64) for r in rings], resolution)
    if not ints:
        return []
    pc = pyclipper.Pyclipper()
    pc.AddPaths(ints, pyclipper.PT_SUBJECT, True)
    return pc.Execute(pyclipper.CT_UNION, pyclipper.PFT_NONZERO, pyclipper.PFT_NONZERO)


def stacked(region: Region) -> tuple[np.ndarray, np.ndarray]:
    """Every ring of a region stacked into one (n, 2) float array in mm, and their lengths."""
    counts = np.fromiter(map(len, region), np.int64, len(region))
    flat = np.fromiter(
        chain.from_iterable(chain.from_iterable(region)), np.float64, 2 * counts.sum()
    )
    return flat.reshape(-1, 2) / SCALE, counts


def rings_mm(region: Region) -> list[np.ndarray]:
    """Every ring of a region as an (n, 2) float array in mm, in one conversion."""
    pts, counts = stacked(region)
    return [pts[a:b] for a, b in _spans(counts)]


def polygons(region: Region) -> np.ndarray:
    """The islands of ``region`` as an array of shapely polygons.

    With a single outer ring every other ring is one of its holes: no clipper call.
    """
    import shapely

    if not region:
        return np.empty(0, object)
    outer = [k for k, r in enumerate(region) if pyclipper.Orientation(r)]
    if len(outer) == 1:
        k = outer[0]
        groups = [[region[k], *region[:k], *region[k + 1 :]]]
    else:
        groups = islands(region)
    pts, counts = stacked([r for g in groups for r in g])
    ring = np.repeat(np.arange(len(counts)), counts)
    island = np.repeat(np.arange(len(groups)), [len(g) for g in groups])
    return shapely.polygons(shapely.linearrings(pts, indices=ring), indices=island)


def _spans(lengths: list[int]) -> list[tuple[int, int]]:
    """(start, stop) of consecutive pieces with these lengths."""
    ends = np.cumsum(lengths, dtype=np.int64).tolist()
    return list(zip([0, *ends[:-1]], ends, strict=True)) if ends else []


def to_mm(ring: Sequence) -> np.ndarray:
    """An integer ring as an (n, 2) float array in mm."""
    return np.asarray(ring, dtype=np.float64) / SCALE


def offset(region: Region, delta: float) -> Region:
    """Grow (delta > 0) or shrink (delta < 0) a region by ``delta`` mm, mitred corners."""
    if not region:
        return []
    pco = pyclipper.PyclipperOffset(MITER_LIMIT)
    pco.AddPaths(region, pyclipper.JT_MITER, pyclipper.ET_CLOSEDPOLYGON)
    return pco.Execute(delta * SCALE)


def opening(region: Region, radius: float) -> Region:
    """The region without the parts thinner than 2·radius (erode, then dilate)."""
    return offset(offset(region, -radius), radius) if region else []


def boolean(subject: Region, clip: Region, op: str) -> Region:
    """``subject`` op ``clip`` for op in union, difference, intersection."""
    if not subject:
        return clip if op == "union" else []
    if not clip:
        return subject if op != "intersection" else []
    pc = pyclipper.Pyclipper()
    pc.AddPaths(subject, pyclipper.PT_SUBJECT, True)
    pc.AddPaths(clip, pyclipper.PT_CLIP, True)
    return pc.Execute(_OPS[op], pyclipper.PFT_NONZERO, pyclipper.PFT_NONZERO)


def intersect_all(regions: Sequence[Region]) -> Region:
    """The intersection of several regions (empty as soon as one is)."""
    if not regions:
        return []
    out = regions[0]
    for r in regions[1:]:
        if not out:
            break
        out = boolean(out, r, "intersection")
    return out


def ring_arrays(rings: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(points, next_index, ring_start) of rings stacked into one (n, 2) array.

    ``points[next_index]`` is each point's successor along its (closed) ring.
    """
    counts = np.array([len(r) for r in rings], dtype=np.int64)
    start = np.cumsum(counts) - counts
    pts = np.concatenate(rings) if len(rings) else np.zeros((0, 2))
    nxt = np.arange(1, len(pts) + 1)
    nxt[start + counts - 1] = start
    return pts, nxt, start


def islands(region: Region) -> list[Region]:
    """Split a region into its islands: each an outer ring followed by its holes."""
    if not region:
        return []
    pc = pyclipper.Pyclipper()
    pc.AddPaths(region, pyclipper.PT_SUBJECT, True)
    tree = pc.Execute2(pyclipper.CT_UNION, pyclipper.PFT_NONZERO, pyclipper.PFT_NONZERO)
    out: list[Region] = []
    stack = list(tree.Childs)
    while stack:
        node = stack.pop()
        out.append([node.Contour, *(h.Contour for h in node.Childs)])
        for h in node.Childs:
            stack.extend(h.Childs)
    return out


def area(region: Region) -> float:
    """Signed area in mm² (holes count negative)."""
    return sum(pyclipper.Area(r) for r in region) / SCALE**2
