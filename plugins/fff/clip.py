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
CLEAN = 0.5e-3 * SCALE  # drop vertices within 0.5 µm of their neighbours' line
FRAME = 1_000_000_000  # ±10 m in clipper units, inside clipper's fast integer range
_FRAME_CW = [[-FRAME, -FRAME], [-FRAME, FRAME], [FRAME, FRAME], [FRAME, -FRAME]]

Region = list  # list of integer rings

_OPS = {
    "union": pyclipper.CT_UNION,
    "difference": pyclipper.CT_DIFFERENCE,
    "intersection": pyclipper.CT_INTERSECTION,
}


def to_region(rings: Iterable[np.ndarray]) -> Region:
    """Scale float rings (mm) to a normalised integer region (non-zero union)."""
    ints = [np.rint(np.asarray(r, dtype=np.float64) * SCALE).astype(np.int64) for r in rings]
    ints = [r for r in ints if len(r) >= 3]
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


def opening(region: Region, delta: float, radius: float) -> Region:
    """Shrink by ``delta`` and drop what is thinner than 2·radius there (erode, then dilate)."""
    if radius <= 0:
        return offset(region, -delta)
    return offset(offset(region, -(delta + radius)), radius)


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
    """The intersection of several regions in one sweep.

    Each normalised region adds winding 1 inside it; n - 1 clockwise frames
    around everything subtract n - 1, so "winding > 0" is "inside all n".
    """
    if not regions or any(not r for r in regions):
        return []
    if len(regions) == 1:
        return regions[0]
    pts = np.concatenate([np.asarray(ring) for r in regions for ring in r])
    lo, hi = pts.min(axis=0) - 10, pts.max(axis=0) + 10
    frame = [
        [int(lo[0]), int(lo[1])],
        [int(lo[0]), int(hi[1])],
        [int(hi[0]), int(hi[1])],
        [int(hi[0]), int(lo[1])],
    ]  # clockwise
    pc = pyclipper.Pyclipper()
    for r in regions:
        pc.AddPaths(r, pyclipper.PT_SUBJECT, True)
    for _ in range(len(regions) - 1):
        pc.AddPath(frame, pyclipper.PT_SUBJECT, True)
    return pc.Execute(pyclipper.CT_UNION, pyclipper.PFT_POSITIVE, pyclipper.PFT_POSITIVE)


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
