"""A Clipper PolyTree as a valid Section: the tree walk and the repair of invalid results."""

from __future__ import annotations

import struct

import numpy as np

from lipro_core.geometry.polygons import (
    SCALE,
    UNION,
    clip,
    shoelace,
    signed_area,
    spans,
    stack,
    to_paths,
    tree_rings,
)
from lipro_core.section.types import ExPolygon, Section

#: Polygons smaller than this (mm²) left over by a repair are dropped.
_SPECK = 1e-9


def _oriented(ring: np.ndarray, ccw: bool) -> np.ndarray:
    return ring if (signed_area(ring) > 0) == ccw else ring[::-1].copy()


def fast_section(subject: list, other: list, op: int, z: float, index: int) -> Section:
    """The last operation of Algorithm 1 as a Section.

    Clipper's StrictlySimple pass is quadratic in a polygon's size (two thirds of
    a 1000-point layer's Boolean), and it changes the output only where output
    edges touch: it splits a ring at a repeated vertex, and inserts a vertex where
    two output edges touch. So the operation first runs without it; the result is
    kept when no vertex repeats anywhere in it and shapely finds it valid (a ring
    touching itself is invalid); otherwise the StrictlySimple path runs as before.
    Two different rings touching vertex-to-edge can stay without the inserted
    vertex: the same region, valid either way.
    """
    fast = _Walk(clip(subject, other, op, tree=True, strict=False), z, index)
    if not fast.repeats() and fast.valid():
        return fast.section
    return tree_section(clip(subject, other, op, tree=True), z, index)


def repeats_vertex(sec: Section) -> bool:
    """Whether any two vertices of the Section's rings are equal."""
    rings = sec.rings()
    return bool(rings) and _repeats(np.concatenate(rings))


def _repeats(pts: np.ndarray) -> bool:
    """Whether two rows of the (n, 2) float array ``pts`` are equal: one sort of the points
    as complex numbers (ordered by x, then y)."""
    z = np.sort(np.ascontiguousarray(pts, dtype=np.float64).view(np.complex128).ravel())
    return bool(np.any(z[1:] == z[:-1]))


def tree_section(tree, z: float, index: int) -> Section:
    """The Section of a pyclipper PolyTree, made shapely-valid."""
    walk = _Walk(tree, z, index)
    if walk.valid():
        return walk.section
    # Clipper 1 now and then leaves two pieces sharing an edge, or a sub-unit
    # self-crossing; a second union pass usually merges them ...
    again = _Walk(clip(to_paths(walk.section.rings()), [], UNION, tree=True), z, index)
    if again.valid():
        return again.section
    return from_valid_polygons(_make_valid(again.section), z, index)  # ... else GEOS repairs it


class _Walk:
    """A PolyTree as a Section: outer nodes become ExPolygons with their hole children,
    holes' children go deeper (``tree_rings``).

    Every ring is converted, measured and oriented (outer contours counter-clockwise,
    holes clockwise) in one pass over all of them; the same stacked points answer
    ``repeats``, and ``valid`` reads the Section from WKB.
    """

    def __init__(self, tree, z: float, index: int):
        groups, depth, parent = tree_rings(tree)
        _release(tree)
        pts, counts = stack([c for g in groups for c in g])
        pts = pts / SCALE  # as to_rings
        start = np.cumsum(counts) - counts
        nxt = np.arange(1, len(pts) + 1)
        nxt[start + counts - 1] = start
        outer = np.zeros(len(counts), dtype=bool)
        outer[np.cumsum([0] + [len(g) for g in groups[:-1]], dtype=np.int64)[: len(groups)]] = True
        area = shoelace(pts, pts.take(nxt, axis=0), start) if len(counts) else np.zeros(0)
        flip = (area > 0) != outer  # outer rings must be CCW, holes CW
        rings = [
            pts[a:b][::-1].copy() if f else pts[a:b]
            for (a, b), f in zip(spans(counts), flip.tolist(), strict=True)
        ]
        at, expolys = 0, []
        for g in groups:
            expolys.append(ExPolygon(rings[at], tuple(rings[at + 1 : at + len(g)])))
            at += len(g)
        self.section = Section(float(z), int(index), tuple(expolys), tuple(depth), tuple(parent))
        self.pts = pts

    def repeats(self) -> bool:
        """Whether any two vertices of the Section's rings are equal (``repeats_vertex``)."""
        return len(self.pts) > 0 and _repeats(self.pts)

    def valid(self) -> bool:
        """shapely's validity of the Section's MultiPolygon (``Section.to_shapely``), read from
        WKB written here: the same rings, closed as shapely closes them, without building a
        shapely object per ring."""
        import shapely

        expolys = self.section.expolygons
        if not expolys:
            return True
        wkb = [_MULTI.pack(1, 6, len(expolys))]
        for e in expolys:
            wkb.append(_MULTI.pack(1, 3, 1 + len(e.holes)))
            for r in (e.contour, *e.holes):
                closed = r[0, 0] == r[-1, 0] and r[0, 1] == r[-1, 1]
                wkb += (_COUNT.pack(len(r) + (not closed)), r.tobytes())
                if not closed:
                    wkb.append(r[0].tobytes())
        return bool(shapely.is_valid(shapely.from_wkb(b"".join(wkb))))


def _release(tree) -> None:
    """Break the PolyTree's node <-> parent cycles, so it is freed at once: a tree left to the
    cyclic garbage collector keeps its nodes and contours alive until a collection, and
    those collections (of the whole heap, every few dozen layers) cost more than the walk."""
    level = [tree] if tree is not None else []
    while level:
        for node in level:
            node.Parent = None
        level = [c for node in level for c in node.Childs]


#: WKB (little-endian) headers: byte order, geometry type, count; a ring's point count
_MULTI, _COUNT = struct.Struct("<BII"), struct.Struct("<I")


def _make_valid(sec: Section) -> list:
    import shapely

    fixed = shapely.make_valid(sec.to_shapely(), method="structure", keep_collapsed=False)
    return [p for p in shapely.get_parts(fixed) if p.geom_type == "Polygon" and p.area > _SPECK]


def from_valid_polygons(polys: list, z: float, index: int) -> Section:
    """ExPolygons from disjoint shapely polygons; depth = how many others contain each."""
    import shapely

    shells = np.array([shapely.Polygon(p.exterior) for p in polys], dtype=object)
    inside = shapely.contains(shells[None, :], np.array(polys, dtype=object)[:, None])
    np.fill_diagonal(inside, False)  # inside[i, j]: polygon i lies in polygon j's shell
    depth = inside.sum(axis=1)
    order = np.argsort(depth, kind="stable")
    pos = {int(i): k for k, i in enumerate(order)}
    expolys, parents = [], []
    for i in order:
        p = polys[i]
        outer = _oriented(np.asarray(p.exterior.coords)[:-1, :2], ccw=True)
        holes = tuple(_oriented(np.asarray(h.coords)[:-1, :2], ccw=False) for h in p.interiors)
        expolys.append(ExPolygon(outer, holes))
        cands = np.flatnonzero(inside[i])  # the deepest container is the parent
        parents.append(pos[int(cands[np.argmax(depth[cands])])] if len(cands) else -1)
    d = tuple(int(depth[i]) for i in order)
    return Section(float(z), int(index), tuple(expolys), d, tuple(parents))
