"""The dlp technology: exposures, Z-stage G-code, LayerPlans from hand-made Sections, plugin."""

from __future__ import annotations

import numpy as np
import pytest
from lipro_dlp.settings import SCHEMA
from lipro_dlp.technology import DlpTechnology, exposure, stage_gcode

from lipro_core.errors import SettingsError
from lipro_core.plugin import hookimpl
from lipro_core.plugins import manager, sinks, technology
from lipro_core.printer.guard import Limits
from lipro_core.section import ExPolygon, Section


def settings(**values):
    return SCHEMA.resolve(("test", values))


def square(x0, y0, size):
    return np.array([[x0, y0], [x0 + size, y0], [x0 + size, y0 + size], [x0, y0 + size]], float)


def test_registered_as_a_plugin_with_its_sinks():
    tech = technology("dlp")
    assert isinstance(tech, DlpTechnology)
    assert tech.outputs == {"image", "gcode"}
    assert tech.port_sink == "projector" and tech.default_profile == "generic-dlp"
    found = sinks()
    assert found["sl1"].suffixes == (".sl1",) and found["pngzip"].suffixes == (".zip",)
    assert found["projector"].needs == {"image", "gcode"}


def test_build_volume_is_the_projected_area_times_max_height():
    vol = DlpTechnology().build_volume(
        settings(resolution_x=2560, resolution_y=1440, pixel_size=0.04725, max_height=150.0)
    )
    np.testing.assert_allclose(vol, [[0, 0, 0], [120.96, 68.04, 150.0]])


def test_exposure_bottom_layers_then_linear_fade():
    s = settings(bottom_exposure_time=30.0, exposure_time=10.0, bottom_layers=2, fade_layers=3)
    assert [exposure(k, s) for k in range(7)] == [30.0, 30.0, 25.0, 20.0, 15.0, 10.0, 10.0]
    no_fade = s.replace(fade_layers=0, bottom_layers=0)
    assert exposure(0, no_fade) == 10.0


def test_stage_gcode_lifts_returns_and_waits():
    s = settings(lift_distance=5.0, lift_speed=1.5, retract_speed=4.0)
    assert stage_gcode(0.35, s) == ("G1 Z5.350 F90", "G1 Z0.350 F240", "M400")
    assert stage_gcode(0.35, s.replace(lift_distance=0.0)) == ("G1 Z0.350 F240", "M400")


def test_plan_sections_builds_one_layer_plan_per_section():
    s = settings(
        resolution_x=200,
        resolution_y=100,
        pixel_size=0.1,
        first_layer_height=0.1,
        layer_height=0.05,
        bottom_layers=1,
        fade_layers=0,
        bottom_exposure_time=20.0,
        exposure_time=5.0,
        lift_distance=4.0,
        lift_speed=2.0,
        retract_speed=4.0,
        settle_time=0.5,
    )
    sections = [
        Section(0.05, 0, (ExPolygon(square(5, 5, 2)),), (0,)),
        Section(0.125, 1, (ExPolygon(square(5, 5, 1)),), (0,)),
    ]
    plans = list(DlpTechnology().plan_sections(sections, s))
    assert [p.index for p in plans] == [0, 1]
    assert [p.z for p in plans] == pytest.approx([0.1, 0.15])
    assert [p.height for p in plans] == pytest.approx([0.1, 0.05])
    assert [p.exposure for p in plans] == [20.0, 5.0]
    assert plans[1].gcode == ("G1 Z4.150 F120", "G1 Z0.150 F240", "M400")
    assert plans[0].image.shape == (100, 200)
    assert np.count_nonzero(plans[0].image) == 400 and np.count_nonzero(plans[1].image) == 100
    assert plans[0].info["lit_area"] == pytest.approx(4.0)
    assert [p.material for p in plans] == pytest.approx([4.0 * 0.1, 1.0 * 0.05])
    # layer 1: up from 0.1 to 4.15 at 2 mm/s, down 4 mm at 4 mm/s, settle, expose
    assert plans[1].time == pytest.approx(4.05 / 2 + 1.0 + 0.5 + 5.0)
    assert plans[0].time == pytest.approx(4.1 / 2 + 1.0 + 0.5 + 20.0)


def test_every_line_passes_the_guard():
    tech, s = DlpTechnology(), settings()
    limits = Limits.from_settings(tech, s)
    lines = (
        tech.start(None, s).prologue() + list(stage_gcode(12.3, s)) + tech.start(None, s).epilogue()
    )
    limits.check_all(lines)
    assert tech.start(None, s).prologue() == ["G21", "G90", "G28 Z", "M400"]
    assert tech.start(None, s).epilogue() == ["G1 Z150.0 F60", "M400", "M84"]
    assert tech.abort(s) == ["M410"]
    # resuming must not home Z: the part is on the plate
    assert tech.start(None, s).resume_prologue(5) == ["G21", "G90", "M400"]


def test_bad_placeholder_in_start_gcode_is_one_clear_error():
    s = settings(start_gcode="G1 Z{lift_hieght}")
    with pytest.raises(SettingsError, match="start_gcode.*lift_hieght"):
        DlpTechnology().start(None, s).prologue()


class _Blank:
    """A test plugin replacing every Section with an empty one."""

    @hookimpl
    def lipro_process_section(self, section, technology, settings):
        return Section(section.z, section.index, (), ())


def test_process_section_hook_can_replace_the_section():
    s = settings(resolution_x=40, resolution_y=40, pixel_size=0.5)
    sec = Section(0.025, 0, (ExPolygon(square(5, 5, 5)),), (0,))
    assert np.count_nonzero(next(DlpTechnology().plan_sections([sec], s)).image) == 100
    plugin = _Blank()
    manager().register(plugin)
    try:
        plan = next(DlpTechnology().plan_sections([sec], s))
    finally:
        manager().unregister(plugin)
    assert not plan.image.any() and plan.material == 0.0
