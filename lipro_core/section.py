"""Cross-sections straight from the component meshes (paper, section III.B).

``dissect(mesh, z)`` cuts one mesh with the plane z; ``modify(C, P, op)``
applies one Boolean operation; ``xsect(PL, OL, z)`` is Algorithm 1.
The result is a Section: a tree of ExPolygons (outer contour + holes).

Robustness rules (see docs/slicing.md):

* A vertex with ``z >= h - eps`` counts as *above* the plane (symbolic
  perturbation: the cut is really taken at ``h - 0``), so every crossed edge
  has one vertex strictly below and one above; on-plane vertices, in-plane
  edges and horizontal faces need no special case and a face lying in the
  plane contributes nothing.
* Segments are chained by the id of the crossed mesh *edge* (its two vertex
  indices), never by comparing coordinates, so chaining is exact: there is no
  snapping tolerance in the plane (EPS only decides which side of the plane
  a vertex is on).
* Booleans run in pyclipper on integers: 1 unit = ``1e-6`` mm (``SCALE``),
  with the non-zero fill rule on both operands.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from itertools import chain

import numpy as np
import pyclipper

from lipro_core.errors import ModelError
from lipro_core.geometry.mesh import Mesh

#: Operation codes in OL (the paper's Ψ, plus intersection).
UNION, DIFFERENCE, INTERSECTION = 1, -1, 2
OPS = {UNION: "union", DIFFERENCE: "difference", INTERSECTION: "intersection"}

#: Clipper integer units per millimetre (1 unit = 1 nm).
SCALE = 1e6
#: Largest |x| or |y| a section may have (mm); Clipper's limit is ~4.6e12 mm.
MAX_COORD = 1e9
#: Vertices this close below the plane count as on it (mm).
EPS = 1e-9
#: Polygons smaller than this (mm²) left over by a repair are dropped.
_SPECK = 1e-9
#: A component's cut is simplified this tightly (mm) before the Booleans: runs of
#: mesh vertices on one straight line (split edges) collapse; nothing visible moves.
SIMPLIFY = 1e-4

_CLIP_TYPE = {
    UNION: pyclipper.CT_UNION,
    DIFFERENCE: pyclipper.CT_DIFFERENCE,
    INTERSECTION: pyclipper.CT_INTERSECTION,
}
_NZ = pyclipper.PFT_NONZERO


class OpenMeshWarning(UserWarning):
    """A mesh cut left open chains (the mesh has holes); they were dropped."""


@dataclass(frozen=True, eq=False)
class ExPolygon:
    """An outer contour with its holes (Slic3r's ExPolygon).

    ``contour`` is an (n, 2) array, counter-clockwise; each hole an (k, 2)
    array, clockwise. Rings are not repeated-closed (last != first).
    """

    contour: np.ndarray
    holes: tuple[np.ndarray, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "contour", _ring(self.contour))
        object.__setattr__(self, "holes", tuple(_ring(h) for h in self.holes))

    @property
    def area(self) -> float:
        return ring_area(self.contour) + sum(ring_area(h) for h in self.holes)

    def to_shapely(self):
        from shapely.geometry import Polygon

        return Polygon(self.contour, self.holes)


@dataclass(frozen=True, eq=False)
class Section:
    """The cross-section of a model at one layer.

    ``expolygons`` are disjoint; an island inside a hole is an ExPolygon of its
    own, and ``depth[i]`` says how deep it sits (0 = outermost, 1 = an island
    in a hole of a depth-0 part, ...), ``parent[i]`` is the index of the
    ExPolygon whose hole holds it (-1 for a root), so the section is a tree of
    any depth. Parents come before their children.
    """

    z: float
    index: int
    expolygons: tuple[ExPolygon, ...] = ()
    depth: tuple[int, ...] = field(default=())
    parent: tuple[int, ...] = field(default=())

    def __post_init__(self) -> None:
        n = len(self.expolygons)
        object.__setattr__(self, "expolygons", tuple(self.expolygons))
        object.__setattr__(self, "depth", tuple(self.depth) or (0,) * n)
        object.__setattr__(self, "parent", tuple(self.parent) or (-1,) * n)
        if not len(self.depth) == len(self.parent) == n:
            raise ValueError(f"Section: {n} expolygons need {n} depth and parent entries")

    @property
    def area(self) -> float:
        """Filled area in mm²."""
        return float(sum(e.area for e in self.expolygons))

    @property
    def is_empty(self) -> bool:
        return not self.expolygons

    @property
    def bounds(self) -> np.ndarray:
        """[[xmin, ymin], [xmax, ymax]]; zeros for an empty section."""
        if not self.expolygons:
            return np.zeros((2, 2))
        pts = np.concatenate([e.contour for e in self.expolygons])
        return np.array([pts.min(axis=0), pts.max(axis=0)])

    def rings(self) -> list[np.ndarray]:
        """All contours and holes, oriented (CCW outer, CW holes)."""
        return [r for e in self.expolygons for r in (e.contour, *e.holes)]

    def to_shapely(self):
        """A shapely MultiPolygon (empty if the section is)."""
        from shapely.geometry import MultiPolygon

        return MultiPolygon([e.to_shapely() for e in self.expolygons])

    @classmethod
    def from_shapely(cls, geom, z: float, index: int = 0) -> Section:
        """Build a Section from a shapely (Multi)Polygon or GeometryCollection."""
        import shapely

        rings = []
        for poly in shapely.get_parts(geom):
            if poly.geom_type != "Polygon" or poly.is_empty:
                continue
            rings.append(np.asarray(poly.exterior.coords)[:-1, :2])
            rings.extend(np.asarray(i.coords)[:-1, :2] for i in poly.interiors)
        # a shapely polygon's rings are read even-odd (holes may have any orientation)
        return cls.from_rings(rings, z, index, fill=pyclipper.PFT_EVENODD)

    @classmethod
    def from_rings(
        cls,
        rings: Iterable[np.ndarray],
        z: float,
        index: int = 0,
        fill: int = pyclipper.PFT_NONZERO,
    ) -> Section:
        """The union of rings (non-zero fill unless told otherwise) as a Section."""
        return _tree_section(_clip(_paths(rings), [], UNION, tree=True, fill=fill), z, index)


def _ring(r) -> np.ndarray:
    a = np.asarray(r, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 2:
        raise ValueError(f"a ring must be an (n, 2) array, got shape {a.shape}")
    return a


# -- dissect ------------------------------------------------------------------
def ring_area(ring: np.ndarray) -> float:
    """Signed shoelace area (positive for counter-clockwise)."""
    x, y = ring[:, 0], ring[:, 1]
    x1, y1 = np.concatenate((x[1:], x[:1])), np.concatenate((y[1:], y[:1]))  # np.roll(., -1)
    return 0.5 * float(np.dot(x, y1) - np.dot(x1, y))


def dissect(mesh, z: float) -> list[np.ndarray]:
    """C := dissect(s, z): the closed rings where the plane z cuts a mesh (eq. 6).

    Rings are (n, 2) arrays oriented as the mesh is: an outward mesh gives
    counter-clockwise outer contours and clockwise holes. ``mesh`` is a Mesh
    (anything with ``vertices`` and ``faces``) or an (N, 3, 3) triangle soup.
    Open chains (a mesh with holes) are dropped with an OpenMeshWarning,
    never an exception.
    """
    if not hasattr(mesh, "faces"):  # the paper's triangle soup, (N, 3, 3)
        mesh = Mesh.from_triangles(mesh)
    rings, n_open = cut(mesh.vertices, mesh.faces, float(z))
    if n_open:
        warnings.warn(
            f"the mesh is open at z={float(z):g}: {n_open} chain(s) of the cut do not close "
            "and were dropped",
            OpenMeshWarning,
            stacklevel=2,
        )
    return rings


def cut(
    vertices: np.ndarray, faces: np.ndarray, h: float, eps: float = EPS
) -> tuple[list[np.ndarray], int]:
    """Vectorised plane cut of the triangles ``faces``: (closed rings, open chain count)."""
    rings, _, open_seg, _ = _cut(vertices, faces, h, eps)
    return rings, len(open_seg)


def cut_labelled(
    vertices: np.ndarray, faces: np.ndarray, labels: np.ndarray, h: float, eps: float = EPS
) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """``cut`` of several meshes at once: (rings, label of each ring, label of each open chain).

    ``faces`` index one shared ``vertices`` array (each mesh's faces offset by its first
    vertex), ``labels[i]`` names the mesh of face i. Edge ids never mix meshes, so every
    ring lies in one mesh and the rings of each mesh are those ``cut`` gives for it alone,
    in the same order.
    """
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    labels = np.asarray(labels)
    rings, ring_seg, open_seg, seg_face = _cut(vertices, faces, h, eps)
    return rings, labels[seg_face[ring_seg]], labels[seg_face[open_seg]]


def _edge_tables() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """For each above-pattern ``a0 + 2 a1 + 4 a2`` of a triangle's vertices: the first edge j
    (v_j -> v_j+1) leaving the upper side, its end vertex, and the same for the edge entering it.
    """
    down, up = np.zeros(8, np.int64), np.zeros(8, np.int64)
    for code in range(1, 7):
        a = [(code >> j) & 1 for j in range(3)]
        down[code] = next(j for j in range(3) if a[j] and not a[(j + 1) % 3])
        up[code] = next(j for j in range(3) if not a[j] and a[(j + 1) % 3])
    return down, (down + 1) % 3, up, (up + 1) % 3


_DOWN, _DOWN_END, _UP, _UP_END = _edge_tables()


def _cut(vertices, faces, h: float, eps: float):
    """The crossed triangles' segments, chained.

    Returns (rings, first segment of each ring, one segment of each open chain,
    the face index of each segment).
    """
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    none = np.zeros(0, dtype=np.int64)
    if not len(faces):
        return [], none, none, none
    zv = vertices[:, 2]
    above = zv[faces] >= h - eps  # (m, 3)
    code = np.packbits(above, axis=1, bitorder="little")[:, 0]  # a0 + 2 a1 + 4 a2
    crossed = np.flatnonzero((code != 0) & (code != 7))
    if not len(crossed):
        return [], none, none, none
    c = code[crossed]
    base = 3 * crossed
    flat = faces.ravel()
    # the segment starts on the edge leaving the upper side and ends on the one entering it
    hi_s, lo_s = flat[base + _DOWN[c]], flat[base + _DOWN_END[c]]
    lo_e, hi_e = flat[base + _UP[c]], flat[base + _UP_END[c]]
    nv = len(vertices)
    start = np.minimum(hi_s, lo_s) * nv + np.maximum(hi_s, lo_s)
    end = np.minimum(hi_e, lo_e) * nv + np.maximum(hi_e, lo_e)
    # the start point of each segment, on the crossed edge lo_s -> hi_s
    z_lo, z_hi = zv[lo_s], zv[hi_s]
    t = np.clip((h - z_lo) / (z_hi - z_lo), 0.0, 1.0)[:, None]
    # take(): numpy's fancy indexing of 2-D arrays is several times slower
    xy_lo = vertices.take(lo_s, axis=0)[:, :2]
    pts = xy_lo + t * (vertices.take(hi_s, axis=0)[:, :2] - xy_lo)
    return (*_link(start, end, pts), crossed)


def _chain(start: np.ndarray, end: np.ndarray, pts: np.ndarray) -> tuple[list[np.ndarray], int]:
    """Link segment i to the segment that starts on the edge where i ends: (rings, open count)."""
    rings, _, open_seg = _link(start, end, pts)
    return rings, len(open_seg)


def _link(start: np.ndarray, end: np.ndarray, pts: np.ndarray):
    """Chain segments into rings: (rings, first segment of each ring, one segment per open chain).

    Edges shared by more than two crossing triangles (non-manifold meshes) are
    paired in order, so every segment has at most one predecessor. Chains are
    ordered by pointer jumping (O(n log n), no per-segment Python loop).
    """
    n = len(start)
    idx = np.arange(n)
    nxt = _successors(start, end)

    steps = max(1, n.bit_length())
    term = nxt < 0
    p = np.where(term, idx, nxt)
    lowest = idx.copy()
    for _ in range(steps):  # min index over each node's 2**steps successors
        lowest = np.minimum(lowest, lowest[p])
        p = p[p]
    on_cycle = ~term[p]
    cut_here = on_cycle & (nxt == lowest)  # the predecessor of each cycle's head
    nxt[cut_here] = -1
    term = nxt < 0
    p = np.where(term, idx, nxt)
    dist = (~term).astype(np.int64)
    for _ in range(steps):  # list ranking: distance to the chain's last segment
        dist = dist + dist[p]
        p = p[p]
    order = np.lexsort((-dist, p))
    last = p[order]
    new_chain = np.empty(n, dtype=bool)
    new_chain[0] = True
    np.not_equal(last[1:], last[:-1], out=new_chain[1:])
    b0 = np.flatnonzero(new_chain)  # first position of each chain
    b1 = np.append(b0[1:], n)
    closed = cut_here[last[b0]]
    # drop points repeated by on-plane vertices: equal to their cyclic predecessor
    ordered = np.ascontiguousarray(pts.take(order, axis=0), dtype=np.float64)
    prev = np.arange(-1, n - 1)
    prev[b0] = b1 - 1
    as_complex = ordered.view(np.complex128).ravel()  # x == x' and y == y' in one compare
    keep = as_complex != as_complex[prev]
    chain_of = np.cumsum(new_chain) - 1
    size = np.bincount(chain_of[keep], minlength=len(b0))
    good = closed & (b1 - b0 >= 3) & (size >= 3)
    pts_kept = ordered.compress(keep & good[chain_of], axis=0)
    rings = [pts_kept[i:j] for i, j in _spans(size[good])]
    return rings, order[b0[good]], order[b0[~closed]]


def _successors(start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """nxt[i]: the segment starting on the edge where segment i ends (-1 for none).

    The k-th segment (in index order) ending on an edge is paired with the k-th one
    starting on it. When the start edges are all different and no two segments would
    get the same successor (every manifold mesh), one sort does it.
    """
    n = len(start)
    s_order = np.argsort(start)
    s_sorted = start[s_order]
    if not np.any(s_sorted[1:] == s_sorted[:-1]):
        pos = np.minimum(np.searchsorted(s_sorted, end), n - 1)
        nxt = np.where(s_sorted[pos] == end, s_order[pos], -1)
        if not np.any(np.bincount(nxt + 1, minlength=2)[1:] > 1):
            return nxt
    idx = np.arange(n)
    s_order = np.argsort(start, kind="stable")
    s_sorted = start[s_order]
    e_order = np.argsort(end, kind="stable")
    e_sorted = end[e_order]
    rank = np.empty(n, dtype=np.int64)
    rank[e_order] = idx - np.searchsorted(e_sorted, e_sorted, "left")
    pos = np.searchsorted(s_sorted, end, "left") + rank
    ok = pos < n
    ok[ok] = s_sorted[pos[ok]] == end[ok]
    nxt = np.full(n, -1, dtype=np.int64)
    nxt[ok] = s_order[pos[ok]]
    return nxt


# -- Booleans -------------------------------------------------------------------
def _to_int(ring: np.ndarray) -> np.ndarray:
    r = np.asarray(ring, dtype=np.float64)[:, :2]
    if len(r) and not np.abs(r).max() <= MAX_COORD:  # Clipper aborts the process beyond
        bad = r[np.argmax(np.abs(r).max(axis=1))].tolist()
        raise ModelError(
            f"section point {bad} is outside ±{MAX_COORD:g} mm; scale or move the model"
        )
    return np.round(r * SCALE).astype(np.int64)


def _paths(rings: Iterable[np.ndarray]) -> list[list[list[int]]]:
    """Rings as Clipper integer paths: nested lists, which pyclipper reads ~3x faster
    than numpy arrays (it indexes every point). One rounding pass for all rings."""
    rings = [np.asarray(r, dtype=np.float64)[:, :2] for r in rings]
    if not rings:
        return []
    flat = _to_int(np.concatenate(rings)).tolist()
    return [flat[a:b] for a, b in _spans([len(r) for r in rings])]


def _spans(lengths) -> list[tuple[int, int]]:
    """(start, stop) of consecutive pieces with these lengths."""
    ends = np.cumsum(lengths, dtype=np.int64).tolist()
    return list(zip([0, *ends[:-1]], ends, strict=True)) if ends else []


def _clip(
    subject: list, clip: list, op: int, tree: bool = False, fill: int = _NZ, strict: bool = True
):
    """One pyclipper operation, non-zero fill on both operands by default.

    Returns a list of integer paths, or a PolyTree (None if empty) with ``tree``
    (``StrictlySimple`` unless ``strict`` is false).
    """
    pc = pyclipper.Pyclipper()
    has_subject = _add(pc, subject, pyclipper.PT_SUBJECT)
    has_clip = _add(pc, clip, pyclipper.PT_CLIP)
    if op == UNION and has_clip and not has_subject:  # ∅ ∪ P = P
        pc.Clear()
        has_subject = _add(pc, clip, pyclipper.PT_SUBJECT)
    if not has_subject:
        return None if tree else []
    if tree:  # the final result: no self-touching rings (shapely-valid)
        pc.StrictlySimple = strict
        return pc.Execute2(_CLIP_TYPE[op], fill, fill)
    return pc.Execute(_CLIP_TYPE[op], fill, fill)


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


def _rings_of(obj) -> list[np.ndarray]:
    """A Section, ExPolygon, ring, or sequence of those, as a list of rings."""
    if isinstance(obj, Section):
        return obj.rings()
    if isinstance(obj, ExPolygon):
        return [obj.contour, *obj.holes]
    if isinstance(obj, np.ndarray) and obj.ndim == 2:
        return [obj]
    out: list[np.ndarray] = []
    for item in obj:
        if isinstance(item, (Section, ExPolygon)):
            out.extend(_rings_of(item))
        else:
            a = np.asarray(item, dtype=np.float64)
            if a.ndim == 2:
                out.append(a)
            else:
                out.extend(_rings_of(list(a)))
    return out


def _check_op(op, where: str) -> int:
    if op not in OPS or isinstance(op, bool):
        valid = ", ".join(f"{k} ({v})" for k, v in OPS.items())
        raise ModelError(f"{where}: operation {op!r} is not allowed; use {valid}")
    return int(op)


def modify(C, P, op: int) -> list[np.ndarray]:
    """C' := modify(C, P, ψ): apply the Boolean ψ of polygon(s) P to section C (eq. 7–10).

    C and P may be rings, lists of rings, ExPolygons or Sections; both are read
    with the non-zero rule. Returns the oriented rings of the result (CCW
    outer, CW holes). Polygons of C that miss P pass through unchanged, as in
    eq. 9–10 (Clipper does this selection itself).
    """
    op = _check_op(op, "modify")
    res = _clip(_paths(_rings_of(C)), _paths(_rings_of(P)), op)
    return [np.asarray(r, dtype=np.float64) / SCALE for r in res]


def combine(cuts: Iterable[tuple[list[np.ndarray], int]], z: float, index: int = 0) -> Section:
    """Algorithm 1 on already-dissected components: ``cuts`` is ``(rings, op)`` in PL order.

    Each component's rings are applied as one polygon set (non-zero), not
    ring by ring, so a hollow component's hole ring is never mistaken for a
    solid. The last operation builds the PolyTree directly.

    Runs of consecutive unions, and of consecutive differences, go into one
    Clipper call each, and a union run shares its call with the difference or
    intersection after it. This is exactly Algorithm 1: let w_A(p) be the
    winding number of component A's rings around p; Algorithm 1 reads A as
    NZ(A) = {w_A != 0}. ``_normalised(A)`` (a Clipper union of A alone) has
    w = 1 on NZ(A) and 0 elsewhere (outer contours +1, holes -1 inside them,
    no overlaps), so for normalised sets sum(w) != 0 exactly where some w != 0:
    NZ(norm A + norm B + ...) = NZ(A) ∪ NZ(B) ∪ ..., which is the union run,
    and (Q - A) - B = Q - (A ∪ B) for a difference run. Components are only
    normalised when two or more share an operand (a lone operand is read
    non-zero by Clipper itself); Clipper's own output is normalised already,
    and so is a component cut to one simple counter-clockwise ring (w is 1
    inside it, 0 outside), the common case, which one GEOS call finds for all.
    A raw self-overlapping or inside-out component therefore never has its
    winding numbers added to another's (tests/test_section_batching.py).
    """
    steps = _component_paths(cuts)
    if not steps:
        return Section(float(z), int(index))
    subject: list[tuple[list, bool]] = []  # operands of the pending union: (paths, normalised)
    i, n = 0, len(steps)
    while i < n:
        op = UNION if i == 0 else steps[i][1]
        j = i + 1
        while j < n and steps[j][1] == op:
            j += 1
        run = [(paths, normal) for paths, _, normal in steps[i:j]]
        last = j == n
        if op == UNION:
            subject.extend(run)
            if last:
                return _last(_merged(subject), [], UNION, z, index)
        else:
            q = _merged(subject)
            clips = [_merged(run)] if op == DIFFERENCE else [paths for paths, _ in run]
            for paths in clips[:-1]:  # intersections one by one: Q ∩ A ∩ B has no one-call form
                q = _clip(q, paths, op)
            if last:
                return _last(q, clips[-1], op, z, index)
            subject = [(_clip(q, clips[-1], op), True)]
        i = j
    raise AssertionError("unreachable: the last run returns")


def simplify_rings(rings: Sequence[np.ndarray], tolerance: float = SIMPLIFY) -> list[np.ndarray]:
    """Douglas-Peucker of every ring at once (GEOS); rings that collapse are dropped.

    Each point moves at most ``tolerance``; a ring's orientation and first point stay.
    """
    simple, kept, _ = _simplified(rings, tolerance)
    return [r for r, k in zip(simple, kept, strict=True) if k]


def _simplified(rings: Sequence[np.ndarray], tolerance: float) -> tuple[list, list, np.ndarray]:
    """(every ring simplified, whether it kept 3 or more points, the simplified rings as
    shapely LinearRings), in one GEOS call."""
    import shapely

    if not len(rings):
        return [], [], np.empty(0, object)
    counts = [len(r) for r in rings]
    which = np.repeat(np.arange(len(rings)), counts)
    loops = shapely.linearrings(np.concatenate(rings)[:, :2], indices=which)
    simple = shapely.simplify(loops, tolerance, preserve_topology=False)
    n = shapely.get_num_coordinates(simple)
    xy = shapely.get_coordinates(simple)
    return [xy[a : b - 1] for a, b in _spans(n)], (n >= 4).tolist(), simple  # closing point off


def _component_paths(
    cuts: Iterable[tuple[list[np.ndarray], int]],
) -> list[tuple[list, int, bool]]:
    """(Clipper paths, op, normalised) of each component: its rings simplified and
    converted in one pass for all; normalised if they are one simple CCW ring."""
    import shapely

    cuts = [(list(rings), op) for rings, op in cuts]
    simple, kept, loops = _simplified([r for rings, _ in cuts for r in rings], SIMPLIFY)
    plain = (shapely.is_simple(loops) & shapely.is_ccw(loops)).tolist()
    flat = iter(_paths([r for r, k in zip(simple, kept, strict=True) if k]))
    out, at = [], 0
    for rings, op in cuts:
        mine = [at + i for i in range(len(rings)) if kept[at + i]]
        out.append(([next(flat) for _ in mine], op, len(mine) == 1 and plain[mine[0]]))
        at += len(rings)
    return out


def _merged(operands: list[tuple[list, bool]]) -> list:
    """One operand equal to the union of ``operands`` (each read non-zero on its own)."""
    operands = [(paths, norm) for paths, norm in operands if paths]
    if len(operands) == 1:
        return operands[0][0]
    return [p for paths, norm in operands for p in (paths if norm else _normalised(paths))]


def _normalised(paths: list) -> list:
    """The non-zero region of ``paths`` as oriented Clipper paths (winding 0 or 1)."""
    return _clip(paths, [], UNION)


def xsect(PL: Sequence, OL: Sequence[int], z: float, index: int = 0) -> Section:  # noqa: N803
    """C := xsect(S, Ψ, z): the model's cross-section at z (eq. 11, Algorithm 1).

    ``PL`` are meshes, ``OL`` their operations (1 union, -1 difference,
    2 intersection) applied in PL order; the first must be a union.
    """
    if len(PL) != len(OL):
        raise ModelError(f"xsect: PL has {len(PL)} meshes but OL has {len(OL)} operations")
    ops = [_check_op(op, f"xsect: OL[{i}]") for i, op in enumerate(OL)]
    if ops and ops[0] != UNION:
        raise ModelError(f"xsect: OL[0] is {ops[0]}, but the first component must be a union (1)")
    return combine(((dissect(m, z), op) for m, op in zip(PL, ops, strict=True)), z, index)


# -- PolyTree -> Section -----------------------------------------------------------
def _oriented(ring: np.ndarray, ccw: bool) -> np.ndarray:
    return ring if (ring_area(ring) > 0) == ccw else ring[::-1].copy()


def _last(subject: list, clip: list, op: int, z: float, index: int) -> Section:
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
    fast = _walk(_clip(subject, clip, op, tree=True, strict=False), z, index)
    if not _repeats_vertex(fast) and _is_valid(fast):
        return fast
    return _tree_section(_clip(subject, clip, op, tree=True), z, index)


def _repeats_vertex(sec: Section) -> bool:
    """Whether any two vertices of the Section's rings are equal."""
    rings = sec.rings()
    if not rings:
        return False
    pts = np.concatenate(rings)
    order = np.lexsort((pts[:, 1], pts[:, 0]))
    d = np.diff(pts[order], axis=0)
    return bool(np.any((d[:, 0] == 0) & (d[:, 1] == 0)))


def _tree_section(tree, z: float, index: int) -> Section:
    """The Section of a pyclipper PolyTree, made shapely-valid."""
    sec = _walk(tree, z, index)
    if _is_valid(sec):
        return sec
    # Clipper 1 now and then leaves two pieces sharing an edge, or a sub-unit
    # self-crossing; a second union pass usually merges them ...
    again = _walk(_clip(_paths(sec.rings()), [], UNION, tree=True), z, index)
    if _is_valid(again):
        return again
    return _from_valid_polygons(_make_valid(again), z, index)  # ... else GEOS repairs it


def _walk(tree, z: float, index: int) -> Section:
    """Outer nodes become ExPolygons with their hole children; holes' children go deeper."""
    groups: list[list] = []  # per ExPolygon: [outer contour, hole contours...] (Clipper lists)
    depth: list[int] = []
    parent: list[int] = []
    level = [(node, 0, -1) for node in tree.Childs] if tree is not None else []
    while level:  # breadth first, so parents precede children
        nxt_level = []
        for node, d, par in level:
            groups.append([node.Contour, *(h.Contour for h in node.Childs)])
            depth.append(d)
            parent.append(par)
            me = len(groups) - 1
            nxt_level.extend((isl, d + 1, me) for h in node.Childs for isl in h.Childs)
        level = nxt_level
    rings = iter(_float_rings([c for g in groups for c in g]))
    expolys = []
    for g in groups:
        outer = _oriented(next(rings), ccw=True)
        holes = tuple(_oriented(next(rings), ccw=False) for _ in g[1:])
        expolys.append(ExPolygon(outer, holes))
    return Section(float(z), int(index), tuple(expolys), tuple(depth), tuple(parent))


def _float_rings(paths: list) -> list[np.ndarray]:
    """Clipper paths (lists of [x, y] integers) as (n, 2) float rings in mm, in one pass."""
    lens = [len(p) for p in paths]
    total = sum(lens)
    flat = np.fromiter(chain.from_iterable(chain.from_iterable(paths)), np.int64, 2 * total)
    pts = flat.reshape(-1, 2) / SCALE
    return [pts[a:b] for a, b in _spans(lens)]


def _is_valid(sec: Section) -> bool:
    import shapely

    return not sec.expolygons or bool(shapely.is_valid(sec.to_shapely()))


def _make_valid(sec: Section) -> list:
    import shapely

    fixed = shapely.make_valid(sec.to_shapely(), method="structure", keep_collapsed=False)
    return [p for p in shapely.get_parts(fixed) if p.geom_type == "Polygon" and p.area > _SPECK]


def _from_valid_polygons(polys: list, z: float, index: int) -> Section:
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
