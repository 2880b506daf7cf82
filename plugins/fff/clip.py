"""pyclipper on integer coordinates: offsets and Booleans of sets of rings.

A *region* is a list of integer rings (lists of [x, y] in units of 1/SCALE mm,
outer rings counter-clockwise, holes clockwise), as pyclipper returns them.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np
import pyclipper

SCALE = 100_000.0  # clipper units per mm (10 nm resolution)
MITER_LIMIT = 3.0
CLEAN = 10e-3 * SCALE  # drop vertices within 10 µm of their neighbours' line (slice resolution)

Region = list  # list of integer rings

_OPS = {
    "union": pyclipper.CT_UNION,
    "difference": pyclipper.CT_DIFFERENCE,
    "intersection": pyclipper.CT_INTERSECTION,
}


def to_region(rings: Iterable[np.ndarray]) -> Region:
    """Scale float rings (mm) to a normalised integer region (non-zero union, cleaned)."""
    # lists, not arrays: pyclipper reads Python lists several times faster
    ints = [np.rint(np.asarray(r, dtype=np.float64) * SCALE).astype(np.int64) for r in rings]
    ints = [r.tolist() for r in ints if len(r) >= 3]
    if not ints:
        return []
    pc = pyclipper.Pyclipper()
    pc.AddPaths(ints, pyclipper.PT_SUBJECT, True)
    out = pc.Execute(pyclipper.CT_UNION, pyclipper.PFT_NONZERO, pyclipper.PFT_NONZERO)
    return [r for r in pyclipper.CleanPolygons(out, CLEAN) if len(r) >= 3]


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
