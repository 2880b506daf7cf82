"""The ``dlp`` technology: each layer's Section as a bitmap, Z-stage moves between exposures.

Paper, end of section III.C: the whole cross-section at an elevation becomes one bitmap
sent to the projector; no tool paths (Step 5 of Algorithm 1 is skipped).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np
from lipro_dlp.pipeline import imap
from lipro_dlp.raster import Rasterizer
from lipro_dlp.settings import SCHEMA, pixel_pitch
from lipro_dlp.supports import Supports

from lipro_core.plugin import (
    LayerPlan,
    Schema,
    Section,
    Settings,
    Technology,
    has_hook,
    islands,
    process_section,
    render,
)

if TYPE_CHECKING:
    from lipro_core.plugin import Job


def exposure(k: int, settings: Settings) -> float:
    """Seconds of light for layer k: bottom layers, then a linear fade, then exposure_time."""
    bottom, normal = float(settings.bottom_exposure_time), float(settings.exposure_time)
    nb, nf = int(settings.bottom_layers), int(settings.fade_layers)
    if k < nb:
        return bottom
    if k < nb + nf:
        return bottom + (normal - bottom) * (k - nb + 1) / (nf + 1)
    return normal


def _feed(speed: float) -> str:
    return f"{speed * 60:.0f}"


def stage_gcode(top: float, settings: Settings) -> tuple[str, ...]:
    """Z-stage commands for a layer whose top is ``top``: peel lift, return, wait for the stop.

    The lift starts at the previous layer's top, so it also moves the plate to the new
    layer height; M400's ``ok`` comes back once the stage has stopped.
    """
    lift = float(settings.lift_distance)
    lines = []
    if lift > 0:
        lines.append(f"G1 Z{top + lift:.3f} F{_feed(settings.lift_speed)}")
    lines += [f"G1 Z{top:.3f} F{_feed(settings.retract_speed)}", "M400"]
    return tuple(lines)


def stage_time(top: float, previous_top: float, settings: Settings) -> float:
    """Seconds the stage moves and settles for a layer (constant speeds, no acceleration)."""
    lift = float(settings.lift_distance)
    up = max(top + lift - previous_top, 0.0) / float(settings.lift_speed)
    down = lift / float(settings.retract_speed)
    return up + down + float(settings.settle_time)


def _template(name: str, settings: Settings) -> list[str]:
    """The start/end template ``name``: placeholders are the settings, ``{lift_feed}`` and
    ``{retract_feed}`` (mm/min)."""
    values = dict(settings)
    values["lift_feed"] = _feed(settings.lift_speed)
    values["retract_feed"] = _feed(settings.retract_speed)
    return render(name, settings[name], values)


@dataclass(frozen=True)
class Exposed:
    """What layer ``index``'s Section shows: the image's lit block (top-left pixel (r0, c0),
    dark outside), its lit pixels (grey ones by their share of 255) and its islands."""

    index: int
    r0: int
    c0: int
    block: np.ndarray
    lit: float
    islands: list


def exposures(
    sections: Iterable[Section],
    raster: Rasterizer,
    supports: Supports | None = None,
    below: Section | None = None,
) -> Iterator[Exposed]:
    """Each Section (in layer order) rasterised (on the pipeline's threads), with the
    supports' pixels, and its islands over the layer cured before it (``below`` first)."""
    for section, (r0, c0, block, lit) in imap(raster.block, sections):
        k = section.index
        cured = section
        if supports is not None:
            image, _ = raster.place(r0, c0, block, lit)
            image, cured = supports.add(k, section, image, raster)
            r0, c0, block, lit = 0, 0, image, raster.lit(image)
        found = islands(section, below if k > 0 else None, min_area=raster.pixel_area)
        below = cured
        yield Exposed(k, r0, c0, block, lit, found)


def layer_plan(
    e: Exposed,
    settings: Settings,
    top: Callable[[int], float],
    raster: Rasterizer,
    supports: Supports | None = None,
) -> LayerPlan:
    """Layer ``e.index``'s plan: its whole image, exposure, stage moves, time and resin."""
    k = e.index
    z = float(top(k))
    previous = float(top(k - 1)) if k > 0 else 0.0
    height = z - previous
    image, _ = raster.place(e.r0, e.c0, e.block, e.lit)
    area = e.lit * raster.pixel_area
    seconds = exposure(k, settings) if supports is None else supports.exposure(k)
    info: dict = {"lit_area": area}
    if e.islands:
        info["islands"] = e.islands
    return LayerPlan(
        index=k,
        z=z,
        height=height,
        gcode=stage_gcode(z, settings),
        image=image,
        exposure=seconds,
        time=stage_time(z, previous, settings) + seconds,
        material=area * height,
        info=info,
    )


class DlpTechnology(Technology):
    """Masked-stereolithography (DLP/LCD) printer: one bitmap and one exposure per layer."""

    name: ClassVar[str] = "dlp"
    description: ClassVar[str] = "DLP resin printer: layer bitmaps; projector, SL1, .goo, NanoDLP"
    settings: ClassVar[Schema] = SCHEMA
    outputs: ClassVar[frozenset[str]] = frozenset({"image", "gcode"})
    default_suffix: ClassVar[str] = ".sl1"
    port_sink: ClassVar[str | None] = "projector"
    default_profile: ClassVar[str | None] = "generic-dlp"
    #: the image's turn: the layers already exposed fix it (as ``rotate`` fixes the part's)
    fixed_settings: ClassVar[tuple[str, ...]] = ("image_rotate",)
    #: ``rotate`` turned the projector image before it became the core's (the part's) here too
    renamed_settings: ClassVar[dict[str, str]] = {"rotate": "image_rotate"}

    def build_volume(self, settings: Settings) -> np.ndarray:
        px, py = pixel_pitch(settings)
        width, depth = settings.resolution_x * px, settings.resolution_y * py
        return np.array([[0.0, 0.0, 0.0], [width, depth, float(settings.max_height)]])

    def resolution(self, settings: Settings) -> float:
        """The pixel: a lattice is sampled at the pixel centres' spacing."""
        return float(settings.pixel_size)

    def plan(self, job: Job, layers: range | None = None) -> Iterator[LayerPlan]:
        """The LayerPlans of ``layers`` (default: all). With the ``workers`` setting above 1
        (and no ``lipro_process_section`` hook, which a worker would miss), the layers are
        sliced and rasterised by this process and worker processes (``lipro_dlp.workers``);
        the plans are the same."""
        from lipro_dlp.workers import Here, parallel_exposures, worker_count

        slicer, settings = job.slicer, job.settings
        wanted = range(len(slicer)) if layers is None else layers
        supports = Supports.of(slicer, job.model, settings)
        n = worker_count(settings)
        if n < 2 or has_hook("lipro_process_section"):
            below = slicer.section(wanted.start - 1) if len(wanted) and wanted.start > 0 else None
            sections = slicer.sections(wanted)
            yield from self.plan_sections(sections, settings, slicer.top, below, supports)
            return
        raster = Rasterizer(settings)
        exposed = parallel_exposures(job, wanted, n, Here(slicer, raster, supports))
        try:
            for e in exposed:
                yield layer_plan(e, settings, slicer.top, raster, supports)
        finally:
            exposed.close()

    def plan_sections(
        self,
        sections: Iterable[Section],
        settings: Settings,
        top: Callable[[int], float] | None = None,
        below: Section | None = None,
        supports: Supports | None = None,
    ) -> Iterator[LayerPlan]:
        """LayerPlans for Sections given in order (their ``index`` is the layer number).

        ``top(k)`` is the top of layer k (the Slicer's ``top``); by default the layer rule
        of docs/architecture.md (``lipro_core.slicing.Layers``) at the settings. ``below``
        is the Section under the first one (its islands are the pieces not on it);
        ``supports`` (``lipro_dlp.supports``) adds its pixels to the part's.
        """
        if top is None:
            from lipro_core.plugin import Layers

            top = Layers.of(settings).top
        raster = Rasterizer(settings)
        processed = (process_section(section, self, settings) for section in sections)
        for e in exposures(processed, raster, supports, below):
            yield layer_plan(e, settings, top, raster, supports)

    def prologue(self, job: Job) -> list[str]:
        return _template("start_gcode", job.settings)

    def resume_prologue(self, job: Job, layer: int) -> list[str]:
        """Restart at ``layer`` (``--resume-from``): no homing, the part is on the plate.

        The Z board must have kept its position (powered, steppers on); the first layer's
        own moves then take the plate to that layer's height.
        """
        return ["G21", "G90", "M400"]

    def epilogue(self, job: Job) -> list[str]:
        return _template("end_gcode", job.settings)

    def abort(self, settings: Settings) -> list[str]:
        """Stop the Z stage at once (the projector sink blanks the image before sending this)."""
        return ["M410"]
