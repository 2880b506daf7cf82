"""The ``sim`` technology: FFF's plan of a Job, each layer's deposit checked on a raster."""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterator
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np
from lipro_sim.deposition import bead_volume, deposition_metrics, path_lengths
from lipro_sim.gcodefile import read_gcode

from lipro_core.plugin import ABSENT, LayerPlan, Schema, Setting, Settings, Technology

if TYPE_CHECKING:
    from lipro_core.plugin import Job, Section

SIM_SETTINGS = Schema(
    [
        Setting(
            "raster",
            "float",
            0.025,
            "mm",
            "pixel size of the deposition check's raster",
            minimum=0.01,
            maximum=0.1,
        ),
        Setting(
            "gcode",
            "str",
            "",
            "",
            "check this G-code file's beads against the model's sections instead of FFF's plan",
        ),
    ]
)


class SimTechnology(Technology):
    """``sim``: plans with the FFF technology, then checks each layer's deposit on a raster."""

    name = "sim"
    description = (
        "deposition check of the FFF tool paths (coverage, overlap, outside) -> report.json"
    )
    outputs = frozenset({"paths", "deposition"})
    default_suffix = ".json"
    port_sink = None
    default_profile = "generic-marlin"

    @staticmethod
    def fff() -> Technology:
        from lipro_core.plugins import technology

        return technology("fff")

    @property
    def settings(self) -> Schema:  # type: ignore[override]
        return self.fff().settings + SIM_SETTINGS

    def build_volume(self, settings: Settings) -> np.ndarray:
        return self.fff().build_volume(settings)

    def resolution(self, settings: Settings) -> float:
        return self.fff().resolution(settings)

    def layer_count(self, job: Job) -> int:
        return self.fff().layer_count(job)

    def check(self, job: Job) -> None:
        """FFF's checks (the paths checked are FFF's); with ``gcode`` set, that it reads."""
        self.fff().check(job)
        if job.settings.get("gcode"):
            read_gcode(job.settings["gcode"])

    def plan(self, job: Job, layers: range | None = None) -> Iterator[LayerPlan]:
        """FFF's LayerPlans of the same Job (its one Slicer), each with
        ``info["deposition"]`` holding its report entry and ``info["section"]`` the
        Section checked (the FFF plan's own, else the Job's Slicer's); with the setting
        ``gcode``, a file's layers instead (``file_plan``)."""
        if job.settings.get("gcode"):
            yield from file_plan(job, layers)
            return
        for plan in self.fff().plan(job, layers):
            section = plan.info.get("section")
            if section is None:
                section = job.slicer.section(plan.index)
            deposition = layer_report(plan, section, job.settings)
            yield replace(plan, info={**plan.info, "section": section, "deposition": deposition})


def file_plan(job: Job, layers: range | None = None) -> Iterator[LayerPlan]:
    """The layers of the G-code file ``job.settings["gcode"]`` checked against the model's
    own Sections (the Job's Slicer, not FFF's planner): one LayerPlan per model layer with
    the file's beads at the model's layer height, ``info["deposition"]`` its report entry.
    A layer the file lacks has no paths (coverage 0); one warning at the end names them."""
    settings = job.settings
    source = settings["gcode"]
    gcode = read_gcode(source, float(settings.get("filament_diameter", 1.75)))
    slicer = job.slicer
    missing = []
    for k in range(len(slicer)) if layers is None else layers:
        z, height, section = slicer.top(k), slicer.height(k), slicer.section(k)
        found = gcode.layer(k, z)
        info: dict = {"section": section}
        if found is None:
            missing.append(k)
            plan = LayerPlan(k, z, height)
            info[ABSENT] = "missing from the G-code"  # our warning, not the mesh's
        else:
            plan = LayerPlan(k, z, height, paths=found.paths(height), material=found.material)
        yield replace(plan, info={**info, "deposition": layer_report(plan, section, settings)})
    if missing:
        warnings.warn(
            f"{source}: {_count(missing)} of the model missing from the G-code, left uncovered: "
            f"{spans(missing)}",
            GcodeCheckWarning,
            stacklevel=2,
        )


class GcodeCheckWarning(UserWarning):
    """The G-code file checked lacks layers of the model."""


def _count(indices: list[int]) -> str:
    return f"{len(indices)} layer{'' if len(indices) == 1 else 's'}"


def spans(indices: list[int]) -> str:
    """Layer numbers as ranges: ``5, 9–12``."""
    out, first = [], None
    for i, k in enumerate(indices):
        if first is None:
            first = k
        if i + 1 == len(indices) or indices[i + 1] != k + 1:
            out.append(str(k) if first == k else f"{first}–{k}")
            first = None
    return "layer " + out[0] if len(out) == 1 and "–" not in out[0] else "layers " + ", ".join(out)


def layer_report(plan: LayerPlan, section: Section, settings: Settings) -> dict:
    """One layer's report entry: the deposition metrics, travel, time and filament."""
    metrics = deposition_metrics(section, plan.paths, settings["raster"])
    extruded, travel = path_lengths(plan.paths)
    volume = plan.material if plan.material > 0 else bead_volume(plan.paths)
    d = float(settings.get("filament_diameter", 1.75))
    return {
        "index": plan.index,
        "z": round(plan.z, 6),
        **metrics,
        "extruded_mm": extruded,
        "travel_mm": travel,
        "time_s": plan.time,
        "material_mm3": volume,
        "filament_mm": volume / (math.pi * d * d / 4.0),
    }
