"""Mesh repair for meshes read from files (STL): the faults downloaded meshes have.

``repair(mesh)`` returns the repaired Mesh and a ``RepairReport`` (``welded`` and
``repair_welded`` are its two halves, for an STL's corners as read); in this order it

1. welds copies of a vertex (``weld``: exact copies first, then cells of ``tolerance``
   and shifted cells);
2. drops degenerate faces (two corners welded together, or zero area) and duplicate
   faces (the same three vertices, in either order);
3. splits the faces into shells (connected across edges shared by exactly two faces)
   and makes each shell's orientation consistent: a breadth-first walk from the shell's
   first face flips every face whose shared edge runs the same way as its neighbour's
   (``shells``);
4. closes holes: each loop of boundary edges of a shell is triangulated in its best-fit
   plane (earcut, as sweep caps are) and the new faces oriented like the shell (``holes``);
5. drops zero-volume pieces (fins, sheets: a shell whose mean thickness, 2·|volume| /
   area, is below ``THIN``) so they create no layers;
6. turns outward every shell of negative volume that does not lie inside another shell
   (a shell inside another keeps its inward orientation: it is a cavity).

All of it is vectorised numpy except the walk along boundary loops (a Python loop over
boundary edges only). It never moves a vertex (welded vertices keep one member's
position), so a clean mesh comes back with the same triangles. Memory stays near the
result's own: an STL's float32 corners are welded as they are (only the distinct points
become float64), faces are flipped in place and per-face measures are computed in chunks
of ``CHUNK`` faces, not on a float64 copy of every triangle.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from lipro_core.geometry.holes import ZERO_AREA, boundary_loops, fill
from lipro_core.geometry.mesh import CHUNK, Mesh, twice_areas
from lipro_core.geometry.shells import (
    adjacency,
    components,
    first_of_each,
    flip_faces,
    once,
    orientation,
)
from lipro_core.geometry.weld import exact_copies, weld

#: default weld tolerance, relative to the bounding-box diagonal (1e-6: 0.1 µm on 100 mm,
#: below the 7.6 µm step of STL's float32 coordinates there); the weld grids then have at
#: most 2^20 + 1 cells per axis, so a cell is one int64
WELD = 1e-6
#: shells thinner than this on average (2·|volume| / area, mm) are fins or sheets
THIN = 1e-3


@dataclass(frozen=True)
class RepairReport:
    """What ``repair`` changed; ``summary()`` is the one line users see."""

    welded: int = 0  # vertices merged into others
    degenerate: int = 0  # faces dropped: collapsed or zero area
    duplicates: int = 0  # faces dropped: the same vertices as an earlier face
    flipped: int = 0  # faces of the result whose orientation was reversed
    holes: int = 0  # boundary loops closed
    hole_edges: int = 0  # edges of those loops
    fins: int = 0  # zero-volume shells removed
    fin_faces: int = 0  # their faces
    open_edges: int = 0  # edges left that no other face of their shell shares

    @property
    def changed(self) -> bool:
        """Whether anything a user should hear about was changed or is left open."""
        return bool(
            self.degenerate
            or self.duplicates
            or self.flipped
            or self.holes
            or self.fins
            or self.open_edges
        )

    def summary(self) -> str:
        """``repaired: 5 faces flipped, 1 hole closed (12 edges), ...`` ('' if nothing)."""
        parts = []
        if self.flipped:
            parts.append(_n(self.flipped, "face") + " flipped")
        if self.holes:
            parts.append(f"{_n(self.holes, 'hole')} closed ({_n(self.hole_edges, 'edge')})")
        if self.degenerate:
            parts.append(_n(self.degenerate, "degenerate face") + " dropped")
        if self.duplicates:
            parts.append(_n(self.duplicates, "duplicate face") + " dropped")
        if self.fins:
            parts.append(
                f"{_n(self.fins, 'zero-volume piece')} removed ({_n(self.fin_faces, 'face')})"
            )
        text = "repaired: " + ", ".join(parts) if parts else ""
        if self.open_edges:
            left = f"{_n(self.open_edges, 'edge')} still open (sliced with the non-zero rule)"
            text = f"{text}; {left}" if text else left
        return text


def _n(count: int, what: str) -> str:
    return f"{count} {what}{'' if count == 1 else 's'}"


class Welded(NamedTuple):
    """A mesh after step 1 (``welded``): its vertices, faces, how many vertices were
    merged into others, and its bounding-box diagonal (the scale of the later steps)."""

    vertices: np.ndarray
    faces: np.ndarray
    welded: int
    diag: float


def repair(mesh: Mesh, tolerance: float | None = None) -> tuple[Mesh, RepairReport]:
    """The repaired mesh and what was done (see the module docstring for the steps).

    ``tolerance`` (mm) is the weld grid, at least (and by default) ``WELD`` times the
    bounding-box diagonal. A mesh left with no faces is returned empty (the caller
    refuses it).
    """
    return repair_welded(welded(mesh.vertices, mesh.faces, tolerance))


def welded(
    points: np.ndarray, faces: np.ndarray | None = None, tolerance: float | None = None
) -> Welded:
    """Step 1 of ``repair`` on ``points`` (float32 or float64, (n, 3)) and ``faces``
    (None: a triangle soup, as an STL's corners are read, three points a face). Copies of
    a vertex become one, at the position of its last copy; ``points`` are not needed
    afterwards (``lipro_core.geometry.mesh.load_stl`` frees them before the other steps)."""
    # exact copies (a soup's corners: six of each vertex) first, the grids on one of each
    first, last, copy = exact_copies(points)
    distinct = points[first].astype(np.float64)
    diag = float(np.linalg.norm(np.ptp(distinct, axis=0))) if len(distinct) else 0.0
    tol = max(float(tolerance) if tolerance else 0.0, max(diag, 1e-9) * WELD)
    group = weld(distinct, tol)
    del distinct, first
    rep = np.full(int(group.max()) + 1 if len(group) else 0, -1, dtype=np.int64)
    np.maximum.at(rep, group, last)
    del last
    v = points[rep].astype(np.float64)
    inverse = group[copy]
    del copy, group
    f = inverse.reshape(-1, 3) if faces is None else inverse[faces]
    return Welded(v, f, len(points) - len(rep), diag)


def repair_welded(mesh: Welded) -> tuple[Mesh, RepairReport]:
    """Steps 2 to 6 of ``repair`` on a ``welded`` mesh (its faces are changed in place)."""
    v, f, diag = mesh.vertices, mesh.faces, mesh.diag

    # 2. degenerate and duplicate faces
    area2 = twice_areas(v, f)
    collapsed = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 0] == f[:, 2])
    bad = collapsed | (area2 <= ZERO_AREA * max(diag, 1e-9) ** 2)
    del area2, collapsed
    if bad.any():
        f = f[~bad]
    keep = first_of_each(np.sort(f, axis=1))
    duplicates = len(f) - int(keep.sum())
    if duplicates:
        f = f[keep]
    del keep

    # 3. shells and consistent orientation
    nb, par = adjacency(f)
    label = components(nb)
    flip = orientation(nb, par, label)
    del nb, par
    flip_faces(f, flip)

    # 4. holes: boundary loops of each shell, filled oriented like the shell
    open_slots = once(f, label)
    new, new_label, filled = fill(v, boundary_loops(f, label, open_slots))
    if len(new):
        f = np.concatenate([f, new])
        label = np.concatenate([label, new_label])
        flip = np.concatenate([flip, np.zeros(len(new), dtype=bool)])
        open_slots = once(f, label)

    # 5. zero-volume shells, 6. outward shells
    vol, area = _shell_measures(v, f, label)
    closed = np.bincount(label, minlength=len(vol)) > 0
    closed[label[open_slots // 3]] = False
    fin = closed & (2.0 * np.abs(vol) <= THIN * area)
    drop_face = fin[label]
    turn = _inverted(v, f, label, vol, closed & ~fin)
    if turn.any():
        flip_faces(f, turn[label])
        flip ^= turn[label]
    original = np.arange(len(f)) < len(f) - len(new)
    flipped = int((flip & original & ~drop_face).sum())
    del flip, original
    holes = sum(1 for lab, loop in filled if not fin[lab])
    hole_edges = sum(len(loop) for lab, loop in filled if not fin[lab])
    if drop_face.any():
        f, label = f[~drop_face], label[~drop_face]
        open_slots = once(f, label)

    report = RepairReport(
        welded=mesh.welded,
        degenerate=int(bad.sum()),
        duplicates=duplicates,
        flipped=flipped,
        holes=holes,
        hole_edges=hole_edges,
        fins=int(fin.sum()),
        fin_faces=int(drop_face.sum()),
        open_edges=len(open_slots),
    )
    return _compacted(v, f), report


def _compacted(v: np.ndarray, f: np.ndarray) -> Mesh:
    """The mesh of the vertices ``f`` uses, in their order (np.unique's, without its sort)."""
    used = np.zeros(len(v), dtype=bool)
    used[f.reshape(-1)] = True
    if used.all():
        return Mesh(v, f)
    rank = np.cumsum(used) - 1
    return Mesh(v[used], rank[f])


def _shell_measures(v: np.ndarray, f: np.ndarray, label: np.ndarray) -> tuple[np.ndarray, ...]:
    """Signed volume and area of each shell, indexed by label (about the mesh's centre,
    so that a part far from the origin loses no digits), ``CHUNK`` faces at a time."""
    centre = (v.min(axis=0) + v.max(axis=0)) / 2
    n = int(label.max()) + 1 if len(label) else 0
    six, area2 = np.empty(len(f)), np.empty(len(f))
    for i in range(0, len(f), CHUNK):
        t = v[f[i : i + CHUNK]] - centre
        six[i : i + CHUNK] = np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2]))
        area2[i : i + CHUNK] = np.linalg.norm(
            np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1
        )
    vol = np.bincount(label, six, minlength=n) / 6.0
    area = np.bincount(label, area2, minlength=n) / 2.0
    return vol, area


def _inverted(
    v: np.ndarray, f: np.ndarray, label: np.ndarray, vol: np.ndarray, solid: np.ndarray
) -> np.ndarray:
    """Shells to turn over: closed (``solid``), of negative volume and not inside another
    closed shell (there it is a cavity)."""
    turn = (vol < 0) & solid
    if not turn.any():
        return turn
    shells = np.flatnonzero(solid)
    lo = np.full((len(vol), 3), np.inf)
    hi = np.full((len(vol), 3), -np.inf)
    lab3 = np.repeat(label, 3)
    for k in range(3):
        corners = v[:, k][f].reshape(-1)
        np.minimum.at(lo[:, k], lab3, corners)
        np.maximum.at(hi[:, k], lab3, corners)
    order = np.argsort(label, kind="stable")
    start = np.searchsorted(label[order], np.arange(len(vol) + 1))

    def faces_of(shell: int) -> np.ndarray:
        return f[order[start[shell] : start[shell + 1]]]

    for s in np.flatnonzero(turn):
        own = np.unique(faces_of(s))
        probe = v[own[:: max(1, len(own) // 4)][:4]]
        around = shells[(lo[shells] <= lo[s]).all(axis=1) & (hi[s] <= hi[shells]).all(axis=1)]
        for o in around[around != s]:
            if (np.abs(_winding(probe, v[faces_of(o)])) > 0.5).all():
                turn[s] = False  # a cavity of shell o
                break
    return turn


def _winding(points: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Generalised winding number of each point with respect to a triangle set
    (solid angles by Van Oosterom and Strackee's formula, summed, over 4π)."""
    out = np.empty(len(points))
    for i, q in enumerate(points):
        a, b, c = (tri[:, k] - q for k in range(3))
        la, lb, lc = (np.linalg.norm(x, axis=1) for x in (a, b, c))
        det = np.einsum("ij,ij->i", a, np.cross(b, c))
        den = (
            la * lb * lc
            + np.einsum("ij,ij->i", a, b) * lc
            + np.einsum("ij,ij->i", b, c) * la
            + np.einsum("ij,ij->i", c, a) * lb
        )
        out[i] = 2.0 * np.arctan2(det, den).sum() / (4.0 * np.pi)
    return out
