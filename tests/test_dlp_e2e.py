"""End to end: examples/impeller.p3d through the runner into an SL1 archive."""

from __future__ import annotations

import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from lipro_core import model as models
from lipro_core import plugins, profiles, runner

IMPELLER = Path(__file__).resolve().parents[1] / "examples" / "impeller.p3d"
CONFIG_KEYS = {
    "action",
    "jobDir",
    "expTime",
    "expTimeFirst",
    "numFade",
    "layerHeight",
    "printTime",
    "usedMaterial",
    "numFast",
    "numSlow",
    "printerModel",
    "printProfile",
    "materialName",
}


def test_impeller_sl1_has_the_right_keys_layer_count_and_image_size(tmp_path):
    params = {"diameter": 50.0, "height": 30.0}
    overrides = ["layer_height=0.25", "first_layer_height=0.25"]
    out = tmp_path / "impeller.sl1"
    summary = runner.run(IMPELLER, "dlp", params, "prusa-sl1", overrides, output=out)

    tech = plugins.technology("dlp")
    s = profiles.resolve(tech, "prusa-sl1", overrides)
    placed = runner.place(models.load(IMPELLER, params), tech.build_volume(s), True)
    count = tech.start(placed, s).layer_count
    assert count == 120  # 30 mm in 0.25 mm layers

    with zipfile.ZipFile(out) as z:
        assert z.testzip() is None
        names = z.namelist()
        pngs = sorted(n for n in names if n.endswith(".png"))
        assert pngs == [f"impeller{k:05d}.png" for k in range(count)]
        config = dict(line.split(" = ", 1) for line in z.read("config.ini").decode().splitlines())
        assert set(config) >= CONFIG_KEYS
        with z.open(pngs[count // 2]) as f:
            middle = Image.open(f)
            middle.load()
    assert middle.mode == "L" and middle.size == (1440, 2560)
    lit = np.asarray(middle) > 127
    # the part is centred on the plate: its lit pixels straddle the image centre
    rows, cols = np.nonzero(lit)
    assert abs((rows.min() + rows.max()) / 2 - 1280) < 40
    assert abs((cols.min() + cols.max()) / 2 - 720) < 40
    ml = float(config["usedMaterial"])
    assert ml == pytest.approx(summary["material_ml"], abs=1e-3)
    assert 0 < ml < np.pi * 25**2 * 30 / 1000  # less than the enclosing cylinder
    assert summary["layers"] == count


def test_port_sim_shows_every_layer_on_the_virtual_projector(tmp_path, monkeypatch):
    from lipro_dlp import projector

    part = tmp_path / "disc.p3d"
    part.write_text(
        "from lipro_core import *\n"
        "PL = [sweep(circle(5, 64), circle(5, 64), np.array([[0, 0, 0], [0, 0, 0.5]]))]\n"
        "OL = [1]\n"
    )
    opened = []

    def spy(target, settings):
        display = original(target, settings)
        display.keep_images = True
        opened.append(display)
        return display

    original = projector.open_display
    monkeypatch.setattr(projector, "open_display", spy)
    overrides = [
        "exposure_time=0.02",
        "bottom_exposure_time=0.05",
        "bottom_layers=2",
        "fade_layers=0",
        "settle_time=0",
        "lift_distance=0.5",
        "lift_speed=50",
        "retract_speed=50",
        "max_speed=60",
    ]
    summary = runner.run(part, "dlp", None, None, overrides, port="sim")
    assert summary["layers"] == 10
    (display,) = opened
    assert display.closed and len(display.frames) == 10
    tech = plugins.technology("dlp")
    s = profiles.resolve(tech, None, overrides)
    placed = runner.place(models.load(part), tech.build_volume(s), True)
    for frame, plan in zip(display.frames, tech.start(placed, s).plan(), strict=True):
        np.testing.assert_array_equal(frame.image, plan.image)
        assert frame.duration == plan.exposure  # simulated time: exactly the plan
    assert display.frames[0].lit_pixels == pytest.approx(np.pi * 5**2 / 0.05**2, rel=0.01)


def test_a_20mm_cube_over_port_sim_takes_simulated_time(monkeypatch):
    """generic-dlp: 400 layers, 35 s bottom, 5 fade layers, 8 s: 56 min of light, not waited."""
    from lipro_sim.projector import last_projector

    slept, sleep = [], time.sleep

    def short_sleeps_only(seconds):  # model loading polls its child in ms steps
        slept.append(seconds)
        sleep(min(seconds, 0.01))

    monkeypatch.setattr(time, "sleep", short_sleeps_only)
    cube = Path(__file__).resolve().parent.parent / "examples" / "cube.p3d"
    summary = runner.run(cube, "dlp", None, None, [], port="sim")
    display = last_projector()
    assert summary["layers"] == 400 and display.closed and len(display.frames) == 400
    fade = [35 - 27 * k / 6 for k in range(1, 6)]  # 30.5, 26, 21.5, 17, 12.5
    assert [f.duration for f in display.frames] == [35.0] * 3 + fade + [8.0] * 392
    assert display.waits[:4] == [1.0, 35.0, 1.0, 35.0]  # settle_time, exposure, ...
    assert display.clock() == 400 * 1.0 + 3 * 35 + sum(fade) + 392 * 8
    assert max(slept, default=0.0) < 1.0  # no settle_time (1 s) or exposure was really waited
