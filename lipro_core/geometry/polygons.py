"""The polygon kernel: integer rings, Booleans, offsets, islands, areas (the only pyclipper user).

Coordinates go to Clipper as integers: a float ring in mm times the grid's ``scale``,
rounded. A ``Region`` is a normalised set of such rings (outer rings counter-clockwise,
holes clockwise, disjoint: what Clipper returns), its class fixing the grid: ``Region``
is the core's 1 nm grid (``SCALE``, the Sections' Booleans); a plugin that plans on a
coarser grid subclasses it with its own ``scale`` (FFF: ``lipro_fff.clip.Region``, 10 nm).
One vocabulary of operations for every caller: ``UNION``, ``DIFFERENCE``, ``INTERSECTION``.

``clip`` runs one Boolean on raw rings (any winding, read non-zero unless told
otherwise); ``boolean``, ``offset``, ``opening``, ``islands`` work on Regions and take
the shortcuts a normalised operand allows (∅ ∪ B = B without a Clipper call).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from itertools import accumulate, chain
from operator import is_
from typing import ClassVar, TypeVar

import numpy as np
import pyclipper

from lipro_core.errors import ModelError

#: Boolean operations (the paper's Ψ in a component's OL, plus intersection).
UNION, DIFFERENCE, INTERSECTION = 1, -1, 2
OPS = {UNION: "union", DIFFERENCE: "difference", INTERSECTION: "intersection"}

#: The core's Clipper integer units per millimetre (1 unit = 1 nm).
SCALE = 1e6
#: Largest |x| or |y| a ring may have (mm); Clipper's limit is ~4.6e12 mm at SCALE.
MAX_COORD = 1e9
#: An offset's mitred corners reach at most this many times the offset distance.
MITER_LIMIT = 3.0

#: Fill rules: a point is inside where the winding number is non-zero / odd.
NONZERO, EVENODD = pyclipper.PFT_NONZERO, pyclipper.PFT_EVENODD

_CLIP_TYPE = {
    UNION: pyclipper.CT_UNION,
    DIFFERENCE: pyclipper.CT_DIFFERENCE,
    INTERSECTION: pyclipper.CT_INTERSECTION,
}

R = TypeVar("R", bound="Region")


# -- areas and ring arrays -----------------------------------------------------------
def spans(lengths) -> list[tuple[int, int]]:
    """(start, stop) of consecutive pieces with these lengths."""
    ends = list(accumulate(map(int, lengths)))  # a few pieces: faster than np.cumsum
    return list(zip([0, *ends[:-1]], ends, strict=True)) if ends else []


def stack(rings: Sequence) -> tuple[np.ndarray, np.ndarray]:
    """Rings (float arrays or integer Clipper paths) stacked into one (n, 2) float64
    array, and their lengths."""
    counts = np.fromiter(map(len, rings), np.int64, len(rings))
    if not len(rings):
        return np.zeros((0, 2)), counts
    if isinstance(rings[0], np.ndarray):
        return np.concatenate(rings).astype(np.float64, copy=False)[:, :2], counts
    flat = chain.from_iterable(chain.from_iterable(rings))
    n = 2 * int(counts.sum())
    if not n:
        return np.zeros((0, 2)), counts
    if isinstance(next(r for r in rings if len(r))[0][0], int):  # int64, then float: faster
        return np.fromiter(flat, np.int64, n).astype(np.float64).reshape(-1, 2), counts
    return np.fromiter(flat, np.float64, n).reshape(-1, 2), counts


def ring_arrays(rings: Sequence) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(points, next_index, ring_start) of rings stacked into one (n, 2) array.

    ``points[next_index]`` is each point's successor along its (closed) ring.
    """
    pts, counts = stack(rings)
    start = np.cumsum(counts) - counts
    nxt = np.arange(1, len(pts) + 1)
    nxt[start + counts - 1] = start
    return pts, nxt, start


def signed_areas(rings: Sequence) -> np.ndarray:
    """Shoelace area of every ring (positive when counter-clockwise), in one pass.

    Rings are (n, 2) arrays or integer Clipper paths. On integers the result is exact
    (Clipper's own ``Area``) while the products and partial sums stay below 2**53;
    coordinates within ±67 mm at 1 nm, or ±670 mm at 10 nm, keep the products exact.
    """
    if not len(rings):
        return np.zeros(0)
    pts, nxt, start = ring_arrays(rings)
    return shoelace(pts, pts.take(nxt, axis=0), start)


def shoelace(pts: np.ndarray, nxt: np.ndarray, start: np.ndarray) -> np.ndarray:
    """Signed areas of stacked rings: ``nxt`` holds each point's successor, ``start`` each
    ring's first index (``ring_arrays``)."""
    return 0.5 * np.add.reduceat(pts[:, 0] * nxt[:, 1] - pts[:, 1] * nxt[:, 0], start)


def signed_area(ring) -> float:
    """Shoelace area of one (n, 2) ring: positive when counter-clockwise."""
    return float(signed_areas([np.asarray(ring, dtype=np.float64)])[0])


def simplify(rings: Sequence[np.ndarray], tolerance: float) -> tuple[list, list, np.ndarray]:
    """Douglas-Peucker of every ring at once (GEOS, topology not preserved): (the simplified
    rings, whether each kept 3 or more points, the same as shapely LinearRings).

    Each point moves at most ``tolerance``; a ring's orientation and first point stay.
    """
    import shapely

    if not len(rings):
        return [], [], np.empty(0, object)
    counts = [len(r) for r in rings]
    which = np.repeat(np.arange(len(rings)), counts)
    loops = shapely.linearrings(np.concatenate(rings)[:, :2], indices=which)
    simple = shapely.simplify(loops, tolerance, preserve_topology=False)
    n = shapely.get_num_coordinates(simple)
    xy = shapely.get_coordinates(simple)
    return [xy[a : b - 1] for a, b in spans(n)], (n >= 4).tolist(), simple  # closing point off


def simplify_rings(rings: Sequence[np.ndarray], tolerance: float) -> list[np.ndarray]:
    """``simplify``'s rings, without those that collapsed."""
    simple, kept, _ = simplify(rings, tolerance)
    return [r for r, k in zip(simple, kept, strict=True) if k]


# -- float rings <-> integer paths ---------------------------------------------------
def to_paths(rings: Iterable[np.ndarray], scale: float = SCALE) -> list:
    """Float rings (mm) as Clipper integer paths, one rounding pass for all; rings of fewer
    than 3 points are dropped. A point beyond ±MAX_COORD is a ModelError (Clipper would
    abort the process)."""
    return on_grid(rings, scale, False)[0]


def on_grid(
    rings: Iterable[np.ndarray], scale: float = SCALE, mm: bool = True
) -> tuple[list, list[np.ndarray]]:
    """(``to_paths`` of the rings, and with ``mm`` the same points in mm: what ``to_rings``
    of those paths gives, without reading the integers back)."""
    rings = [a for a in (np.asarray(r, dtype=np.float64)[:, :2] for r in rings) if len(a) >= 3]
    if not rings:
        return [], []
    pts = np.concatenate(rings)
    if not np.abs(pts).max() <= MAX_COORD:
        bad = pts[np.argmax(np.abs(pts).max(axis=1))].tolist()
        raise ModelError(
            f"section point {bad} is outside ±{MAX_COORD:g} mm; scale or move the model"
        )
    grid = np.rint(pts * scale)
    flat = grid.astype(np.int64).tolist()
    bounds = spans([len(r) for r in rings])
    paths = [flat[a:b] for a, b in bounds]
    if not mm:
        return paths, []
    grid /= scale  # an integer below 2**53 is exact as a float: the same division as to_rings
    return paths, [grid[a:b] for a, b in bounds]


def to_rings(paths: Sequence, scale: float = SCALE) -> list[np.ndarray]:
    """Integer paths as (n, 2) float rings in mm, in one conversion."""
    pts, counts = stack(paths)
    pts = pts / scale
    return [pts[a:b] for a, b in spans(counts)]


# -- one Clipper operation -------------------------------------------------------------
def _add(pc: pyclipper.Pyclipper, paths: list, kind: int) -> bool:
    """Add closed paths; degenerate ones (fewer than 3 distinct points) are skipped."""
    paths = [p for p in paths if len(p) >= 3]
    if not paths:
        return False
    try:
        pc.AddPaths(paths, kind, True)
    except pyclipper.ClipperException:  # every path was degenerate
        return False
    return True


def clip(
    subject: list,
    clip: list,
    op: int,
    tree: bool = False,
    fill: int = NONZERO,
    strict: bool = True,
):
    """``subject`` op ``clip`` on raw integer paths, ``fill`` rule on both operands.

    Returns a list of integer paths (a normalised set), or with ``tree`` a pyclipper
    PolyTree (None if empty; ``StrictlySimple`` unless ``strict`` is false). ∅ ∪ P is P
    normalised.
    """
    pc = pyclipper.Pyclipper()
    has_subject = _add(pc, subject, pyclipper.PT_SUBJECT)
    has_clip = _add(pc, clip, pyclipper.PT_CLIP)
    if op == UNION and has_clip and not has_subject:
        pc.Clear()
        has_subject = _add(pc, clip, pyclipper.PT_SUBJECT)
    if not has_subject:
        return None if tree else []
    if tree:
        pc.StrictlySimple = strict
        return pc.Execute2(_CLIP_TYPE[op], fill, fill)
    return pc.Execute(_CLIP_TYPE[op], fill, fill)


def tree_rings(tree) -> tuple[list[list], list[int], list[int]]:
    """The ExPolygons of a PolyTree, breadth first (parents before children): per
    ExPolygon its [outer, *holes] integer paths, its depth and its parent's index (-1)."""
    groups: list[list] = []
    depth: list[int] = []
    parent: list[int] = []
    level = [(node, 0, -1) for node in tree.Childs] if tree is not None else []
    while level:
        nxt_level = []
        for node, d, par in level:
            groups.append([node.Contour, *(h.Contour for h in node.Childs)])
            depth.append(d)
            parent.append(par)
            me = len(groups) - 1
            nxt_level.extend((isl, d + 1, me) for h in node.Childs for isl in h.Childs)
        level = nxt_level
    return groups, depth, parent


# -- Regions ----------------------------------------------------------------------------
class Region(list):
    """A normalised set of integer rings on the grid ``scale`` (units per mm): outer rings
    counter-clockwise, holes clockwise, no overlaps — a pyclipper result.

    A list of Clipper paths, so pyclipper reads it directly; every kernel operation
    returns the type of its first operand. ``polygons`` is built once for the rings it
    holds (a layer's fill region is asked for it by the skins and by the infill).
    """

    __slots__ = ("_shapes",)  # (the rings, their polygons): see ``polygons``
    scale: ClassVar[float] = SCALE

    def __getstate__(self) -> None:
        return None  # the rings only (pickle and copy): the polygons are rebuilt if asked

    @classmethod
    def from_rings(cls: type[R], rings: Iterable[np.ndarray], fill: int = NONZERO) -> R:
        """Any float rings (mm) as a Region: their union under ``fill``."""
        return cls(clip(to_paths(rings, cls.scale), [], UNION, fill=fill))

    @classmethod
    def from_shapely(cls: type[R], geom) -> R:
        """A shapely (Multi)Polygon or collection as a Region (its rings read even-odd)."""
        import shapely

        rings = []
        for poly in shapely.get_parts(geom):
            if poly.geom_type == "Polygon" and not poly.is_empty:
                rings += [np.asarray(r.coords)[:-1, :2] for r in (poly.exterior, *poly.interiors)]
        return cls.from_rings(rings, EVENODD)

    @property
    def area(self) -> float:
        """Area in mm² (holes count negative)."""
        return sum(map(pyclipper.Area, self)) / self.scale**2

    def ring_areas(self) -> np.ndarray:
        """Signed area of each ring in grid units² (positive: an outer ring).

        Clipper's own shoelace on the integers: ``signed_areas`` would first copy the
        Python lists into an array, which costs eight times more.
        """
        return np.fromiter(map(pyclipper.Area, self), np.float64, len(self))

    def stacked(self) -> tuple[np.ndarray, np.ndarray]:
        """Every ring stacked into one (n, 2) float array in mm, and their lengths."""
        pts, counts = stack(self)
        return pts / self.scale, counts

    def rings(self) -> list[np.ndarray]:
        """Every ring as an (n, 2) float array in mm."""
        return to_rings(self, self.scale)

    def islands(self: R) -> list[R]:
        """The Region split into islands: each an outer ring followed by its holes."""
        if not self:
            return []
        pc = pyclipper.Pyclipper()
        pc.AddPaths(self, pyclipper.PT_SUBJECT, True)
        tree = pc.Execute2(pyclipper.CT_UNION, NONZERO, NONZERO)
        out = []
        todo = list(tree.Childs)
        while todo:
            node = todo.pop()
            out.append(type(self)([node.Contour, *(h.Contour for h in node.Childs)]))
            for h in node.Childs:
                todo.extend(h.Childs)
        return out

    def polygons(self) -> np.ndarray:
        """The islands as a read-only array of shapely polygons (one outer ring: no Clipper
        call), built once while the Region holds the same ring objects."""
        memo = getattr(self, "_shapes", None)
        if memo is not None and len(memo[0]) == len(self) and all(map(is_, memo[0], self)):
            return memo[1]
        polys = self._polygons()
        polys.flags.writeable = False
        self._shapes = (tuple(self), polys)
        return polys

    def _polygons(self) -> np.ndarray:
        import shapely

        if not self:
            return np.empty(0, object)
        outer = np.flatnonzero(self.ring_areas() >= 0).tolist()
        if len(outer) == 1:
            k = outer[0]
            groups = [[self[k], *self[:k], *self[k + 1 :]]]
        else:
            groups = self.islands()
        pts, counts = stack([r for g in groups for r in g])
        ring = np.repeat(np.arange(len(counts)), counts)
        island = np.repeat(np.arange(len(groups)), [len(g) for g in groups])
        return shapely.polygons(shapely.linearrings(pts / self.scale, indices=ring), indices=island)

    def section(self, z: float, index: int = 0):
        """The Region as a Section at height z."""
        from lipro_core.section import Section

        return Section.from_rings(self.rings(), z, index)


def boolean(subject: R, other: Region, op: int) -> R:
    """``subject`` op ``other`` for op in UNION, DIFFERENCE, INTERSECTION (non-zero)."""
    if not subject:
        if op != UNION or isinstance(other, type(subject)):
            return other if op == UNION else type(subject)()
        return type(subject)(other)
    if not other:
        return subject if op != INTERSECTION else type(subject)()
    if getattr(other, "scale", subject.scale) != subject.scale:
        raise ValueError(f"boolean: Regions on grids {subject.scale:g} and {other.scale:g}")
    return type(subject)(clip(subject, other, op))


def intersect_all(regions: Sequence[R]) -> R:
    """The intersection of several Regions (empty as soon as one is, or for none)."""
    if not regions:
        return Region()
    out = regions[0]
    for r in regions[1:]:
        if not out:
            break
        out = boolean(out, r, INTERSECTION)
    return out


def offset(region: R, delta: float) -> R:
    """Grow (delta > 0) or shrink (delta < 0) a Region by ``delta`` mm, mitred corners."""
    if not region:
        return type(region)()
    pco = pyclipper.PyclipperOffset(MITER_LIMIT)
    pco.AddPaths(region, pyclipper.JT_MITER, pyclipper.ET_CLOSEDPOLYGON)
    return type(region)(pco.Execute(delta * region.scale))


def opening(region: R, radius: float) -> R:
    """The Region without the parts thinner than 2·radius (erode, then dilate)."""
    return offset(offset(region, -radius), radius) if region else type(region)()


def clip_lines(lines: Sequence[np.ndarray], region: Region) -> list[np.ndarray]:
    """The parts of open polylines (each (n, 2) in mm) inside ``region`` (non-zero).

    Clipper's open-path intersection on the region's grid; each part keeps the
    direction of the polyline it came from, in no particular order.
    """
    lines = [p for p in lines if len(p) >= 2]
    if not lines or not region:
        return []
    pts = np.concatenate([np.asarray(p, dtype=np.float64)[:, :2] for p in lines])
    flat = np.rint(pts * region.scale).astype(np.int64).tolist()
    pc = pyclipper.Pyclipper()
    pc.AddPaths([flat[a:b] for a, b in spans([len(p) for p in lines])], pyclipper.PT_SUBJECT, False)
    pc.AddPaths(region, pyclipper.PT_CLIP, True)
    tree = pc.Execute2(pyclipper.CT_INTERSECTION, NONZERO, NONZERO)
    return [p for p in to_rings(pyclipper.OpenPathsFromPolyTree(tree), region.scale) if len(p) >= 2]
