"""The FFF agent's loop (paper III.C, steps 2-7): Sections in, LayerPlans out, lazily.

``layer_paths`` is a pure function of one layer's region, its neighbours'
regions, the settings and the layer index; ``plan_layers`` walks a slicer,
keeps the few neighbouring sections the skins need, and writes G-code.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import shapely
from lipro_fff import flow, skirt
from lipro_fff.clip import RESOLUTION, Region, intersect_all, polygons, simplified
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

#: layers per task sent to a worker process (each task also slices the skins' margin)
CHUNK = 40
#: tasks in flight per worker (bounds the layers held in memory)
AHEAD = 2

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
    if covered is None and (above or below):
        covered = intersect_all([*above, *below])
    up = above[0] if above else None
    down = below[0] if below else None
    regions = classify(fill, covered, up, down, radius=sp / 2)
    return [(kind, p, w, False) for kind, p in region_lines(regions, fill, s, index, sp, w, zones)]


@dataclass(frozen=True)
class LayerWork:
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


def layer_work(
    region: Region,
    above: Sequence[Region],
    below: Sequence[Region],
    index: int,
    height: float,
    settings: Settings,
    parts: Sequence[shapely.Polygon] | None = None,
    covered: Region | Window | None = None,
    zones: Sequence[Zone] = (),
) -> LayerWork:
    """Shells, gap fill and infill of one layer, before ordering (see ``layer_paths``)."""
    s = settings
    parts = part_geometry(region) if parts is None else list(parts)
    if not parts:
        return LayerWork([], [], [], np.zeros(0, int), np.zeros(0, int))
    w = line_width(s)
    sp = flow.spacing(w, height)
    seam = np.array([0.0, s["bed_size"][1]])
    overlap = s["infill_overlap"] / 100 * w
    sh = shells(region, s["perimeters"], w, sp, overlap, s["gap_fill"], s["thin_walls"])
    depths = [i for i, depth in enumerate(sh.loops) for _ in depth]
    rings = list(zip(depths, seams_first([r for d in sh.loops for r in d], seam), strict=True))
    lines = _gap_lines(sh, w, sp, height, s) + _infill(
        sh.fill, covered, above, below, index, sp, w, s, zones
    )
    ring_owner = _island_of(np.array([r[0] for _, r in rings]).reshape(-1, 2), parts)
    line_owner = _island_of(np.array([q[1][0] for q in lines]).reshape(-1, 2), parts)
    around = skirt.loops(parts, s["skirts"], s["skirt_distance"], w, sp) if index == 0 else []
    return LayerWork(parts, rings, lines, ring_owner, line_owner, seams_first(around, seam))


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
    work: LayerWork, index: int, height: float, settings: Settings, pos: Sequence[float]
) -> list[Path]:
    """A layer's paths in print order, starting from the nozzle position ``pos``."""
    if not work.parts:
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
    for isl, _ in nearest_order(centres, None, p):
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
    return out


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
    work = layer_work(region, above, below, index, height, settings, parts, covered, zones)
    return ordered_paths(work, index, height, settings, pos)


def finish_layer(
    work: LayerWork,
    index: int,
    z: float,
    height: float,
    settings: Settings,
    head: Head,
    volume: np.ndarray,
    section: Section | None = None,
) -> LayerPlan:
    """One LayerPlan from its LayerWork: order, check, G-code (``head`` moves to its end).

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
    work = layer_work(region, above, below, index, height, settings, None, covered, zones)
    return finish_layer(work, index, z, height, settings, head, volume, section)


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


def layer_works(
    slicer: Any,
    settings: Settings,
    todo: range,
    technology: Any = None,
    process: bool = True,
) -> Iterator[tuple[int, Section, LayerWork]]:
    """(k, section, LayerWork) for the layers ``todo`` of a slicer, in order.

    Keeps only the sections the skins need (``bottom_layers`` below to
    ``top_layers`` above); ``process`` applies the ``lipro_process_section`` hooks.
    """
    n = len(slicer)
    top, bottom = settings["top_layers"], settings["bottom_layers"]
    cache: dict[int, tuple[Section, Region]] = {}

    def region(k: int) -> Region:
        if k < 0 or k >= n:
            return []
        if k not in cache:
            section = slicer.section(k)
            if process:
                section = _process(section, technology, settings)
            cache[k] = (section, section_region(section, settings["resolution"]))
        return cache[k][1]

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
        # the window itself: classify intersects its sections only where it must
        covered = window if top or bottom else None
        parts = window.parts(region(k)) if top or bottom else None  # shared with the skins
        zones = slicer.zones(k) if hasattr(slicer, "zones") else ()
        work = layer_work(
            region(k), above, below, k, slicer.height(k), settings, parts, covered, zones
        )
        yield k, cache[k][0], work


def _hooked() -> bool:
    """Whether any ``lipro_process_section`` hook is registered (workers would miss it)."""
    from lipro_core.plugins import manager

    return bool(manager().hook.lipro_process_section.get_hookimpls())


def plan_layers(
    slicer: Any,
    settings: Settings,
    layers: range | None,
    technology: Any,
    volume: np.ndarray,
    process: bool = True,
    model: Any = None,
) -> Iterator[LayerPlan]:
    """LayerPlans for ``layers`` of a slicer: ``len``, ``top(k)``, ``height(k)``, ``section(k)``.

    With ``model`` and the ``workers`` setting not 1, the position-independent
    part of each layer runs in worker processes (``parallel_works``), unless
    a ``lipro_process_section`` hook is registered; the output is the same.
    """
    check(settings)
    n = len(slicer)
    todo = (
        range(n)
        if layers is None
        else range(max(layers.start, 0), min(layers.stop, n), layers.step)
    )
    head = Head()
    works: Iterator[tuple[int, Section, LayerWork]]
    workers = worker_count(settings)
    if workers > 1 and model is not None and not (process and _hooked()):
        works = parallel_works(model, slicer, settings, todo, workers)
    else:
        works = layer_works(slicer, settings, todo, technology, process)
    try:
        for k, section, work in works:
            yield finish_layer(
                work, k, slicer.top(k), slicer.height(k), settings, head, volume, section
            )
    finally:
        close = getattr(works, "close", None)
        if close is not None:
            close()


def worker_count(settings: Settings) -> int:
    """Processes planning for ``workers`` (this one included): 0 = min(CPU count, 4),
    1 = this process only; never more than the CPU count."""
    n = int(settings["workers"]) if "workers" in settings else 1
    cpus = os.cpu_count() or 1
    return min(cpus, 4) if n == 0 else min(n, cpus)


def tasks(todo: range, chunk: int, workers: int) -> list[range]:
    """``todo`` in tasks of ``chunk`` layers, smaller towards the end: at most what is left
    over twice the number of processes, at least ``chunk // 4``, so that no process is left
    with a long task when the others run out (each task also slices its skins' margin)."""
    out, i, least = [], 0, max(1, chunk // 4)
    while i < len(todo):
        size = max(least, min(chunk, (len(todo) - i) // (2 * workers)))
        out.append(todo[i : i + size])
        i += size
    return out


def _start_pool(tasks: list[range], n: int, model: Any, settings: Settings, ahead: int) -> Any:
    """``n`` worker processes sharing ``tasks`` with this one (``lipro_fff.workers.Shared``)."""
    from lipro_fff.workers import Shared

    return Shared(tasks, n, model, settings, ahead)


def parallel_works(
    model: Any, slicer: Any, settings: Settings, todo: range, workers: int, chunk: int = 0
) -> Iterator[tuple[int, Section, LayerWork]]:
    """``layer_works`` computed by ``workers`` processes: this one and ``workers - 1`` started.

    The layers go in tasks of ``chunk``. This process plans the first task itself (the
    first layer comes as fast as in-process) and starts the workers after its first layer;
    each worker takes the next task as soon as it is free, at most ``AHEAD`` per process
    beyond the one needed next. Whenever the task needed next is still with a worker,
    this process plans the next free task itself instead of waiting (it also orders and
    writes every layer, so it takes fewer). Closing the generator ends the workers.
    """
    chunks = tasks(todo, chunk or CHUNK, workers)
    if workers < 2 or len(chunks) < 3:
        yield from layer_works(slicer, settings, todo, process=False)
        return
    pool = None

    def here(layers: range) -> list:
        return list(layer_works(slicer, settings, layers, process=False))

    try:
        for item in layer_works(slicer, settings, chunks[0], process=False):
            yield item
            if pool is None:  # after the first layer: the workers start while task 0 goes on
                pool = _start_pool(chunks, workers - 1, model, settings, AHEAD * workers)
        for j in range(1, len(chunks)):
            yield from pool.result(j, here)
    finally:
        if pool is not None:
            pool.close()
