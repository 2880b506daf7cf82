"""The deposition check: lay the FFF tool paths down on a fine raster and compare with the Section.

Every extruding Path becomes a band (the union of one capsule per segment, rounded ends
like the bead) on a grid of ``raster`` mm; the Section is rasterised on the same grid by
the pixel-centre rule (non-zero winding). Per layer this gives

coverage  fraction of the section's area the beads' footprint covers
outside   fraction of the footprint that lies outside the section
overlap   fraction of the deposited volume laid more than once

The footprint band is the line width w (what is seen from above: the bead's rounded
sides reach w/2 from its centre line). Overlap uses the volume-equivalent band, the
bead's cross-section area over its height, w - h·(1 - π/4) (the Slic3r spacing): beads
spaced that far apart tile the layer with no plastic laid twice, although their
footprints overlap by h·(1 - π/4).

Both rasters come from one exact scan-line routine (``winding``): every polygon edge adds
its crossing of each pixel row to a difference array, a cumulative sum along the rows gives
the winding number of every pixel centre. No per-pixel Python.

A path counts once where it meets itself at a joint; different paths, and different
passes of one path (strokes split at turns sharper than ``SPLIT_ANGLE``), count apart.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from lipro_core.toolpath import Path

if TYPE_CHECKING:
    from lipro_core.section import Section

#: A path is split into passes (strokes) at vertices turning more than this (degrees).
SPLIT_ANGLE = 30.0
#: Segments per quarter circle of a band's rounded ends (error r·(1 - cos(π/16)) ≈ 0.02 r).
QUAD_SEGS = 8

# --------------------------------------------------------------------------- the grid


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


def _ring_edges(rings: Sequence[np.ndarray], weights: np.ndarray) -> np.ndarray:
    """Edges (m, 5) = x0, y0, x1, y1, weight of open rings (last point joins the first)."""
    rings = [np.asarray(r, dtype=np.float64).reshape(-1, 2) for r in rings]
    lengths = np.array([len(r) for r in rings], dtype=np.int64)
    if lengths.sum() == 0:
        return np.zeros((0, 5))
    pts = np.concatenate(rings)
    start = np.repeat(np.cumsum(lengths) - lengths, lengths)
    idx = np.arange(len(pts))
    nxt = idx + 1
    last = np.cumsum(lengths) - 1
    nxt[last[lengths > 0]] = start[last[lengths > 0]]
    w = np.repeat(np.asarray(weights, dtype=np.float64), lengths)
    return np.column_stack([pts, pts[nxt], w])


def winding(grid: Grid, edges: np.ndarray) -> np.ndarray:
    """Weighted winding number at every pixel centre, an (height, width) int16 array.

    ``edges`` is (m, 5): x0, y0, x1, y1, integer weight. A counter-clockwise ring of weight 1
    gives 1 inside and 0 outside. Rows use the half-open rule, so shared vertices count once.
    """
    h, w, r = grid.height, grid.width, grid.pixel
    edges = np.asarray(edges, dtype=np.float64).reshape(-1, 5)
    edges = edges[edges[:, 1] != edges[:, 3]]  # horizontal edges cross no row
    x0, y0, x1, y1, wt = edges.T
    lo, hi = np.minimum(y0, y1), np.maximum(y0, y1)
    # rows whose centre y_c = y0 + (j + 0.5) r satisfies lo <= y_c < hi
    j_lo = np.clip(np.ceil((lo - grid.y0) / r - 0.5), 0, h).astype(np.int64)
    j_hi = np.clip(np.ceil((hi - grid.y0) / r - 0.5), 0, h).astype(np.int64)
    n = np.maximum(j_hi - j_lo, 0)
    total = int(n.sum())
    count = np.zeros((h, w + 1), dtype=np.int16)
    if total:
        e = np.repeat(np.arange(len(n)), n)
        j = np.arange(total) - np.repeat(np.cumsum(n) - n, n) + j_lo[e]
        yc = grid.y0 + (j + 0.5) * r
        xc = x0[e] + (yc - y0[e]) * (x1[e] - x0[e]) / (y1[e] - y0[e])
        # first column whose centre lies right of the crossing
        i = np.clip(np.floor((xc - grid.x0) / r - 0.5) + 1, 0, w).astype(np.int64)
        sign = (np.where(y1[e] < y0[e], 1, -1) * wt[e]).astype(np.int16)
        np.add.at(count.reshape(-1), j * (w + 1) + i, sign)
    np.cumsum(count, axis=1, out=count)
    return count[:, :w]


def _signed_areas(rings: Sequence[np.ndarray]) -> np.ndarray:
    out = np.empty(len(rings))
    for k, ring in enumerate(rings):
        x, y = ring[:, 0], ring[:, 1]
        out[k] = 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))
    return out


def section_mask(section: Section, grid: Grid) -> np.ndarray:
    """(height, width) bool: pixel centres inside the Section (non-zero rule).

    Contours count +1 and holes -1 whatever their orientation, so an island in a hole
    (depth 2) is inside again.
    """
    rings, signs = [], []
    for ex in section.expolygons:
        rings.append(np.asarray(ex.contour, dtype=np.float64))
        signs.append(1.0)
        for hole in ex.holes:
            rings.append(np.asarray(hole, dtype=np.float64))
            signs.append(-1.0)
    if not rings:
        return np.zeros((grid.height, grid.width), dtype=bool)
    weights = np.array(signs) * np.sign(_signed_areas(rings))
    return winding(grid, _ring_edges(rings, weights)) > 0


# --------------------------------------------------------------------------- bands


def band_width(path: Path, mode: str = "spacing") -> float:
    """Width of the band a bead covers: its line width, or (``spacing``) its cross-section
    area / height, the Slic3r bead (w - h)·h + π·(h/2)² over h = w - h·(1 - π/4)."""
    w, h = float(path.width), float(path.height)
    if mode == "width" or h <= 0 or h >= w:
        return w
    return w - h * (1.0 - math.pi / 4.0)


#: extrusions outside the part on purpose: left out of coverage, overlap and outside
PRIMING = frozenset({"skirt"})


def is_extrusion(path: Path) -> bool:
    return path.kind != "travel" and path.width > 0 and len(path.points) > 0


def strokes(points: np.ndarray, closed: bool) -> tuple[list[np.ndarray], bool]:
    """Split a polyline into passes at its sharp turns.

    Returns the strokes (each an (n, 2) polyline; a closed path with no sharp turn is one
    stroke whose last point repeats the first) and whether the last stroke joins the first.
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(p) > 1:
        step = np.any(np.diff(p, axis=0) != 0, axis=1)
        p = p[np.concatenate([[True], step])]
    if closed and len(p) > 2 and np.all(p[0] == p[-1]):
        p = p[:-1]
    if len(p) < 3:
        if closed and len(p) == 2:
            p = np.vstack([p, p[:1]])
        return [p], False
    if closed:
        d_in = p - np.roll(p, 1, axis=0)
        d_out = np.roll(p, -1, axis=0) - p
    else:
        d_in, d_out = p[1:-1] - p[:-2], p[2:] - p[1:-1]
    cos = np.einsum("ij,ij->i", d_in, d_out) / (
        np.linalg.norm(d_in, axis=1) * np.linalg.norm(d_out, axis=1)
    )
    sharp = np.flatnonzero(cos < math.cos(math.radians(SPLIT_ANGLE)))
    if closed:
        if len(sharp) == 0:
            return [np.vstack([p, p[:1]])], False
        p = np.roll(p, -sharp[0], axis=0)
        p = np.vstack([p, p[:1]])
        cuts = list(sharp - sharp[0]) + [len(p) - 1]
        wrap = len(sharp) > 1
    else:
        cuts = [0, *(sharp + 1), len(p) - 1]
        wrap = False
    return [p[a : b + 1] for a, b in zip(cuts[:-1], cuts[1:], strict=True)], wrap


def _polygon_edges(geoms: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Edges of (multi)polygons, each ring oriented so its inside counts ``weight``."""
    import shapely

    parts, src = shapely.get_parts(geoms, return_index=True)
    poly = shapely.get_type_id(parts) == 3
    parts, src = parts[poly], src[poly]
    if len(parts) == 0:
        return np.zeros((0, 5))
    rings, owner = shapely.get_rings(parts, return_index=True)
    exterior = np.concatenate([[True], owner[1:] != owner[:-1]])
    ccw = shapely.is_ccw(rings)
    w = weights[src[owner]] * np.where(exterior, 1.0, -1.0) * np.where(ccw, 1.0, -1.0)
    coords, ring_of = shapely.get_coordinates(rings, return_index=True)
    same = ring_of[1:] == ring_of[:-1]  # shapely rings repeat their first point
    a, b = coords[:-1][same], coords[1:][same]
    return np.column_stack([a, b, w[ring_of[:-1][same]]])


def deposit_counts(paths: Sequence[Path], grid: Grid, band: str = "spacing") -> np.ndarray:
    """(height, width) int16: how many passes cover each pixel centre."""
    import shapely

    lines, radii, pairs_a, pairs_b = [], [], [], []
    for path in paths:
        if not is_extrusion(path):
            continue
        parts, wrap = strokes(path.points, path.closed)
        first = len(lines)
        lines.extend(parts)
        radii.extend([band_width(path, band) / 2.0] * len(parts))
        pairs_a.extend(range(first, len(lines) - 1))
        pairs_b.extend(range(first + 1, len(lines)))
        if wrap:
            pairs_a.append(len(lines) - 1)
            pairs_b.append(first)
    if not lines:
        return np.zeros((grid.height, grid.width), dtype=np.int16)
    lines = [np.vstack([s, s]) if len(s) == 1 else s for s in lines]  # a dot: a 0-length line
    lens = np.array([len(s) for s in lines])
    geoms = shapely.linestrings(
        np.concatenate(lines), indices=np.repeat(np.arange(len(lines)), lens)
    )
    bands = shapely.buffer(geoms, np.array(radii), quad_segs=QUAD_SEGS)
    edges = [_polygon_edges(bands, np.ones(len(bands)))]
    if pairs_a:
        joints = shapely.intersection(bands[pairs_a], bands[pairs_b])
        edges.append(_polygon_edges(joints, -np.ones(len(joints))))
    return winding(grid, np.concatenate(edges))


# --------------------------------------------------------------------------- metrics


def layer_grid(section: Section, paths: Sequence[Path], raster: float) -> Grid:
    """The grid covering the section and every band of the layer."""
    boxes, pad = [], 0.0
    for ex in section.expolygons:
        c = np.asarray(ex.contour)
        if len(c):
            boxes.append([*c.min(axis=0), *c.max(axis=0)])
    for p in paths:
        if is_extrusion(p):
            q = np.asarray(p.points)
            boxes.append([*q.min(axis=0), *q.max(axis=0)])
            pad = max(pad, p.width)
    if not boxes:
        return Grid(0.0, 0.0, raster, 1, 1)
    b = np.array(boxes)
    return Grid.covering([*b[:, :2].min(axis=0), *b[:, 2:].max(axis=0)], raster, pad + 2 * raster)


@dataclass(frozen=True)
class LayerRaster:
    """One layer on the check's grid: the section, the footprint and the volume bands."""

    grid: Grid
    inside: np.ndarray  # bool: pixel centre inside the section
    seen: np.ndarray  # bool: under some bead's footprint (line width)
    volume: np.ndarray  # int16: how many volume-equivalent bands (spacing) cover it

    @classmethod
    def of(cls, section: Section, paths: Sequence[Path], raster: float = 0.025) -> LayerRaster:
        paths = [p for p in paths if p.kind not in PRIMING]  # outside the part on purpose
        grid = layer_grid(section, paths, raster)
        return cls(
            grid,
            section_mask(section, grid),
            deposit_counts(paths, grid, "width") >= 1,
            deposit_counts(paths, grid, "spacing"),
        )

    def metrics(self) -> dict:
        """Areas (mm²): the section, the footprint, the section left uncovered, the volume
        bands and their part laid twice; fractions 1.0 / 0.0 / 0.0 when there is nothing."""
        a = self.grid.pixel_area
        section_px = int(self.inside.sum())
        seen_px = int(self.seen.sum())
        covered_px = int((self.seen & self.inside).sum())
        band_px = int((self.volume >= 1).sum())
        twice_px = int((self.volume >= 2).sum())
        return {
            "section_mm2": section_px * a,
            "deposit_mm2": seen_px * a,
            "uncovered_mm2": (section_px - covered_px) * a,
            "band_mm2": band_px * a,
            "overlap_mm2": twice_px * a,
            "coverage": covered_px / section_px if section_px else 1.0,
            "overlap": twice_px / band_px if band_px else 0.0,
            "outside": (seen_px - covered_px) / seen_px if seen_px else 0.0,
        }


def deposition_metrics(section: Section, paths: Sequence[Path], raster: float = 0.025) -> dict:
    """Coverage, overlap and outside of one layer's paths against its Section (see the
    module doc), with the areas behind them (``LayerRaster.metrics``)."""
    return LayerRaster.of(section, paths, raster).metrics()


def path_lengths(paths: Sequence[Path]) -> tuple[float, float]:
    """(extruded mm, travel mm) of a layer's paths."""
    ext = sum(p.length for p in paths if is_extrusion(p))
    trav = sum(p.length for p in paths if p.kind == "travel")
    return ext, trav


def bead_volume(paths: Sequence[Path]) -> float:
    """mm³ in the paths by the Slic3r bead model, (w - h)·h + π·(h/2)² per mm."""
    vol = 0.0
    for p in paths:
        if is_extrusion(p) and p.height > 0:
            w, h = p.width, p.height
            vol += ((w - h) * h + math.pi * h * h / 4.0) * p.length
    return vol
