"""The deposition check end to end: a 20 mm cube through the FFF technology."""

from __future__ import annotations

import json

import numpy as np
import pytest
import shapely
from lipro_sim.deposition import deposition_metrics

from lipro_core import model as model_mod
from lipro_core import plugins, profiles, runner
from lipro_core.slicing import Slicer
from lipro_core.testing import box_mesh

pytest.importorskip("lipro_fff.technology")


@pytest.fixture(scope="module")
def cube(tmp_path_factory):
    path = tmp_path_factory.mktemp("cube") / "cube.stl"
    box_mesh((20, 20, 20)).save_stl(path)
    return str(path)


def test_solid_cube_is_covered_once(cube, tmp_path):
    out = tmp_path / "report.json"
    summary = runner.run(cube, "sim", overrides=["infill_density=100"], output=str(out))
    report = json.loads(out.read_text())
    assert summary["layers"] == len(report["layers"]) == 100  # 20 mm at 0.2 mm
    assert report["coverage"] >= 0.99
    assert report["overlap"] <= 0.05
    assert report["outside"] <= 0.005
    assert min(e["coverage"] for e in report["layers"]) >= 0.99
    assert all(e["section_mm2"] == pytest.approx(400.0, abs=0.05) for e in report["layers"])
    assert report["filament_mm"] == pytest.approx(8000 / (np.pi * 1.75**2 / 4), rel=0.03)
    table = summary["deposition"].splitlines()  # the terminal's table under "deposition:"
    assert table[1].split() == ["layer", "z", "mm", "coverage", "overlap", "outside"]
    assert table[2].split()[:2] == ["all", f"{report['coverage']:.4f}"]
    assert len(table) == 3 + 1 + 5  # blank first line, head, totals, "worst 5 of 100", 5 rows


def test_a_dropped_perimeter_is_a_coverage_hole(cube):
    sim = plugins.technology("sim")
    settings = profiles.resolve(sim, None, ["infill_density=100"])
    model = model_mod.load(cube)
    model = runner.place(model, sim.build_volume(settings))
    k = 50
    layer = next(iter(sim.start(model, settings).plan(range(k, k + 1))))
    section = Slicer(model, settings.layer_height, settings.first_layer_height).section(k)
    inner = [i for i, p in enumerate(layer.paths) if p.kind == "perimeter"]
    assert inner, "the FFF plan has inner perimeters"
    drop = inner[0]
    kept = [p for i, p in enumerate(layer.paths) if i != drop]
    full = layer.info["deposition"]
    broken = deposition_metrics(section, kept, settings.raster)

    # the hole, by vector geometry: the dropped bead's footprint not under any other footprint
    def footprint(p):
        pts = np.vstack([p.points, p.points[:1]]) if p.closed else p.points
        return shapely.LineString(pts).buffer(p.width / 2)

    others = shapely.union_all([footprint(p) for p in kept if p.width > 0])
    hole = footprint(layer.paths[drop]).difference(others).intersection(section.to_shapely())
    assert hole.area > 5.0  # a real hole, most of a 0.45 mm loop around the cube
    grown = broken["uncovered_mm2"] - full["uncovered_mm2"]
    tolerance = layer.paths[drop].length * settings.raster  # a pixel along the loop
    assert grown == pytest.approx(hole.area, abs=tolerance)
    assert full["coverage"] - broken["coverage"] == pytest.approx(
        hole.area / 400, abs=tolerance / 400
    )
