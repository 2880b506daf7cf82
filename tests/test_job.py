"""The Job: one run's one Slicer, its layer rule, and going on at changed settings."""

from __future__ import annotations

from pathlib import Path

import pytest

from lipro_core import cli, plugins, profiles
from lipro_core.errors import SettingsError
from lipro_core.model import Component, Model
from lipro_core.placement import place
from lipro_core.slicing import Layers
from lipro_core.testing import box_mesh, count_slicers

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


@pytest.fixture
def slicers(monkeypatch):
    """Every Slicer built in this process while the test runs."""
    return count_slicers(monkeypatch)


@pytest.mark.parametrize(
    "tech, suffix, extra",
    [
        ("fff", ".gcode", ["--set", "workers=1"]),
        ("fff", ".gcode", ["--set", "skirts=2"]),  # the skirt check reads layer 0 too
        ("dlp", ".sl1", ["--set", "pixel_size=0.1"]),
        ("sim", ".json", []),  # sim plans with fff's technology on the same Job
    ],
)
def test_one_lipro_run_builds_one_slicer(slicers, tmp_path, tech, suffix, extra):
    out = tmp_path / f"cube{suffix}"
    args = ["-q", "run", "--tech", tech, str(EXAMPLES / "cube.p3d"), "-o", str(out), *extra]
    assert cli.main(args) == 0
    assert out.stat().st_size > 0
    assert len(slicers) == 1


def test_the_layer_rule():
    layers = Layers(0.1, 0.3)
    assert [layers.top(k) for k in range(3)] == [0.3, 0.3 + 0.1, 0.3 + 2 * 0.1]
    assert [layers.height(k) for k in range(3)] == [0.3, 0.1, 0.1]
    assert layers.cut_z(0) == 0.15 and layers.cut_z(2) == pytest.approx(0.45)
    assert [layers.count(z) for z in (0.15, 0.151, 0.35, 0.351)] == [0, 1, 1, 2]
    assert Layers.of({"layer_height": 0.2, "first_layer_height": 0.0}) == Layers(0.2, 0.2)
    assert Layers.of({"layer_height": 0.2}) == Layers(0.2, 0.2)


@pytest.fixture
def job():
    fff = plugins.technology("fff")
    settings = profiles.resolve(fff, overrides=["workers=1", "top_layers=2", "bottom_layers=2"])
    model = Model((Component(box_mesh((20, 20, 3))),), source="box")
    return fff.start(place(model, fff.build_volume(settings)), settings)


def test_the_job_slices_once_for_its_count_checks_and_plan(job, slicers):
    assert job.layer_count == 15  # 0.2 mm, then 0.2 mm layers up to 3 mm
    job.check()
    assert len(list(job.plan(range(0, 3)))) == 3
    assert len(slicers) == 1 and job.slicer is slicers[0]


def test_with_settings_goes_on_at_the_changed_values_with_the_same_slicer(job, slicers):
    before = list(job.plan())
    denser = job.with_settings({"infill_density": 80.0})
    assert denser.slicer is job.slicer and len(slicers) == 1
    assert denser.settings["infill_density"] == 80.0 and job.settings["infill_density"] == 20.0
    rest = list(denser.plan(range(6, job.layer_count)))
    assert [p.index for p in rest] == list(range(6, 15))
    assert rest[0].gcode != before[6].gcode  # denser infill from layer 6 on
    fresh = plugins.technology("fff").start(job.model, denser.settings)
    assert [p.gcode for p in rest] == [p.gcode for p in fresh.plan(range(6, 15))]
    also = job.with_settings(overrides=["print_speed=40"])
    assert also.settings["print_speed"] == 40.0 and also.slicer is job.slicer


@pytest.mark.parametrize(
    "key, value",
    [
        ("layer_height", 0.15),
        ("first_layer_height", 0.3),
        ("nozzle_diameter", 0.6),
        ("filament_diameter", 2.85),
    ],
)
def test_with_settings_refuses_what_the_layers_made_fix(job, key, value):
    with pytest.raises(SettingsError) as err:
        job.with_settings({key: value})
    assert str(err.value) == (
        f"setting {key!r} cannot change while a job goes on ({job.settings[key]!r} -> "
        f"{value!r}): the layers already made fix it; start a new job instead"
    )


def test_with_settings_checks_values_and_the_technologys_checks(job):
    with pytest.raises(SettingsError, match="'infill_density'.*150"):
        job.with_settings({"infill_density": 150.0})
    with pytest.raises(SettingsError, match="above max_speed"):
        job.with_settings({"print_speed": 400.0})


def test_the_script_namespace():
    import lipro_core
    from lipro_core import p3d

    namespace: dict = {}
    exec("from lipro_core import *", namespace)
    names = set(namespace) - {"__builtins__"}
    assert names == {*p3d.__all__, "LIPRO"}
    assert namespace["LIPRO"] is p3d and namespace["sweep"] is p3d.sweep
    assert {"sweep", "param", "UNION", "np", "ModelError"} <= names
    assert "hookimpl" not in names and lipro_core.LIPRO is p3d


def test_layer_plans_one_layer_as_the_whole_plan_does(job):
    whole = list(job.plan())
    alone = job.layer(3)
    # the same layer (only the travel in from the layer before may differ)
    assert (alone.index, alone.z) == (whole[3].index, whole[3].z)
    assert alone.material == pytest.approx(whole[3].material, rel=1e-9)
    assert sorted(p.kind for p in alone.paths) == sorted(p.kind for p in whole[3].paths)
