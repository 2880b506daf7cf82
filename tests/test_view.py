"""``lipro view``: the layer source, the headless pygame viewer, --png and --sheet."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from lipro_sim import viewer
from lipro_sim.viewer import LayerSource, Viewer
from PIL import Image
from test_sim_deposition import FakeFFF, section, solid_square_paths, square

from lipro_core.display import ALLOW_ENV
from lipro_core.errors import LiproError, SettingsError
from lipro_core.job import Job
from lipro_core.section import ExPolygon
from lipro_core.settings import Schema, Setting
from lipro_core.technology import Technology
from lipro_core.testing import box_mesh
from lipro_core.toolpath import LayerPlan

os.environ["SDL_VIDEODRIVER"] = "dummy"
pygame = pytest.importorskip("pygame")

COUNT = 25
ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(autouse=True)
def allow_dummy_display(monkeypatch):
    """The dummy driver is a screen only for tests (as for the dlp projector display)."""
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    monkeypatch.setenv(ALLOW_ENV, "1")


class CountingFFF(FakeFFF):
    """Square layers; remembers which layers were planned."""

    def __init__(self):
        self.planned = []

    def layer_count(self, job):
        return COUNT

    def plan(self, job, layers=None):
        for k in layers:
            self.planned.append(k)
            sec = section(ExPolygon(square(0, 0, 20, 20)))
            yield LayerPlan(
                k, 0.2 * (k + 1), 0.2, paths=tuple(solid_square_paths()), info={"section": sec}
            )


class FakeDLP(Technology):
    name = "dlp"
    settings = Schema(
        [Setting("layer_height", "float", 0.05, "mm"), Setting("pixel_size", "float", 0.05, "mm")]
    )

    def layer_count(self, job):
        return 4

    def plan(self, job, layers=None):
        for k in layers:
            img = np.zeros((60, 80), np.uint8)
            img[10 : 20 + k, 10:30] = 255
            yield LayerPlan(k, 0.05 * (k + 1), 0.05, image=img)


@pytest.fixture
def source():
    tech = CountingFFF()
    return LayerSource(Job(tech, None, tech.settings.resolve(), slicer=NoSlicing()), "cube.stl")


class NoSlicing:
    def section(self, k):
        raise AssertionError("sliced again although the plan carries its Section")


def post_keys(*keys):
    for key in keys:
        pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=key, mod=0, unicode=""))


def test_keys_step_through_the_layers_and_quit(source):
    v = Viewer(source, start=0, size=300)
    v.open()
    post_keys(
        pygame.K_RIGHT,
        pygame.K_UP,
        pygame.K_LEFT,
        pygame.K_PAGEUP,
        pygame.K_END,
        pygame.K_RIGHT,
        pygame.K_HOME,
        pygame.K_DOWN,
        pygame.K_PAGEDOWN,
        pygame.K_q,
        pygame.K_RIGHT,
    )
    shown = v.run()
    # END then RIGHT stays on 24; HOME then DOWN/PAGEDOWN stay on 0; q quits before the last key
    assert shown == [0, 1, 2, 1, 11, 24, 0]
    assert source.technology.planned == [0, 1, 2, 11, 24]  # each layer planned once (cached)


def test_window_shows_the_layer_picture(source):
    v = Viewer(source, start=3, size=300)
    v.open()
    try:
        v.show()
        screen = pygame.display.get_surface()
        shown = pygame.image.tobytes(screen, "RGB")
        assert shown == source.picture(3, 300).tobytes()
        assert "layer 3 of 25" in pygame.display.get_caption()[0]
    finally:
        pygame.display.quit()


def test_window_close_event_quits(source):
    v = Viewer(source, start=5, size=200)
    v.open()
    pygame.event.post(pygame.event.Event(pygame.QUIT))
    assert v.run() == [5]


def test_layer_bounds_are_checked(source):
    with pytest.raises(SettingsError, match=r"--layer 25: the model has 25 layers \(0 to 24\)"):
        Viewer(source, start=25)


def test_z_selects_the_layer_holding_it(source):
    zs = (0.0, 0.2, 0.21, 0.4, 0.41, 4.81, 5.0)
    assert [source.layer_at(z) for z in zs] == [0, 0, 1, 1, 2, 24, 24]


@pytest.mark.parametrize("z", [-5, -0.01, 5.01, 1000])
def test_z_outside_the_layers_is_one_clear_error(source, z):
    with pytest.raises(
        SettingsError, match=rf"^--z {z:g}: the model's 25 layers span z = 0 to 5 mm$"
    ):
        source.layer_at(z)


def test_dlp_layers_show_their_bitmap():
    tech = FakeDLP()
    src = LayerSource(Job(tech, None, tech.settings.resolve()), "part.p3d")
    img = src.picture(2, 400)
    from lipro_sim.preview import MARGIN

    top = img.info["body_top"] + MARGIN
    assert img.getpixel((MARGIN + 10, top + 21)) == (255, 255, 255)
    assert img.getpixel((MARGIN + 10, top + 22)) == (0, 0, 0)


def parse(argv):
    parser = argparse.ArgumentParser(prog="lipro")
    viewer.add_command(parser.add_subparsers())
    return parser.parse_args(argv)


def test_view_png_and_sheet_are_written(source, tmp_path, monkeypatch, capsys):
    seen = {}

    def fake_open(cls, path, tech, params, profile, overrides):
        seen.update(path=path, tech=tech, params=params, overrides=overrides)
        return source

    monkeypatch.setattr(LayerSource, "open", classmethod(fake_open))
    png, sheet = tmp_path / "l.png", tmp_path / "s.png"
    args = parse(
        [
            "view",
            "cube.stl",
            "--z",
            "1.0",
            "--png",
            str(png),
            "--sheet",
            str(sheet),
            "--sheet-layers",
            "5",
            "-D",
            "size=20",
            "--set",
            "infill_density=100",
            "--size",
            "300",
        ]
    )
    assert args.func(args) == 0
    assert seen == {
        "path": "cube.stl",
        "tech": "fff",
        "params": {"size": "20"},
        "overrides": ["infill_density=100"],
    }
    out = capsys.readouterr().out
    assert "layer 4 of 25" in out
    assert Image.open(png).tobytes() == source.picture(4, 300).tobytes()
    cell = source.picture(0, 320)
    assert Image.open(sheet).size == (4 * cell.width + 5 * 6, 2 * cell.height + 3 * 6)


def test_bad_arguments_are_one_clear_sentence(source, tmp_path):
    with pytest.raises(LiproError, match="expected name=value"):
        viewer.main(parse(["view", "x.stl", "-D", "blades"]))
    with pytest.raises(LiproError, match="cannot write the picture"):
        viewer._save(source.picture(0, 200), str(tmp_path / "missing" / "x.png"))


@pytest.fixture(scope="module")
def cube_stl(tmp_path_factory):
    path = tmp_path_factory.mktemp("view") / "cube.stl"
    box_mesh((20, 20, 20)).save_stl(path)
    return str(path)


def test_lipro_view_png_of_a_real_model(cube_stl, tmp_path):
    pytest.importorskip("lipro_fff.technology")
    from lipro_sim.preview import CAPTION_H, COLOURS, MARGIN

    from lipro_core.cli import main

    out = tmp_path / "layer.png"
    assert main(["view", cube_stl, "--layer", "2", "--png", str(out), "--size", "800"]) == 0
    img = Image.open(out).convert("RGB")
    # the cube is centred on the 220 mm bed: x, y in 100..120; the frame is that box ± 1 mm
    scale = (800 - 2 * MARGIN) / 22.0

    def at(x, y):
        return img.getpixel(
            (int(MARGIN + (x - 99) * scale), int(CAPTION_H + MARGIN + (121 - y) * scale))
        )

    assert at(100 + 0.225, 110) == COLOURS["external_perimeter"]
    assert at(99.5, 110) == (255, 255, 255)


def test_lipro_view_window_steps_on_a_real_model(cube_stl, monkeypatch):
    pytest.importorskip("lipro_fff.technology")
    from lipro_core.cli import main

    shown = []
    opened = Viewer.open

    def open_and_press(self):
        opened(self)
        post_keys(pygame.K_PAGEUP, pygame.K_END, pygame.K_LEFT, pygame.K_ESCAPE)

    monkeypatch.setattr(Viewer, "open", open_and_press)
    monkeypatch.setattr(Viewer, "run", lambda self, run=Viewer.run: shown.extend(run(self)))
    assert main(["view", cube_stl, "--z", "5"]) == 0
    assert shown == [24, 34, 99, 98]  # z = 5 mm is layer 24 (0.2 mm layers); 100 layers


def test_no_display_is_one_clear_error(source, monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "no-such-driver")
    with pytest.raises(LiproError, match="^no display: cannot open a viewer window .*--png FILE"):
        Viewer(source).open()


@pytest.mark.parametrize("driver", ["dummy", "offscreen"])
def test_headless_sdl_drivers_are_refused_outside_tests(source, monkeypatch, driver):
    monkeypatch.setenv("SDL_VIDEODRIVER", driver)
    monkeypatch.delenv(ALLOW_ENV)
    with pytest.raises(LiproError, match=rf"^no display: SDL's '{driver}' video driver .*--sheet"):
        Viewer(source).open()
    assert not pygame.display.get_init()


def test_lipro_view_with_no_display_exits_at_once_with_one_line(no_display_env):
    env = no_display_env
    code = "import sys; from lipro_core.cli import main; sys.exit(main())"
    done = subprocess.run(
        [sys.executable, "-c", code, "view", str(ROOT / "examples" / "cube.p3d")],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,  # it used to wait for window events forever
    )
    assert done.returncode != 0 and done.stdout == ""
    [line] = done.stderr.splitlines()  # no SDL or wayland noise before it
    assert line.startswith("lipro: error: no display: SDL's 'offscreen' video driver")
    assert line.endswith("use --png FILE or --sheet FILE to write pictures instead")


def test_the_section_comes_from_the_plan_without_slicing(source):
    assert source.section(3) is source.plan(3).info["section"]


def test_a_plan_without_a_section_comes_from_the_jobs_slicer():
    class Bare(CountingFFF):
        def plan(self, job, layers=None):
            for p in super().plan(job, layers):
                yield LayerPlan(p.index, p.z, p.height, paths=p.paths)

    asked = []

    class Slicer:
        def section(self, k):
            asked.append(k)
            return section(ExPolygon(square(0, 0, 10, 10)))

    tech = Bare()
    bare = LayerSource(Job(tech, None, tech.settings.resolve(), slicer=Slicer()), "cube.stl")
    assert bare.section(2).area == pytest.approx(100.0)
    assert bare.section(5).area == pytest.approx(100.0)
    bare.picture(5, 200)
    assert asked == [2, 5, 5]  # the Job's one Slicer, kept for the source's life
