"""A Clipper PolyTree as a valid Section: the tree walk and the repair of invalid results."""

from __future__ import annotations

import numpy as np

from lipro_core.geometry.polygons import UNION, clip, signed_area, to_paths, to_rings, tree_rings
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
    fast = _walk(clip(subject, other, op, tree=True, strict=False), z, index)
    if not repeats_vertex(fast) and _is_valid(fast):
        return fast
    return tree_section(clip(subject, other, op, tree=True), z, index)


def repeats_vertex(sec: Section) -> bool:
    """Whether any two vertices of the Section's rings are equal."""
    rings = sec.rings()
    if not rings:
        return False
    pts = np.concatenate(rings)
    order = np.lexsort((pts[:, 1], pts[:, 0]))
    d = np.diff(pts[order], axis=0)
    return bool(np.any((d[:, 0] == 0) & (d[:, 1] == 0)))


def tree_section(tree, z: float, index: int) -> Section:
    """The Section of a pyclipper PolyTree, made shapely-valid."""
    sec = _walk(tree, z, index)
    if _is_valid(sec):
        return sec
    # Clipper 1 now and then leaves two pieces sharing an edge, or a sub-unit
    # self-crossing; a second union pass usually merges them ...
    again = _walk(clip(to_paths(sec.rings()), [], UNION, tree=True), z, index)
    if _is_valid(again):
        return again
    return from_valid_polygons(_make_valid(again), z, index)  # ... else GEOS repairs it


def _walk(tree, z: float, index: int) -> Section:
    """Outer nodes become ExPolygons with their hole children; holes' children go deeper."""
    groups, depth, parent = tree_rings(tree)
    rings = iter(to_rings([c for g in groups for c in g]))
    expolys = []
    for g in groups:
        outer = _oriented(next(rings), ccw=True)
        holes = tuple(_oriented(next(rings), ccw=False) for _ in g[1:])
        expolys.append(ExPolygon(outer, holes))
    return Section(float(z), int(index), tuple(expolys), tuple(depth), tuple(parent))


def _is_valid(sec: Section) -> bool:
    import shapely

    return not sec.expolygons or bool(shapely.is_valid(sec.to_shapely()))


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
