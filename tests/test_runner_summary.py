"""The run summary: layers, time and material for every technology; FFF filament m and g."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lipro_core import cli, runner
from lipro_core.technology import Technology, Totals
from lipro_core.testing import box_mesh
from lipro_core.toolpath import LayerPlan

FFF = ["layer_height=0.4", "first_layer_height=0.4", "perimeters=2", "infill_density=20"]
DLP = ["layer_height=0.5", "first_layer_height=0.5", "antialias=1"]


@pytest.fixture
def cube(tmp_path):
    path = tmp_path / "cube.stl"
    box_mesh((10, 10, 2)).save_stl(path)
    return path


def test_totals_sum_time_material_and_numeric_info_only():
    totals = Totals()
    totals.add(LayerPlan(0, 0.2, 0.2, time=1.5, material=2.0, info={"mass": 0.25, "ok": True}))
    totals.add(LayerPlan(1, 0.4, 0.2, time=2.5, material=3.0, info={"mass": 0.5, "name": "x"}))
    assert (totals.layers, totals.time, totals.material) == (2, 4.0, 5.0)
    assert totals.info == {"mass": 0.75}  # bools and strings are not summed


def test_default_summary_units_and_shared_info_keys():
    info = {"filament_length": 1234.25, "mass": 3.104, "purge_mm": 7.0, "lit_area": 5.0}
    totals = Totals(3, 61.25, 2500.0, info)
    assert Technology().summary(totals, {}) == {
        "estimated_time_s": 61.2,
        "material_ml": 2.5,
        "filament_m": 1.234,
        "mass_g": 3.1,
        "purge_mm": 7.0,  # an info key with a unit suffix is its own total; lit_area is not
    }


def _layers(tech: str, cube, overrides) -> list[LayerPlan]:
    work = runner.setup(cube, tech, overrides=overrides)
    return list(work.technology.start(work.model, work.settings).plan())


def test_fff_summary_is_the_exact_sum_of_its_layers(cube, tmp_path):
    layers = _layers("fff", cube, FFF)
    summary = runner.run(cube, "fff", overrides=FFF, output=tmp_path / "cube.gcode")
    assert summary["layers"] == len(layers) == 5
    assert summary["estimated_time_s"] == round(sum(p.time for p in layers), 1)
    material = sum(p.material for p in layers)
    assert summary["material_ml"] == round(material / 1000, 3)
    length = sum(p.info["filament_length"] for p in layers)
    assert summary["filament_m"] == round(length / 1000, 3)
    assert summary["mass_g"] == round(sum(p.info["mass"] for p in layers), 2)
    # and they agree with each other: 1.75 mm filament, PLA 1.24 g/cm³
    assert length == pytest.approx(material / (math.pi * 1.75**2 / 4), rel=1e-9)
    assert summary["mass_g"] == pytest.approx(material / 1000 * 1.24, abs=0.006)
    assert 0.1 < summary["material_ml"] < 0.2  # a 10 x 10 x 2 mm part, 2 shells, 20 % infill


def test_fff_summary_is_printed_with_units(cube, tmp_path, capsys):
    out_file = tmp_path / "c.gcode"
    argv = ["run", "--tech", "fff", str(cube), "-o", str(out_file)]
    assert cli.main(argv + [a for s in FFF for a in ("--set", s)]) == 0
    out = capsys.readouterr().out
    layers = _layers("fff", cube, FFF)
    metres = round(sum(p.info["filament_length"] for p in layers) / 1000, 3)
    grams = round(sum(p.info["mass"] for p in layers), 2)
    assert "layers: 5\n" in out
    assert f"filament: {metres:g} m\n" in out and f"mass: {grams:g} g\n" in out
    assert "estimated time: " in out and " ml\n" in out


def test_dlp_summary_gives_resin_ml_and_print_time(cube, tmp_path):
    layers = _layers("dlp", cube, DLP)
    summary = runner.run(cube, "dlp", overrides=DLP, output=tmp_path / "cube.sl1")
    assert summary["layers"] == len(layers) == 4
    assert summary["estimated_time_s"] == round(sum(p.time for p in layers), 1)
    assert summary["material_ml"] == round(sum(p.material for p in layers) / 1000, 3)
    lit = np.array([np.count_nonzero(p.image) for p in layers])
    assert summary["material_ml"] == pytest.approx(0.2, rel=0.02)  # 10 x 10 x 2 mm of resin
    assert np.all(lit == lit[0])
