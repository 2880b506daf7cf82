"""``box``: a minimal technology for testing runners, sinks and command lines.

Each layer is the model's XY bounding box traced once (a perimeter path and
its G-code). It needs no slicing, so it exercises the framework alone.
Register it in a test with ``installed(box_plugin, "box")``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator

import numpy as np

from lipro_core import plugins
from lipro_core.hookspecs import hookimpl
from lipro_core.job import Job
from lipro_core.machine import machine_schema
from lipro_core.section import ExPolygon, Section
from lipro_core.settings import Setting, Settings
from lipro_core.technology import Technology
from lipro_core.testing.helpers import HookSet, RecordingSink
from lipro_core.toolpath import LayerPlan, Path


class BoxTechnology(Technology):
    name = "box"
    description = "traces the model's bounding box on every layer (for tests)"
    settings = machine_schema(
        [
            Setting("bed_size", "list", [100.0, 100.0], "mm", "bed width and depth", 1.0, 1000.0),
            Setting("speed", "float", 30.0, "mm/s", "tracing speed", 1.0, 300.0),
            Setting("delay", "float", 0.0, "s", "extra planning time per layer", 0.0, 10.0),
            Setting("label", "str", "box", "", "name written in the G-code header"),
        ],
        tuning={"max_height": {"default": 100.0, "maximum": 1000.0}},
    )
    outputs = frozenset({"gcode", "paths"})
    default_suffix = ".gcode"
    port_sink = "recording"
    default_profile = None

    def build_volume(self, settings: Settings) -> np.ndarray:
        w, d = settings.bed_size[:2]
        return np.array([[0.0, 0.0, 0.0], [w, d, settings.max_height]])

    def layer_count(self, job: Job) -> int:
        """Layers of ``layer_height`` up to the model's top (no slicing)."""
        height = float(job.model.bounds[1, 2] - job.model.bounds[0, 2])
        return max(0, math.ceil(height / job.settings.layer_height - 1e-9))

    def plan(self, job: Job, layers: range | None = None) -> Iterator[LayerPlan]:
        settings = job.settings
        (x0, y0, _), (x1, y1, _) = job.model.bounds
        ring = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=float)
        h = float(settings.layer_height)
        feed = settings.speed * 60
        for k in range(job.layer_count) if layers is None else layers:
            if settings.delay:
                time.sleep(settings.delay)
            z = (k + 1) * h
            section = plugins.process_section(
                Section(z - h / 2, k, (ExPolygon(ring),), (0,)), self, settings
            )
            contour = section.expolygons[0].contour if section.expolygons else ring
            path = Path("external_perimeter", contour, 0.4, h, settings.speed, True)
            moves = [f"G1 X{x:.3f} Y{y:.3f} F{feed:.0f}" for x, y in [*contour, contour[0]]]
            yield LayerPlan(
                k,
                z,
                h,
                (f";LAYER:{k}", f"G0 Z{z:.3f}", *moves),
                (path,),
                time=path.length / settings.speed,
                material=path.length * 0.4 * h,
            )

    def prologue(self, job: Job) -> list[str]:
        return [f"; {job.settings.label}", "G90", "G28"]

    def resume_prologue(self, job: Job, layer: int) -> list[str]:
        return [f"; {job.settings.label} resumed at layer {layer}", "G90", "G28 X Y"]

    def epilogue(self, job: Job) -> list[str]:
        return ["M84"]

    def abort(self, settings: Settings) -> list[str]:
        return ["M84"]


@hookimpl
def _technologies() -> list[Technology]:
    return [BoxTechnology()]


@hookimpl
def _sinks() -> list:
    return [RecordingSink]


#: The plugin object to install: ``installed(box_plugin, "box")``.
box_plugin = HookSet(lipro_technologies=_technologies, lipro_sinks=_sinks)
