"""The rasteriser of Sections and polygons: exact pixel-centre scan conversion, non-zero rule.

Edges are given in pixel units, u across and v along the rows (pixel (i, j) has its centre
at u = j + 0.5, v = i + 0.5). A pixel is inside when the winding number of its centre is
non-zero. ``row_crossings`` finds every edge's crossings with the row centre lines
(half-open: a row centre at an edge's smaller v counts, at its larger v not). On it:
``crossings`` (where, in pixel units; a crossing belongs to the first pixel whose centre
is at or right of it), ``winding_block`` (a boolean image as runs) and ``coverage_runs``
(antialias: exact coverage along ``samples`` sub-rows per pixel row), which draw DLP's
projector images (``lipro_dlp.raster`` adds the frame, mirrors, rotation, gamma); and
``winding`` (weighted counts on a ``Grid`` in mm), ``section_mask`` and ``polygon_edges``
for the sim's deposition check. Either way two abutting polygons never share or miss a
pixel.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from lipro_core.geometry.polygons import ring_arrays, signed_areas

if TYPE_CHECKING:
    from lipro_core.section import Section


def ring_edges(rings: Sequence[np.ndarray]) -> np.ndarray:
    """All edges of closed rings (last point joins the first) as (m, 4): x0, y0, x1, y1."""
    if not len(rings):
        return np.empty((0, 4))
    pts, nxt, _ = ring_arrays(rings)
    return np.hstack([pts, pts[nxt]])


def section_edges(section: Section) -> np.ndarray:
    """All ring edges of a Section as an (m, 4) array of x0, y0, x1, y1 in mm."""
    return ring_edges([r for r in section.rings() if len(r) >= 3])


def row_crossings(v0: np.ndarray, v1: np.ndarray, rows: int):
    """Which row centre lines v = i + 0.5 (0 <= i < rows) each edge from v0 to v1 crosses.

    A row centre at the edge's smaller v counts, at its larger v not (half-open), so an
    edge's rows and the next edge's never overlap or leave a gap, and a horizontal edge
    crosses none. Returns (i, keep, edge): the row of every crossing, the indices of the
    edges that cross any row, and for each crossing its position in ``keep``.
    """
    i_lo = np.clip(np.ceil(np.minimum(v0, v1) - 0.5), 0, rows).astype(np.int64)
    i_hi = np.clip(np.ceil(np.maximum(v0, v1) - 0.5), 0, rows).astype(np.int64)
    n = i_hi - i_lo
    keep = np.flatnonzero(n > 0)
    i_lo, n = i_lo[keep], n[keep]
    edge = np.repeat(np.arange(len(n)), n)
    first = np.cumsum(n) - n
    return i_lo[edge] + (np.arange(len(edge)) - first[edge]), keep, edge


def crossings(u0: np.ndarray, v0: np.ndarray, u1: np.ndarray, v1: np.ndarray, rows: int):
    """Where edges (pixel units: u across, v down) cross the row centre lines v = i + 0.5.

    Returns (i, x, d): row index, u of the crossing, and +1/-1 for a downward/upward edge
    (rows as ``row_crossings``).
    """
    i, keep, edge = row_crossings(v0, v1, rows)
    u0, v0, u1, v1 = u0[keep], v0[keep], u1[keep], v1[keep]
    slope = (u1 - u0) / (v1 - v0)
    x = u0[edge] + (i + 0.5 - v0[edge]) * slope[edge]
    d = np.where(v1 > v0, 1, -1).astype(np.int16)[edge]
    return i, x, d


def winding_block(
    u0: np.ndarray, v0: np.ndarray, u1: np.ndarray, v1: np.ndarray, rows: int, cols: int
):
    """Pixels of a rows×cols grid (centres at integer + 0.5) whose centre has non-zero winding.

    Returns ``(r0, c0, mask)``: the boolean ``mask`` covers rows r0.. and columns c0.. (its
    bounding block), or None if nothing is lit.

    Each crossing adds ±1 at the first pixel whose centre is right of it; the winding of a
    pixel is the running sum along its row. Every row's crossings sum to zero (rings are
    closed), so the running sum over the whole block read row after row is the same, and it
    only changes at crossings: the crossings are sorted by their position in the block and
    the mask is written as runs between them (np.repeat), not summed pixel by pixel.
    """
    i, x, d = crossings(u0, v0, u1, v1, rows)
    if not len(i):
        return None
    j = np.clip(np.ceil(x - 0.5), 0, cols).astype(np.int64)
    r0, c0 = int(i.min()), int(j.min())
    h, w = int(i.max()) + 1 - r0, int(j.max()) + 1 - c0  # w includes the column past the edge
    at = (i - r0) * w + (j - c0)
    order = np.argsort(at)
    at = at[order]
    lit = np.cumsum(d[order]) != 0  # winding from this crossing to the next one
    mask = np.zeros(h * w, bool)
    mask[at[0] :] = np.repeat(lit, np.diff(at, append=h * w))
    return r0, c0, mask.reshape(h, w)[:, :-1]


def coverage_runs(u0, v0, u1, v1, rows: int, cols: int, samples: int):
    """Area coverage of each pixel as runs: (r0, c0, (h, w), run starts, signed coverage).

    ``samples`` sub-rows per pixel row, exact along a row; ``v`` is in sub-row units
    (pixel v times ``samples``). Along each sub-row the covered length of every pixel is
    exact: a crossing at u adds ``1 - frac(u)`` to the pixel it falls in and ``frac(u)``
    to the next, and a running sum along the row integrates them. The sub-rows of a
    pixel row share one accumulator (the running sum is linear), so the cost is that of
    the binary image plus the extra crossings. Assumes the winding is 0 or ±1 everywhere,
    as for the disjoint ExPolygons of a Section; |value| clipped to 1 is the coverage
    (mirrored rings wind the other way), ``expand`` gives the (h, w - 1) block.

    The running sum along a row changes only at the pixels that received a crossing's
    share, so it is computed on those (sorted by position, summed in float32 in the same
    order as a dense row-by-row ``cumsum`` would add them, so the values are identical)
    and holds from one of them to the next; each row's first pixel starts a run at 0.
    Block pixel (r, c) lies at flat position ``r * w + c``; w includes one spare column.
    """
    i, x, d = crossings(u0, v0, u1, v1, rows * samples)
    if not len(i):
        return None
    i //= samples
    x = np.clip(x, 0.0, cols)
    m = np.minimum(np.floor(x), cols - 1).astype(np.int64)
    frac = (x - m).astype(np.float32)
    w = d.astype(np.float32) / np.float32(samples)
    r0, c0 = int(i.min()), int(m.min())
    h, width = int(i.max()) + 1 - r0, int(m.max()) + 2 - c0
    at = (i - r0) * width + (m - c0)
    # the shares in the order a dense accumulator would receive them: all 1 - frac, then frac
    pos, inverse = _touched(at)
    acc = np.zeros(len(pos), np.float32)
    shares = np.concatenate([w * (1.0 - frac), w * frac])
    np.add.at(acc, np.concatenate([inverse, inverse + 1]), shares)
    row = pos // width
    first = np.flatnonzero(_changes(row))  # each row's first entry
    k = np.arange(len(pos)) - np.repeat(first, np.diff(first, append=len(pos)))
    grid = np.zeros((h, int(k.max()) + 1), np.float32)
    grid[row, k] = acc
    np.cumsum(grid, axis=1, out=grid)  # each row's running sum, in float32, left to right
    # every row begins with a run at 0 before its first share: one more entry per row
    where = np.searchsorted(pos, np.arange(h) * width, "left") + np.arange(h)
    shared = np.ones(len(pos) + h, bool)
    shared[where] = False
    starts = np.empty(len(shared), np.int64)
    starts[where] = np.arange(h) * width
    starts[shared] = pos
    values = np.zeros(len(shared), np.float32)
    values[shared] = grid[row, k]
    return r0, c0, (h, width), starts, values


def _changes(a: np.ndarray) -> np.ndarray:
    """Where a sorted array takes a new value (its first entry included)."""
    new = np.empty(len(a), bool)
    new[:1] = True
    np.not_equal(a[1:], a[:-1], out=new[1:])
    return new


def _touched(at: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The pixels that get a crossing's share: the sorted distinct values of ``at`` and
    ``at + 1``, and the index of each ``at`` among them (``at + 1``'s is the next one).

    One stable sort of ``at`` (the crossings come edge by edge, in runs of rising or falling
    keys, which a merge sort takes whole); for its distinct values u the list u, u + 1, u',
    u' + 1... is already in order, so the union is that list without repeats.
    """
    order = np.argsort(at, kind="stable")
    ordered = at[order]
    new = _changes(ordered)
    distinct = ordered[new]
    both = np.empty(2 * len(distinct), at.dtype)
    both[0::2] = distinct
    both[1::2] = distinct + 1
    keep = _changes(both)
    index = np.cumsum(keep) - 1  # of each entry of ``both`` in the union
    inverse = np.empty(len(at), np.int64)
    inverse[order] = index[0::2][np.cumsum(new) - 1]
    return both[keep], inverse


def run_total(starts: np.ndarray, values: np.ndarray, shape: tuple[int, int]) -> int:
    """The sum of ``expand(starts, values, shape)``'s pixels, from the runs (without the
    spare column: it is the last pixel of each row's last run)."""
    h, w = shape
    lengths = np.diff(starts, append=h * w)
    lengths[np.searchsorted(starts, np.arange(1, h + 1) * w, "left") - 1] -= 1
    return int(np.dot(values.astype(np.int64), lengths))


def expand(starts: np.ndarray, values: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Runs (sorted starts, the first at 0) as the (h, w - 1) block, without the spare column."""
    h, w = shape
    flat = np.repeat(values, np.diff(starts, append=h * w))
    return flat.reshape(h, w)[:, :-1]


# -- weighted counts on a grid in mm (the sim's deposition check) --------------------------
@dataclass(frozen=True)
class Grid:
    """A raster of ``width`` × ``height`` square pixels of ``pixel`` mm; (x0, y0) is the
    lower-left corner of pixel (row 0, column 0); rows go up in y."""

    x0: float
    y0: float
    pixel: float
    width: int
    height: int

    @classmethod
    def covering(cls, bounds: Sequence[float], pixel: float, margin: float = 0.0) -> Grid:
        """The grid, aligned to multiples of ``pixel``, that covers (xmin, ymin, xmax, ymax)."""
        xmin, ymin, xmax, ymax = (float(b) for b in bounds)
        i0 = math.floor((xmin - margin) / pixel)
        j0 = math.floor((ymin - margin) / pixel)
        i1 = math.ceil((xmax + margin) / pixel)
        j1 = math.ceil((ymax + margin) / pixel)
        return cls(i0 * pixel, j0 * pixel, pixel, max(i1 - i0, 1), max(j1 - j0, 1))

    @property
    def pixel_area(self) -> float:
        return self.pixel * self.pixel


def winding(grid: Grid, edges: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Weighted winding number at every pixel centre of ``grid``, an (height, width) int16 array.

    ``edges`` is (m, 4) in mm (x0, y0, x1, y1), ``weights`` an integer per edge. A
    counter-clockwise ring of weight 1 gives 1 inside and 0 outside. Rows go up in y and
    are ``row_crossings``'; each crossing is computed in mm and counts from the first
    centre strictly right of it (the deposition check's arithmetic and rule, kept so its
    reports stay byte for byte: a centre exactly on a left edge is outside, on a right
    edge inside, the mirror image of ``crossings``'; abutting parts share no centre).
    """
    h, w, r = grid.height, grid.width, grid.pixel
    count = np.zeros((h, w + 1), dtype=np.int16)
    j, keep, e = row_crossings((edges[:, 1] - grid.y0) / r, (edges[:, 3] - grid.y0) / r, h)
    if len(j):
        x0, y0, x1, y1 = edges[keep].T
        yc = grid.y0 + (j + 0.5) * r
        xc = x0[e] + (yc - y0[e]) * (x1[e] - x0[e]) / (y1[e] - y0[e])
        i = np.clip(np.floor((xc - grid.x0) / r - 0.5) + 1, 0, w).astype(np.int64)
        sign = (np.where(y1[e] < y0[e], 1, -1) * np.asarray(weights)[keep][e]).astype(np.int16)
        np.add.at(count.reshape(-1), j * (w + 1) + i, sign)
    np.cumsum(count, axis=1, out=count)
    return count[:, :w]


def section_mask(section: Section, grid: Grid) -> np.ndarray:
    """(height, width) bool: pixel centres inside the Section (non-zero rule).

    Contours count +1 and holes -1 whatever their orientation, so an island in a hole
    (depth 2) is inside again.
    """
    rings = [r for e in section.expolygons for r in (e.contour, *e.holes)]
    if not rings:
        return np.zeros((grid.height, grid.width), dtype=bool)
    signs = [s for e in section.expolygons for s in (1.0, *(-1.0,) * len(e.holes))]
    weights = np.array(signs) * np.sign(signed_areas(rings))
    counts = np.fromiter(map(len, rings), np.int64, len(rings))
    return winding(grid, ring_edges(rings), np.repeat(weights, counts)) > 0


def polygon_edges(geoms: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(edges (m, 4), weight of each) of shapely (multi)polygons, each ring oriented so the
    inside of geometry k counts ``weights[k]``."""
    import shapely

    parts, src = shapely.get_parts(geoms, return_index=True)
    poly = shapely.get_type_id(parts) == 3
    parts, src = parts[poly], src[poly]
    if len(parts) == 0:
        return np.zeros((0, 4)), np.zeros(0)
    rings, owner = shapely.get_rings(parts, return_index=True)
    exterior = np.concatenate([[True], owner[1:] != owner[:-1]])
    ccw = shapely.is_ccw(rings)
    w = weights[src[owner]] * np.where(exterior, 1.0, -1.0) * np.where(ccw, 1.0, -1.0)
    coords, ring_of = shapely.get_coordinates(rings, return_index=True)
    same = ring_of[1:] == ring_of[:-1]  # shapely rings repeat their first point
    a, b = coords[:-1][same], coords[1:][same]
    return np.hstack([a, b]), w[ring_of[:-1][same]]
