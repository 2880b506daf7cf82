"""The FFF agent's loop (paper III.C, steps 2-7): Sections in, LayerPlans out, lazily.

A layer is planned in two steps. ``features`` is a pure function of one layer's region,
its neighbours' regions, the settings and the layer index: its shells, gap fill, thin
walls, infill and skirt (``LayerFeatures``), before any ordering; it is what worker
processes compute (``lipro_fff.schedule``). ``layer_plan`` then orders them from where
the nozzle is and writes the G-code. ``layer_features`` walks a Job's Slicer keeping the
few neighbouring sections the skins need; ``plan`` is the technology's whole loop.
"""

from __future__ import annotations

from collections.abc import Iterator, MutableMapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import shapely
from lipro_fff import flow, skirt
from lipro_fff.clip import RESOLUTION, Region, polygons, simplified, to_region
from lipro_fff.fuzzy import fuzz_loops
from lipro_fff.gapfill import centre_lines, dots
from lipro_fff.gcode import Head, check_inside, write_layer
from lipro_fff.infill import Zone, region_lines
from lipro_fff.medial import along_lines, unprinted
from lipro_fff.ordering import nearest_order, order_loops, seams_first
from lipro_fff.perimeters import Shells
from lipro_fff.settings import line_width
from lipro_fff.skins import Window, shell_depth
from lipro_fff.zones import cut_loops, zoned_shells, zoned_skins

from lipro_core.geometry.polygons import offset
from lipro_core.plugin import (
    LayerPlan,
    Path,
    Section,
    Settings,
    Slicer,
    has_hook,
    process_section,
)

#: gap fill: strips from this fraction of the line width up to 1.5 bead spacings
MIN_GAP = 0.2
#: thin walls: parts from this fraction of the line width up to one that holds a shell
MIN_THIN = 0.5

#: (kind, polyline, bead width, closed) of one open extrusion before ordering
Line = tuple[str, np.ndarray, float, bool]


def section_region(section: Section, resolution: float = RESOLUTION) -> Region:
    """A Section's ExPolygons as one normalised clipper region, simplified within ``resolution``."""
    return simplified(section.rings(), resolution)


def part_geometry(region: Region) -> list[shapely.Polygon]:
    """The region's islands as shapely polygons (for grouping and the travel check)."""
    return list(polygons(region))


def _island_of(points: np.ndarray, parts: Sequence[shapely.Polygon]) -> np.ndarray:
    """Index of the island containing each point (-1: none)."""
    owner = np.full(len(points), -1)
    if len(points):
        for i, poly in enumerate(parts):
            free = np.nonzero(owner < 0)[0]
            inside = shapely.contains_xy(poly, points[free, 0], points[free, 1])
            owner[free[inside]] = i
    return owner


def _gap_lines(
    sh: Shells,
    w: float,
    sp: float,
    height: float,
    s: Settings,
    walls: Sequence = (),
    parts: Sequence[shapely.Polygon] = (),
) -> list[Line]:
    """Single centre lines in the gaps between shells and in walls too thin for one.

    A gap g wide between beads gets a bead whose spacing is g (it lays g·h per mm);
    a thin wall g wide, free on both sides like an external perimeter, a bead g wide.
    ``walls``: centre lines the geometry knows (a lattice's), followed where they run.
    """
    extra = height * (1 - np.pi / 4)  # bead width - spacing
    out: list[Line] = []
    thin = unprinted(sh, parts, w) if walls else sh.thin
    known, thin = along_lines(thin, walls, MIN_THIN * w, w + sp, w / 2, parts)
    out += [("thin_wall", c.points, max(c.gap, 1.01 * height), c.closed) for c in known]
    jobs = [
        ("gap_fill", sh.gaps, MIN_GAP * w, 2 * sp, extra),
        ("thin_wall", thin, MIN_THIN * w, w + sp, 0.0),
    ]
    for kind, region, lo, hi, more in jobs:
        if region:
            found = centre_lines(region, lo, hi, min_length=w / 2, slack=sp / 4)
            if kind == "thin_wall" and s["min_feature_area"] > 0:  # a cone's tip: a dot
                found += dots(region, found, s["min_feature_area"], height, lo)
            for c in found:
                out.append((kind, c.points, max(c.gap + more, 1.01 * height), c.closed))
    return out


def _infill(
    fill: Region,
    covered: Region | Window | None,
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
    regions = zoned_skins(fill, zones, s, above, below, covered, sp / 2)
    return [(kind, p, w, False) for kind, p in region_lines(regions, fill, s, index, sp, w, zones)]


@dataclass(frozen=True)
class LayerFeatures:
    """The part of one layer's plan that does not depend on where the nozzle is.

    Loops (with their depth, seam first) and open lines (gap fill, thin walls,
    infill), each with the index of the island of ``parts`` that owns it.
    """

    parts: list[shapely.Polygon]
    rings: list[tuple[int, np.ndarray]]
    lines: list[Line]
    ring_owner: np.ndarray
    line_owner: np.ndarray
    skirt: list[np.ndarray] = field(default_factory=list)  # layer 0's skirt loops
    support: list[Line] = field(default_factory=list)  # printed last (lipro_fff.support)


def features(
    region: Region,
    above: Sequence[Region],
    below: Sequence[Region],
    index: int,
    height: float,
    settings: Settings,
    parts: Sequence[shapely.Polygon] | None = None,
    covered: Region | Window | None = None,
    zones: Sequence[Zone] = (),
    walls: Sequence[np.ndarray] = (),
) -> LayerFeatures:
    """Shells, gap fill, thin walls, infill and (layer 0) skirt of one layer, before ordering.

    ``above[i]``/``below[i]`` are the regions of layers index+1+i / index-1-i (as many
    as the job's or a zone's largest ``top_layers`` / ``bottom_layers``; empty beyond the
    part); ``covered``, their
    intersection (or the skins' Window), saves recomputing it; ``parts``, the region's
    islands, likewise; ``zones`` are the components' own regions and settings;
    ``walls``, centre lines of thin walls the geometry knows (``Zone.lines``).
    """
    s = settings
    parts = part_geometry(region) if parts is None else list(parts)
    if not parts:
        return LayerFeatures([], [], [], np.zeros(0, int), np.zeros(0, int))
    w = line_width(s)
    sp = flow.spacing(w, height)
    seam = np.array([0.0, s["bed_size"][1]])
    overlap = s["infill_overlap"] / 100 * w
    zs = zoned_shells(region, zones, s, w, sp, overlap)
    sh = zs.shells
    loops, loose = cut_loops(fuzz_loops(sh.loops, s, index, zones), zs.keep)
    depths = [i for i, depth in enumerate(loops) for _ in depth]
    rings = list(zip(depths, seams_first([r for d in loops for r in d], seam), strict=True))
    cut = [("external_perimeter" if d == 0 else "perimeter", p, w, False) for d, p in loose]
    lines = _gap_lines(sh, w, sp, height, s, walls, parts) + cut
    lines += _infill(sh.fill, covered, above, below, index, sp, w, s, zones)
    ring_owner = _island_of(np.array([r[0] for _, r in rings]).reshape(-1, 2), parts)
    line_owner = _island_of(np.array([q[1][0] for q in lines]).reshape(-1, 2), parts)
    around = skirt.loops(parts, s["skirts"], s["skirt_distance"], w, sp) if index == 0 else []
    return LayerFeatures(parts, rings, lines, ring_owner, line_owner, seams_first(around, seam))


def feature_speeds(settings: Settings, index: int) -> dict[str, float]:
    """Extrusion speeds (mm/s) of layer ``index``: "print" for every kind not named.

    Layer 0 is all ``first_layer_speed``; above it ``external_perimeter_speed`` and
    ``infill_speed`` (sparse infill) apply where set (0 = ``print_speed``).
    """
    if index == 0:
        return {"print": settings["first_layer_speed"]}
    base = settings["print_speed"]
    return {
        "print": base,
        "external_perimeter": settings["external_perimeter_speed"] or base,
        "infill": settings["infill_speed"] or base,
    }


def ordered_paths(
    work: LayerFeatures, index: int, height: float, settings: Settings, pos: Sequence[float]
) -> list[Path]:
    """A layer's paths in print order, starting from the nozzle position ``pos``.

    Islands are visited nearest first; on each, the shells from the inside
    out (the external one last), then its infill, nearest neighbour.
    """
    if not work.parts and not work.support:
        return []
    s, w = settings, line_width(settings)
    speeds = feature_speeds(s, index)
    speed = speeds["print"]
    rings, lines = work.rings, work.lines
    p = np.asarray(pos, dtype=np.float64)
    centres = np.array([np.asarray(poly.exterior.coords).mean(axis=0) for poly in work.parts])
    out: list[Path] = []
    for ring in work.skirt:  # first, outermost first: it primes the nozzle
        out.append(Path("skirt", ring, w, height, speed, closed=True))
        p = ring[0]
    for isl, _ in nearest_order(centres, None, p) if work.parts else ():
        mine = [rings[k] for k in np.nonzero(work.ring_owner == isl)[0]]
        for depth in sorted({d for d, _ in mine}, reverse=True):  # inner shells first
            kind = "external_perimeter" if depth == 0 else "perimeter"
            for ring in order_loops([r for d, r in mine if d == depth], p):
                out.append(Path(kind, ring, w, height, speeds.get(kind, speed), closed=True))
                p = ring[0]
        own = [lines[k] for k in np.nonzero(work.line_owner == isl)[0]]
        if own:
            starts = np.array([q[1][0] for q in own])
            ends = np.array([q[1][0] if q[3] else q[1][-1] for q in own])
            for k, rev in nearest_order(starts, ends, p):
                kind, pts, width, closed = own[k]
                pts = pts[::-1] if rev and not closed else pts
                out.append(Path(kind, pts, width, height, speeds.get(kind, speed), closed))
                p = pts[0] if closed else pts[-1]
    if work.support:  # after the part, nearest first
        starts = np.array([q[1][0] for q in work.support])
        ends = np.array([q[1][-1] for q in work.support])
        for k, rev in nearest_order(starts, ends, p):
            kind, pts, width, _ = work.support[k]
            pts = pts[::-1] if rev else pts
            out.append(Path(kind, pts, width, height, speeds.get(kind, speed)))
            p = pts[-1]
    return out


def layer_plan(
    work: LayerFeatures,
    index: int,
    z: float,
    height: float,
    settings: Settings,
    head: Head,
    volume: np.ndarray,
    section: Section | None = None,
) -> LayerPlan:
    """One LayerPlan from its features: order, check, G-code (``head`` moves to its end).

    ``section`` (the Section the layer came from) goes into ``info["section"]``.
    """
    start = (head.x or 0.0, head.y or 0.0)
    paths = ordered_paths(work, index, height, settings, start)
    if paths:
        top = z + settings["z_hop"]  # retracted travels lift this high
        check_inside(np.concatenate([p.points for p in paths]), top, volume, index)
    part = shapely.MultiPolygon(work.parts) if work.parts else None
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


def fill_zones(slicer: Slicer, k: int, resolution: float) -> list[Zone]:
    """Layer k's component zones (``Slicer.zones``) as (clipper region, settings, modifier)."""
    out: list[Zone] = []
    for zone in slicer.zones(k):
        # a lattice's zone without settings of its own changes nothing unless it
        # overrides an earlier zone here (the later component wins in its volume)
        wanted = zone.settings or zone.modifier or not zone.lines or out
        region = to_region(list(zone.rings), resolution) if wanted else None
        if region:
            out.append((region, zone.settings, zone.modifier))
    return out


def layer_features(
    slicer: Slicer,
    settings: Settings,
    todo: range,
    technology: Any = None,
    process: bool = True,
    kept: MutableMapping | None = None,
) -> Iterator[tuple[int, Section, LayerFeatures]]:
    """(k, section, LayerFeatures) for the layers ``todo`` of a Slicer, in order.

    Keeps only the sections the skins need (``bottom_layers`` below to
    ``top_layers`` above); ``process`` applies the ``lipro_process_section`` hooks.
    ``kept`` (a Job's bounded ``kept`` store, for these settings) keeps them and their
    interiors for the Job's next calls instead, and the skins' window where this call
    ended: the Job's ``layer(k + 1)`` after ``layer(k)`` slides it on as a whole plan does,
    any other layer refills it (``Window.refill``); the result is the same either way.
    """
    n = len(slicer)
    top, bottom = settings["top_layers"], settings["bottom_layers"]
    own = getattr(slicer, "zone_settings", [])  # a component may reach further up or down
    up = max([top, *(int(o["top_layers"]) for o in own if "top_layers" in o)])
    down = max([bottom, *(int(o["bottom_layers"]) for o in own if "bottom_layers" in o)])
    resolution = settings["resolution"]
    cache: MutableMapping[tuple[int, bool], tuple[Section, Region]] = {} if kept is None else kept
    inside = shell_depth(settings) if settings["ensure_vertical_shell_thickness"] else 0.0
    interiors: MutableMapping = {} if kept is None else kept  # by (k, process, "interior")

    def interior(k: int) -> Region:
        """What the skins' window holds for layer k: its section, or its interior."""
        if not inside:
            return region(k)
        if (k, process, "interior") not in interiors:
            found = offset(region(k), -inside) if region(k) else region(k)
            interiors[k, process, "interior"] = found
        return interiors[k, process, "interior"]

    def region(k: int) -> Region:
        if k < 0 or k >= n:
            return []
        if (k, process) not in cache:
            section = slicer.section(k)
            if process:
                section = process_section(section, technology, settings)
            cache[k, process] = (section, section_region(section, resolution))
        return cache[k, process][1]

    window, last = Window(bottom + top + 1), None  # the sections of layers k - bottom .. k + top
    if kept is not None and ("window", process) in kept:  # where the Job's last call ended
        window, last = kept["window", process]
        del kept["window", process]  # this call's alone while it runs
    try:
        for k in todo:
            for old in [key for key in cache if key[0] < k - down] if kept is None else ():
                del cache[old]
            for old in [key for key in interiors if key[0] < k - down] if kept is None else ():
                del interiors[old]
            if last is not None and k == last + 1:
                window.pop()
                window.push(interior(k + top))
            else:  # numbered from layer -bottom: its blocks are the same from any k
                window.refill(k, [interior(i) for i in range(k - bottom, k + top + 1)])
            last = k
            above = [region(k + i) for i in range(1, up + 1)]
            below = [region(k - i) for i in range(1, down + 1)]
            # the window itself: classify intersects its sections only where it must
            covered = window if top or bottom else None
            parts = window.parts(region(k)) if top or bottom else None  # shared with the skins
            zones = fill_zones(slicer, k, resolution)
            walls = [line for zone in slicer.zones(k) for line in zone.lines]
            work = features(
                region(k), above, below, k, slicer.height(k), settings, parts, covered, zones, walls
            )
            yield k, cache[k, process][0], work
    finally:
        if kept is not None:
            kept["window", process] = (window, last)


def plan(job: Any, layers: range | None, technology: Any) -> Iterator[LayerPlan]:
    """LayerPlans for ``layers`` of a Job (its Slicer, settings and model).

    With the ``workers`` setting not 1, the features of each layer are computed in
    worker processes (``lipro_fff.schedule``), unless a ``lipro_process_section`` hook is
    registered (a worker would miss it); the output is the same.
    """
    from lipro_fff import vase as spiral
    from lipro_fff.schedule import parallel_features, worker_count
    from lipro_fff.support import Supports, islands_info, support_totals

    slicer, settings = job.slicer, job.settings
    volume = technology.build_volume(settings)
    n = len(slicer)
    todo = (
        range(n)
        if layers is None
        else range(max(layers.start, 0), min(layers.stop, n), layers.step)
    )
    head = Head()
    below = slicer.section(todo.start - 1) if len(todo) and todo.start > 0 else None
    w = line_width(settings)
    supports = Supports.of(job, technology)
    vase = settings["spiral_vase"]
    works: Iterator[tuple[int, Section, LayerFeatures]]
    workers = worker_count(settings)
    kept = getattr(job, "kept", None)  # the Job's store: a preview's next layer reuses it
    if workers > 1 and not has_hook("lipro_process_section"):
        works = parallel_features(job.model, slicer, settings, todo, workers, kept=kept)
    else:
        works = layer_features(slicer, settings, todo, technology, kept=kept)
    try:
        for k, section, work in works:
            if vase and k >= settings["bottom_layers"]:  # one turn of the helix
                bottom = slicer.top(k - 1) if k else 0.0
                plan = spiral.layer_plan(section, k, bottom, slicer.top(k), settings, head)
            else:
                work = supports.add(work, k, slicer.height(k)) if supports else work
                plan = layer_plan(
                    work, k, slicer.top(k), slicer.height(k), settings, head, volume, section
                )
                plan.info.update(support_totals(plan.paths, settings) if supports else {})
            plan.info.update(islands_info(section, below, w))
            below = section
            yield plan
    finally:
        close = getattr(works, "close", None)
        if close is not None:
            close()
