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
from lipro_fff.clip import Region, boolean, islands, offset, to_mm, to_region
from lipro_fff.gcode import Head, check_inside, write_layer
from lipro_fff.infill import fill as fill_lines
from lipro_fff.ordering import nearest_order, order_loops, seam_first
from lipro_fff.perimeters import perimeters
from lipro_fff.settings import check, line_width
from lipro_fff.skins import classify

from lipro_core.section import Section
from lipro_core.settings import Settings
from lipro_core.toolpath import LayerPlan, Path

SOLID_KINDS = ("top_skin", "bottom_skin", "solid_infill")


def section_region(section: Section) -> Region:
    """A Section's ExPolygons as one normalised clipper region."""
    return to_region([ring for ex in section.expolygons for ring in (ex.contour, *ex.holes)])


def _island_paths(
    island: Region,
    above: Sequence[Region],
    below: Sequence[Region],
    index: int,
    height: float,
    s: Settings,
    pos: np.ndarray,
) -> list[Path]:
    w = line_width(s)
    sp = flow.spacing(w, height)
    speed = s["first_layer_speed"] if index == 0 else s["print_speed"]
    seam = np.array([0.0, s["bed_size"][1]])
    loops, fill = perimeters(island, s["perimeters"], w, sp)
    out: list[Path] = []
    for i in reversed(range(len(loops))):  # inner shells first, the external one last
        kind = "external_perimeter" if i == 0 else "perimeter"
        for ring in order_loops([seam_first(to_mm(r), seam) for r in loops[i]], pos):
            out.append(Path(kind, ring, w, height, speed, closed=True))
            pos = ring[0]
    if not fill:
        return out
    regions = classify(fill, above, below, radius=sp / 2)
    overlap = s["infill_overlap"] / 100 * w
    clip_all = offset(fill, overlap)
    angle = s["infill_angle"] + 90 * (index % 2)
    lines: list[tuple[str, np.ndarray]] = []
    for kind, region in regions.items():
        density = 100.0 if kind in SOLID_KINDS else s["infill_density"]
        if not region or density <= 0:
            continue
        clip = (
            clip_all
            if region is fill
            else boolean(offset(region, overlap), clip_all, "intersection")
        )
        lines += [(kind, p) for p in fill_lines(clip, sp * 100 / density, angle, min_length=w)]
    if lines:
        starts = np.array([p[0] for _, p in lines])
        ends = np.array([p[-1] for _, p in lines])
        for i, rev in nearest_order(starts, ends, pos):
            kind, pts = lines[i]
            out.append(Path(kind, pts[::-1] if rev else pts, w, height, speed))
    return out


def layer_paths(
    region: Region,
    above: Sequence[Region],
    below: Sequence[Region],
    index: int,
    height: float,
    settings: Settings,
    pos: Sequence[float] = (0.0, 0.0),
) -> list[Path]:
    """The extrusion paths of one layer, in print order (islands nearest first).

    ``above[i]``/``below[i]`` are the regions of layers index+1+i / index-1-i
    (as many as ``top_layers`` / ``bottom_layers``; empty beyond the part).
    """
    p = np.asarray(pos, dtype=np.float64)
    parts = islands(region)
    if not parts:
        return []
    centres = np.array([to_mm(isl[0]).mean(axis=0) for isl in parts])
    out: list[Path] = []
    for i, _ in nearest_order(centres, None, p):
        paths = _island_paths(parts[i], above, below, index, height, settings, p)
        if paths:
            out += paths
            last = paths[-1]
            p = last.points[0] if last.closed else last.points[-1]
    return out


def part_geometry(region: Region) -> shapely.Geometry | None:
    """The region as a prepared shapely geometry (for the travel check)."""
    polys = [shapely.Polygon(to_mm(isl[0]), [to_mm(h) for h in isl[1:]]) for isl in islands(region)]
    if not polys:
        return None
    geom = shapely.MultiPolygon(polys) if len(polys) > 1 else polys[0]
    shapely.prepare(geom)
    return geom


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
) -> LayerPlan:
    """One LayerPlan: paths, G-code, time and material (``head`` moves to the layer's end)."""
    start = (head.x or 0.0, head.y or 0.0)
    paths = layer_paths(region, above, below, index, height, settings, start)
    if paths:
        check_inside(np.concatenate([p.points for p in paths]), z, volume, index)
    moves = write_layer(index, z, height, paths, settings, head, part_geometry(region))
    fa = np.pi * (settings["filament_diameter"] / 2) ** 2
    info = {
        "filament_length": moves.material / fa,
        "mass": moves.material / 1000 * settings["filament_density"],
    }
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
        new = impl.function(section=section, technology=technology, settings=settings)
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
    cache: dict[int, Region] = {}

    def region(k: int) -> Region:
        if k < 0 or k >= n:
            return []
        if k not in cache:
            section = slicer.section(k)
            if process:
                section = _process(section, technology, settings)
            cache[k] = section_region(section)
        return cache[k]

    head = Head()
    for k in todo:
        for old in [key for key in cache if key < k - bottom]:
            del cache[old]
        above = [region(k + i) for i in range(1, top + 1)]
        below = [region(k - i) for i in range(1, bottom + 1)]
        yield plan_layer(
            k, slicer.top(k), slicer.height(k), region(k), above, below, settings, head, volume
        )
