"""The plane cut of a mesh: ``dissect(mesh, z)``, its rings chained by mesh edge (eq. 6).

* A vertex with ``z >= h - eps`` counts as *above* the plane (symbolic
  perturbation: the cut is really taken at ``h - 0``), so every crossed edge
  has one vertex strictly below and one above; on-plane vertices, in-plane
  edges and horizontal faces need no special case and a face lying in the
  plane contributes nothing.
* Segments are chained by the id of the crossed mesh *edge* (its two vertex
  indices), never by comparing coordinates, so chaining is exact: there is no
  snapping tolerance in the plane (EPS only decides which side of the plane
  a vertex is on).
* Faces of shells whose winding is not trusted (``shells``, from
  ``lipro_core.geometry.shells.loose_shells``) are chained orientation-free and
  their loops oriented by nesting within their shell (docs/slicing.md).
"""

from __future__ import annotations

import warnings

import numpy as np

from lipro_core.geometry.mesh import Mesh
from lipro_core.geometry.polygons import signed_areas, spans

#: Vertices this close below the plane count as on it (mm).
EPS = 1e-9


class OpenMeshWarning(UserWarning):
    """A mesh cut left open chains (the mesh has holes); they were dropped."""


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
    vertices: np.ndarray,
    faces: np.ndarray,
    h: float,
    eps: float = EPS,
    shells: np.ndarray | None = None,
) -> tuple[list[np.ndarray], int]:
    """Vectorised plane cut of the triangles ``faces``: (closed rings, open chain count).

    ``shells`` (per face, ``lipro_core.geometry.shells.loose_shells``) names the faces whose
    winding is not trusted: those are cut orientation-free (``_loose``); None trusts all.
    """
    rings, _, open_seg, _ = _cut(vertices, faces, h, eps, shells)
    return rings, len(open_seg)


def cut_labelled(
    vertices: np.ndarray,
    faces: np.ndarray,
    labels: np.ndarray,
    h: float,
    eps: float = EPS,
    shells: np.ndarray | None = None,
) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """``cut`` of several meshes at once: (rings, label of each ring, label of each open chain).

    ``faces`` index one shared ``vertices`` array (each mesh's faces offset by its first
    vertex), ``labels[i]`` names the mesh of face i. Edge ids never mix meshes, so every
    ring lies in one mesh and the rings of each mesh are those ``cut`` gives for it alone,
    in the same order.
    """
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    labels = np.asarray(labels)
    rings, ring_seg, open_seg, seg_face = _cut(vertices, faces, h, eps, shells)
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


def _cut(vertices, faces, h: float, eps: float, shells=None):
    """The crossed triangles' segments, chained.

    Returns (rings, first segment of each ring, one segment of each open chain,
    the face index of each segment). Segments of faces with ``shells >= 0`` are
    chained orientation-free after the others (``_loose``).
    """
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    none = np.zeros(0, dtype=np.int64)
    if not len(faces):
        return [], none, none, none
    zv = vertices[:, 2]
    above = (zv[faces] >= h - eps).view(np.uint8)  # (m, 3), 0 or 1
    code = above[:, 0] | (above[:, 1] << 1) | (above[:, 2] << 2)  # a0 + 2 a1 + 4 a2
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
    loose = None if shells is None else np.asarray(shells)[crossed] >= 0
    if loose is None or not loose.any():
        return (*link(start, end, pts), crossed)
    tight, free = np.flatnonzero(~loose), np.flatnonzero(loose)
    rings, first, open_seg = link(start[tight], end[tight], pts[tight])
    # the end point of each loose segment, on the crossed edge lo_e -> hi_e
    lo_e, hi_e = lo_e[free], hi_e[free]
    t = np.clip((h - zv[lo_e]) / (zv[hi_e] - zv[lo_e]), 0.0, 1.0)[:, None]
    xy_lo = vertices.take(lo_e, axis=0)[:, :2]
    ends = xy_lo + t * (vertices.take(hi_e, axis=0)[:, :2] - xy_lo)
    more, first2, open2 = _loose(start[free], end[free], pts[free], ends)
    more = nested(more, np.asarray(shells)[crossed[free[first2]]])
    return (
        rings + more,
        np.concatenate([tight[first], free[first2]]),
        np.concatenate([tight[open_seg], free[open2]]),
        crossed,
    )


def _loose(start: np.ndarray, end: np.ndarray, pts: np.ndarray, ends: np.ndarray):
    """``link`` for segments whose direction means nothing (faces of untrusted winding).

    Each segment is taken both ways (half h < n runs start -> end, half h + n back), a
    half's successor is the other segment at the edge it arrives on (edges of more than
    two segments pair them in index order), and pointer jumping gives every directed
    chain one key: its lowest half on a cycle, its last half on an open chain. A loop is
    traversed once each way; every segment is turned to the direction of smaller key,
    which makes the loops consistent, and ``link`` chains them as usual.
    """
    n = len(start)
    node = np.concatenate([start, end])  # half k leaves node[k]
    order = np.argsort(node, kind="stable")
    s = node[order]
    first = np.ones(2 * n, dtype=bool)
    first[1:] = s[1:] != s[:-1]
    rank = np.arange(2 * n) - np.maximum.accumulate(np.where(first, np.arange(2 * n), 0))
    mate = np.where(rank % 2 == 0, np.arange(2 * n) + 1, np.arange(2 * n) - 1)
    ok = mate < 2 * n
    ok[ok] = s[mate[ok]] == s[ok]
    partner = np.full(2 * n, -1, dtype=np.int64)
    partner[order[ok]] = order[mate[ok]]
    twin = np.concatenate([np.arange(n, 2 * n), np.arange(n)])
    nxt = partner[twin]  # half h arrives where its twin leaves
    idx = np.arange(2 * n)
    term = nxt < 0
    p = np.where(term, idx, nxt)
    lowest = idx.copy()
    for _ in range(max(1, (2 * n).bit_length())):
        lowest = np.minimum(lowest, lowest[p])
        p = p[p]
    key = np.where(term[p], p + 2 * n, lowest)
    back = key[n:] < key[:n]
    return link(
        np.where(back, end, start), np.where(back, start, end), np.where(back[:, None], ends, pts)
    )


def nested(rings: list[np.ndarray], shell: np.ndarray) -> list[np.ndarray]:
    """``rings`` oriented by nesting within their shell: a ring inside an even number of
    the shell's other rings is counter-clockwise (an outer contour), inside an odd
    number clockwise (a hole)."""
    shell = np.asarray(shell)
    depth = np.zeros(len(rings), dtype=np.int64)
    for s in set(shell.tolist()):
        mine = np.flatnonzero(shell == s)
        if len(mine) < 2:
            continue
        probe = np.array([rings[i][0] for i in mine])
        for j in mine:  # only the probes in ring j's box can be inside it
            lo, hi = rings[j].min(axis=0), rings[j].max(axis=0)
            near = np.flatnonzero(np.all((probe >= lo) & (probe <= hi), axis=1) & (mine != j))
            if len(near):
                depth[mine[near]] += inside(probe[near], rings[j])
    ccw = signed_areas(rings) > 0 if rings else []
    return [
        r if c == (d % 2 == 0) else r[::-1].copy()
        for r, c, d in zip(rings, ccw, depth.tolist(), strict=True)
    ]


def inside(points: np.ndarray, ring: np.ndarray) -> np.ndarray:
    """Whether each point lies inside the closed ring (crossing number)."""
    a, b = ring, np.roll(ring, -1, axis=0)
    px, py = points[:, :1], points[:, 1:2]
    straddle = (a[:, 1] > py) != (b[:, 1] > py)
    with np.errstate(divide="ignore", invalid="ignore"):
        x = a[:, 0] + (py - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
    return (np.count_nonzero(straddle & (x > px), axis=1) % 2).astype(bool)


def link(start: np.ndarray, end: np.ndarray, pts: np.ndarray):
    """Chain segments into rings: (rings, first segment of each ring, one segment per open chain).

    Edges shared by more than two crossing triangles (non-manifold meshes) are
    paired in order, so every segment has at most one predecessor. Chains are
    ordered by pointer jumping (O(n log n), no per-segment Python loop).
    """
    n = len(start)
    if not n:
        return [], np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    idx = np.arange(n)
    nxt = successors(start, end)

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
    # chains by their last segment, each from its first: (p, -dist) as one unique key (a
    # chain's segments have distinct distances), so one sort gives lexsort's order
    order = np.argsort(p * (n + 1) + (n - dist))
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
    rings = [pts_kept[i:j] for i, j in spans(size[good])]
    return rings, order[b0[good]], order[b0[~closed]]


def successors(start: np.ndarray, end: np.ndarray) -> np.ndarray:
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
