"""The ``hello`` technology and the ``outline`` sink."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from lipro_core.plugin import (
    Job,
    LayerPlan,
    Path,
    Setting,
    Settings,
    Sink,
    Technology,
    machine_schema,
    process_section,
)


class OutlineTechnology(Technology):
    """Slices the model and hands every layer's contours and holes on as closed paths."""

    name = "hello"
    description = "each layer's outline (contours and holes) as text; the plugin-guide example"
    # the core's machine settings (layer heights, max_height, the guard's limits...), with
    # this technology's own defaults where they differ, then its own settings
    settings = machine_schema(
        [
            Setting(
                "bed_size", "list", [200.0, 200.0], "mm", "width and depth of the bed", 1, 2000
            ),
            Setting("decimals", "int", 3, "", "digits after the point in the text", 0, 6),
        ],
        tuning={"layer_height": {"default": 0.5}, "max_height": {"maximum": 2000.0}},
    )
    outputs = frozenset({"paths"})
    default_suffix = ".txt"
    port_sink = None  # no machine: it only writes files
    default_profile = None  # the schema defaults are the profile

    def build_volume(self, settings: Settings) -> np.ndarray:
        width, depth = settings.bed_size[:2]
        return np.array([[0.0, 0.0, 0.0], [width, depth, settings.max_height]])

    def plan(self, job: Job, layers: range | None = None) -> Iterator[LayerPlan]:
        slicer = job.slicer  # the job's one Slicer, at the settings' layer heights
        for k in range(len(slicer)) if layers is None else layers:
            section = process_section(slicer.section(k), self, job.settings)
            paths = []
            for ex in section.expolygons:
                paths.append(Path("external_perimeter", ex.contour, closed=True))
                paths.extend(Path("perimeter", hole, closed=True) for hole in ex.holes)
            yield LayerPlan(k, slicer.top(k), slicer.height(k), paths=tuple(paths))


class OutlineSink(Sink):
    """Writes one block of lines per layer: ``layer K z=Z`` then one line per ring."""

    name = "outline"
    description = "layer outlines as text"
    suffixes = (".txt",)
    needs = frozenset({"paths"})
    technologies = frozenset({"hello"})  # it reads the hello settings (decimals)

    def open(self, prologue: list[str]) -> None:
        self.file = open(self.target, "w", encoding="utf-8")  # noqa: SIM115
        self.rings = 0
        self.file.write(f"# outline of {self.model.source or 'a model'}\n")

    def write(self, layer: LayerPlan) -> None:
        d = self.settings.decimals
        self.file.write(f"layer {layer.index} z={layer.z:.{d}f}\n")
        for p in layer.paths:
            points = " ".join(f"{x:.{d}f},{y:.{d}f}" for x, y in p.points)
            kind = "contour" if p.kind == "external_perimeter" else "hole"
            self.file.write(f"  {kind} {points}\n")
            self.rings += 1

    def close(self, epilogue: list[str]) -> dict:
        self.file.close()
        return {"output": self.target, "rings": self.rings}

    def abort(self, reason: str) -> None:
        if getattr(self, "file", None) is not None:
            self.file.close()
