"""The FFF agent's loop (paper III.C, steps 2-7): Sections in, LayerPlans out, lazily.

``layer_paths`` is a pure function of one layer's region, its neighbours'
regions, the settings and the layer index; ``plan_layers`` walks a slicer,
keeps the few neighbouring sections the skins need, and writes G-code.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np
import shapely
from lipro_fff import flow
from lipro_fff.clip import Region, intersect_all, islands, to_mm, to_region
from lipro_fff.gapfill import centre_lines
from lipro_fff.gcode import Head, check_inside, write_layer
from lipro_fff.infill import Zone, region_lines
from lipro_fff.ordering import nearest_order, order_loops, seams_first
from lipro_fff.perimeters import Shells, shells
from lipro_fff.settings import check, line_width
from lipro_fff.skins import Window, classify

from lipro_core.section import Section
from lipro_core.settings import Settings
from lipro_core.toolpath import LayerPlan, Path

#: gap fill: strips from this fraction of the line width up to 1.5 bead spacings
MIN_GAP = 0.2
#: thin walls: parts from this fraction of the line width up to one that holds a shell
MIN_THIN = 0.5

#: (kind, polyline, bead width, closed) of one open extrusion before ordering
Line = tuple[str, np.ndarray, float, bool]


def section_region(section: Section) -> Region:
    """A Section's ExPolygons as one normalised clipper region."""
    return to_region([ring for ex in section.expolygons for ring in (ex.contour, *ex.holes)])


def part_geometry(region: Region) -> list[shapely.Polygon]:
    """The region's islands as shapely polygons (for grouping and the travel check)."""
    return [shapely.Polygon(to_mm(isl[0]), [to_mm(h) for h in isl[1:]]) for isl in islands(region)]


def _island_of(points: np.ndarray, parts: Sequence[shapely.Polygon]) -> np.ndarray:
    """Index of the island containing each point (-1: none)."""
    owner = np.full(len(points), -1)
    if len(points):
        for i, poly in enumerate(parts):
            free = np.nonzero(owner < 0)[0]
            inside = shapely.contains_xy(poly, points[free, 0], points[free, 1])
            owner[free[inside]] = i
    return owner


def _gap_lines(sh: Shells, w: float, sp: float, height: float, s: Settings) -> list[Line]:
    """Single centre lines in the gaps between shells and in walls too thin for one.

    A gap g wide between beads gets a bead whose spacing is g (it lays g·h per mm);
    a thin wall g wide, free on both sides like an external perimeter, a bead g wide.
    """
    extra = height * (1 - np.pi / 4)  # bead width - spacing
    out: list[Line] = []
    jobs = [
        ("gap_fill", sh.gaps, MIN_GAP * w, 2 * sp, extra),
        ("thin_wall", sh.thin, MIN_THIN * w, w + sp, 0.0),
    ]
    for kind, region, lo, hi, more in jobs:
        if region:
            for c in centre_lines(region, lo, hi, min_length=w / 2, slack=sp / 4):
                out.append((kind, c.points, max(c.gap + more, 1.01 * height), c.closed))
    return out


def _infill(
    fill: Region,
    covered: Region | None,
    above: Sequence[Region],
    below: Sequence[Region],
    index: int,
    sp: float,
    w: float,
    s: Settings,
    zones: Sequence[Zone] = (),
) -> list[Line]:
    """(kind, polyline) of the sparse and solid infill of a fill region."""
    if not fill:
        return []
    if covered is None and (above or below):
        covered = intersect_all([*above, *below])
    up = above[0] if above else None
    down = below[0] if below else None
    regions = classify(fill, covered, up, down, radius=sp / 2)
    return [(kind, p, w, False) for kind, p in region_lines(regions, fill, s, index, sp, w, zones)]


def layer_paths(
    region: Region,
    above: Sequence[Region],
    below: Sequence[Region],
    index: int,
    height: float,
    settings: Settings,
    pos: Sequence[float] = (0.0, 0.0),
    parts: Sequence[shapely.Polygon] | None = None,
    covered: Region | None = None,
    zones: Sequence[Zone] = (),
) -> list[Path]:
    """The extrusion paths of one layer, in print order.

    Islands are visited nearest first; on each, the shells from the inside
    out (the external one last), then its infill, nearest neighbour.
    ``above[i]``/``below[i]`` are the regions of layers index+1+i / index-1-i
    (as many as ``top_layers`` / ``bottom_layers``; empty beyond the part);
    ``covered``, their intersection, saves recomputing it.
    """
    s = settings
    w = line_width(s)
    sp = flow.spacing(w, height)
    speed = s["first_layer_speed"] if index == 0 else s["print_speed"]
    seam = np.array([0.0, s["bed_size"][1]])
    parts = part_geometry(region) if parts is None else parts
    if not parts:
        return []
    overlap = s["infill_overlap"] / 100 * w
    sh = shells(region, s["perimeters"], w, sp, overlap, s["gap_fill"], s["thin_walls"])
    depths = [i for i, depth in enumerate(sh.loops) for _ in depth]
    rings = list(zip(depths, seams_first([r for d in sh.loops for r in d], seam), strict=True))
    lines = _gap_lines(sh, w, sp, height, s) + _infill(
        sh.fill, covered, above, below, index, sp, w, s, zones
    )
    ring_owner = _island_of(np.array([r[0] for _, r in rings]).reshape(-1, 2), parts)
    line_owner = _island_of(np.array([q[1][0] for q in lines]).reshape(-1, 2), parts)

    p = np.asarray(pos, dtype=np.float64)
    centres = np.array([np.asarray(poly.exterior.coords).mean(axis=0) for poly in parts])
    out: list[Path] = []
    for isl, _ in nearest_order(centres, None, p):
        mine = [rings[k] for k in np.nonzero(ring_owner == isl)[0]]
        for depth in sorted({d for d, _ in mine}, reverse=True):  # inner shells first
            kind = "external_perimeter" if depth == 0 else "perimeter"
            for ring in order_loops([r for d, r in mine if d == depth], p):
                out.append(Path(kind, ring, w, height, speed, closed=True))
                p = ring[0]
        own = [lines[k] for k in np.nonzero(line_owner == isl)[0]]
        if own:
            starts = np.array([q[1][0] for q in own])
            ends = np.array([q[1][0] if q[3] else q[1][-1] for q in own])
            for k, rev in nearest_order(starts, ends, p):
                kind, pts, width, closed = own[k]
                pts = pts[::-1] if rev and not closed else pts
                out.append(Path(kind, pts, width, height, speed, closed))
                p = pts[0] if closed else pts[-1]
    return out


def plan_layer(
    index: int,
    z: float,
    height: float,
    region: Region,
    above: Sequence[Region],
    below: Sequence[Region],
    settings: Settings,
    head: Head,
    volume: np.ndarray,
    covered: Region | None = None,
    section: Section | None = None,
    zones: Sequence[Zone] = (),
) -> LayerPlan:
    """One LayerPlan: paths, G-code, time and material (``head`` moves to the layer's end).

    ``section`` (the Section ``region`` came from) goes into ``info["section"]``.
    """
    start = (head.x or 0.0, head.y or 0.0)
    parts = part_geometry(region)
    paths = layer_paths(region, above, below, index, height, settings, start, parts, covered, zones)
    if paths:
        top = z + settings["z_hop"]  # retracted travels lift this high
        check_inside(np.concatenate([p.points for p in paths]), top, volume, index)
    part = shapely.MultiPolygon(parts) if parts else None
    if part is not None:
        shapely.prepare(part)
    moves = write_layer(index, z, height, paths, settings, head, part)
    fa = flow.filament_area(settings["filament_diameter"])
    info = {
        "filament_length": moves.material / fa,
        "mass": moves.material / 1000 * settings["filament_density"],
    }
    if section is not None:
        info["section"] = section
    return LayerPlan(
        index=index,
        z=z,
        height=height,
        gcode=tuple(moves.lines),
        paths=tuple(moves.paths),
        time=moves.time,
        material=moves.material,
        info=info,
    )


def _process(section: Section, technology: Any, settings: Settings) -> Section:
    """Apply every ``lipro_process_section`` hook in plugin order, each to the last result."""
    from lipro_core.plugins import manager

    hook = manager().hook.lipro_process_section
    for impl in reversed(hook.get_hookimpls()):
        if getattr(impl, "hookwrapper", False) or getattr(impl, "wrapper", False):
            continue
        args = {"section": section, "technology": technology, "settings": settings}
        new = impl.function(*(args[a] for a in impl.argnames))
        if new is not None:
            section = new
    return section


def plan_layers(
    slicer: Any,
    settings: Settings,
    layers: range | None,
    technology: Any,
    volume: np.ndarray,
    process: bool = True,
) -> Iterator[LayerPlan]:
    """LayerPlans for ``layers`` of a slicer: ``len``, ``top(k)``, ``height(k)``, ``section(k)``."""
    check(settings)
    n = len(slicer)
    todo = (
        range(n)
        if layers is None
        else range(max(layers.start, 0), min(layers.stop, n), layers.step)
    )
    top, bottom = settings["top_layers"], settings["bottom_layers"]
    cache: dict[int, tuple[Section, Region]] = {}

    def region(k: int) -> Region:
        if k < 0 or k >= n:
            return []
        if k not in cache:
            section = slicer.section(k)
            if process:
                section = _process(section, technology, settings)
            cache[k] = (section, section_region(section))
        return cache[k][1]

    head = Head()
    window, last = Window(), None  # the sections of layers k - bottom .. k + top
    for k in todo:
        for old in [key for key in cache if key < k - bottom]:
            del cache[old]
        if last is not None and k == last + 1:
            window.pop()
            window.push(region(k + top))
        else:
            window = Window()
            for i in range(k - bottom, k + top + 1):
                window.push(region(i))
        last = k
        above = [region(k + i) for i in range(1, top + 1)]
        below = [region(k - i) for i in range(1, bottom + 1)]
        covered = window.value() if top or bottom else None
        yield plan_layer(
            k,
            slicer.top(k),
            slicer.height(k),
            region(k),
            above,
            below,
            settings,
            head,
            volume,
            covered,
            cache[k][0],
            slicer.zones(k) if hasattr(slicer, "zones") else (),
        )
