"""Projector: pygame display read back headless, layer cycle, abort order, virtual projector."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import numpy as np
import pytest
from lipro_dlp import projector
from lipro_dlp.display import PygameDisplay, check_mode
from lipro_dlp.settings import SCHEMA
from lipro_dlp.technology import DlpTechnology
from lipro_sim.projector import VirtualProjector, realtime_option

from lipro_core.display import ALLOW_ENV
from lipro_core.errors import MachineError, SettingsError
from lipro_core.section import ExPolygon, Section
from lipro_core.toolpath import LayerPlan


@pytest.fixture(autouse=True)
def headless(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    monkeypatch.setenv(ALLOW_ENV, "1")


def settings(**values):
    base = dict(
        resolution_x=64,
        resolution_y=48,
        pixel_size=1.0,
        settle_time=0.02,
        bottom_layers=1,
        bottom_exposure_time=0.08,
        exposure_time=0.03,
        fade_layers=0,
        lift_distance=2.0,
    )
    return SCHEMA.resolve(("test", {**base, **values}))


def plans(s, n=3):
    def square(k):
        a = 10 + 4 * k
        return np.array([[a, 10], [a + 12, 10], [a + 12, 30 - k], [a, 30 - k]], float)

    sections = [Section(0.025 + 0.05 * k, k, (ExPolygon(square(k)),), (0,)) for k in range(n)]
    return list(DlpTechnology().plan_sections(sections, s))


class FakeStage:
    """Records what a LineSender would send, with the time of each call."""

    def __init__(self, log):
        self.log = log

    def send(self, line):
        self.log.append(("send", line, time.monotonic()))

    def wait_idle(self, timeout=None):
        self.log.append(("idle", None, time.monotonic()))
        return True

    def send_now(self, lines, timeout=3.0):
        self.log.append(("send_now", tuple(lines), time.monotonic()))
        return True

    def close(self):
        self.log.append(("close stage", None, time.monotonic()))


class SpyDisplay(PygameDisplay):
    """The real pygame display, reading the screen back after every flip."""

    def __init__(self, size, log):
        self.log = log
        self.shown = []
        super().__init__(size)

    def show(self, image):
        import pygame

        t = super().show(image)
        self.shown.append(pygame.surfarray.array3d(self.screen).transpose(1, 0, 2))
        self.log.append(("show", len(self.shown) - 1, t))
        return t

    def blank(self):
        super().blank()
        self.log.append(("blank", None, time.monotonic()))


def test_pygame_display_shows_the_bitmap_pixel_for_pixel():
    rng = np.random.default_rng(7)
    image = rng.integers(0, 256, (48, 64), dtype=np.uint8)
    import pygame

    display = PygameDisplay((64, 48))
    try:
        assert display.size == (64, 48)
        display.show(image)
        back = pygame.surfarray.array3d(display.screen).transpose(1, 0, 2)
        for channel in range(3):
            np.testing.assert_array_equal(back[..., channel], image)
        display.blank()
        assert not pygame.surfarray.array3d(display.screen).any()
        with pytest.raises(MachineError, match="does not fit the 64×48 projector"):
            display.show(image.T.copy())
    finally:
        display.close()


def test_headless_sdl_drivers_are_refused_outside_tests(monkeypatch):
    monkeypatch.delenv(ALLOW_ENV)
    with pytest.raises(MachineError, match="driver 'dummy' shows nothing"):
        PygameDisplay((64, 48))


def test_a_display_in_another_mode_is_refused():
    check_mode((1920, 1080), (1920, 1080), 0)
    with pytest.raises(MachineError, match="display 1 runs at 1280×720 px .* 1920×1080 px"):
        check_mode((1280, 720), (1920, 1080), 1)


def test_open_display_hook_sim_is_virtual_anything_else_pygame():
    s = settings(image_rotate=90)
    virtual = projector.open_display("sim", s)
    assert isinstance(virtual, VirtualProjector) and virtual.size == (48, 64)
    real = projector.open_display("/dev/ttyACM0", s)
    try:
        assert isinstance(real, PygameDisplay) and real.size == (48, 64)
    finally:
        real.close()


def run_job(monkeypatch, s, layer_plans, display):
    log = display.log
    monkeypatch.setattr(projector, "open_stage", lambda target, settings: FakeStage(log))
    monkeypatch.setattr(projector, "open_display", lambda target, settings: display)
    tech = DlpTechnology()
    sink = projector.ProjectorSink("/dev/ttyACM0", tech, s, None)
    sink.open(tech.start(None, s).prologue())
    for plan in layer_plans:
        sink.write(plan)
    return sink, sink.close(tech.start(None, s).epilogue())


def test_layer_cycle_moves_waits_settles_exposes_and_blanks_in_order(monkeypatch):
    s = settings()
    layer_plans = plans(s, 3)
    display = SpyDisplay((64, 48), [])
    sink, summary = run_job(monkeypatch, s, layer_plans, display)
    log = display.log
    sent = [entry[1] for entry in log if entry[0] == "send"]
    tech = DlpTechnology()
    expected = tech.start(None, s).prologue() + [g for p in layer_plans for g in p.gcode]
    assert sent == expected + tech.start(None, s).epilogue()
    # the frames, read back from the screen, are the bitmaps, in order
    assert len(display.shown) == 3
    for frame, plan in zip(display.shown, layer_plans, strict=True):
        np.testing.assert_array_equal(frame[..., 0], plan.image)
    kinds = [entry[0] for entry in log]
    for k, plan in enumerate(layer_plans):
        show = [i for i, e in enumerate(log) if e[0] == "show"][k]
        idle = max(i for i in range(show) if kinds[i] == "idle")
        last_move = max(i for i in range(show) if kinds[i] == "send")
        assert log[last_move][1] == "M400" and last_move < idle < show
        assert kinds[show + 1] == "blank"
        assert log[show][2] - log[idle][2] >= s.settle_time  # settled before the flip
        assert log[show + 1][2] - log[show][2] >= plan.exposure  # exposed from the flip
    assert [round(e, 2) for e in (p.exposure for p in layer_plans)] == [0.08, 0.03, 0.03]
    assert all(m >= p.exposure for m, p in zip(sink.exposures, layer_plans, strict=True))
    assert summary["layers"] == 3
    assert kinds[-1] == "close stage"


def test_abort_blanks_the_projector_before_stopping_the_stage(monkeypatch):
    log = []

    class LoggingProjector(VirtualProjector):
        def blank(self):
            super().blank()
            log.append(("blank", None, time.monotonic()))

        def close(self):
            super().close()
            log.append(("close display", None, time.monotonic()))

    display = LoggingProjector((64, 48))
    display.log = log
    s = settings()
    monkeypatch.setattr(projector, "open_stage", lambda target, settings: FakeStage(log))
    monkeypatch.setattr(projector, "open_display", lambda target, settings: display)
    sink = projector.ProjectorSink("sim", DlpTechnology(), s, None)
    sink.open([])
    display.show(plans(s, 1)[0].image)  # as if interrupted mid-exposure
    log.clear()
    sink.abort("Ctrl-C")
    assert [e[0] for e in log] == ["blank", "send_now", "close stage", "close display"]
    assert log[1][1] == ("M410",)
    assert not display.is_lit and display.frames[0].duration is not None


def test_wrong_display_size_or_bad_line_sends_nothing(monkeypatch):
    log = []
    monkeypatch.setattr(projector, "open_stage", lambda target, settings: FakeStage(log))
    monkeypatch.setattr(projector, "open_display", lambda t, s: VirtualProjector((32, 32)))
    s = settings()
    sink = projector.ProjectorSink("sim", DlpTechnology(), s, None)
    with pytest.raises(MachineError, match="32×32 px but the job's images are 64×48 px"):
        sink.open(["G28 Z"])
    assert log == []
    monkeypatch.setattr(projector, "open_display", lambda t, s: VirtualProjector((64, 48)))
    sink.open([])
    with pytest.raises(MachineError):
        sink.write(LayerPlan(0, 0.05, 0.05, gcode=("G1 Z999 F60",), image=plans(s, 1)[0].image))
    assert not any(e[0] == "send" and "Z999" in e[1] for e in log)


def test_virtual_projector_records_frames_and_durations():
    s = settings(image_rotate=270)
    vp = VirtualProjector.for_settings(s, keep_images=True)
    assert vp.size == (48, 64)
    a = np.zeros((64, 48), np.uint8)
    a[3:5, 7] = 255
    vp.wait(1.5)
    t0 = vp.show(a)
    vp.wait(0.02)
    vp.wait(0.01)
    vp.blank()
    vp.show(np.zeros((64, 48), np.uint8))
    vp.close()
    first, second = vp.frames
    # simulated time: nothing slept, the clock advanced by the waits, recorded exactly
    assert t0 == 1.5 and vp.clock() == 1.53 and vp.waits == [1.5, 0.02, 0.01]
    assert first.shown == t0 and first.duration == 0.03 and first.lit_pixels == 2
    np.testing.assert_array_equal(first.image, a)
    assert second.duration is not None and second.lit_pixels == 0
    assert first.digest != second.digest and vp.blanks == 1
    with pytest.raises(MachineError, match="closed"):
        vp.show(a)
    with pytest.raises(MachineError, match="does not fit the 48×64"):
        VirtualProjector((48, 64)).show(a.T.copy())


def test_realtime_virtual_projector_really_waits():
    vp = VirtualProjector((4, 4), realtime=True)
    before = time.monotonic()
    shown = vp.show(np.zeros((4, 4), np.uint8))
    vp.wait(0.02)
    vp.blank()
    assert before <= shown and vp.frames[0].duration >= 0.02 and vp.waits == [0.02]


def test_sim_port_realtime_option():
    assert [realtime_option(t) for t in ("sim", "sim:", "sim:?fault=3", "sim:?realtime=1")] == [
        False,
        False,
        False,
        True,
    ]
    assert realtime_option("sim:?lost_ok=5&realtime=0") is False
    assert VirtualProjector.for_target("sim:?realtime=1", settings()).realtime
    with pytest.raises(SettingsError, match=r"realtime='soon'; use realtime=1 or 0"):
        realtime_option("sim:?realtime=soon")


def test_on_the_virtual_projector_the_cycle_takes_simulated_time(monkeypatch):
    s = settings(settle_time=2.0, bottom_exposure_time=30.0, exposure_time=6.0)
    layer_plans = plans(s, 3)
    display = VirtualProjector((64, 48))
    display.log = []

    def no_sleep(seconds):
        raise AssertionError(f"slept {seconds} s in simulated time")

    monkeypatch.setattr(time, "sleep", no_sleep)  # 44 s of settling and light, none waited
    sink, summary = run_job(monkeypatch, s, layer_plans, display)
    assert display.waits == [2.0, 30.0, 2.0, 6.0, 2.0, 6.0]  # settle, then the exposure
    assert [f.duration for f in display.frames] == [30.0, 6.0, 6.0]
    assert [f.shown for f in display.frames] == [2.0, 34.0, 42.0]
    assert sink.exposures == [30.0, 6.0, 6.0] and summary["exposure_s"] == 42.0


ROOT = Path(__file__).resolve().parent.parent


def test_no_display_for_the_projector_is_lipros_one_line_on_stderr(tmp_path, no_display_env):
    env = no_display_env
    code = "import sys; from lipro_core.cli import main; sys.exit(main())"
    cube = str(ROOT / "examples" / "cube.p3d")
    done = subprocess.run(
        [sys.executable, "-c", code, "run", "-q", "--tech", "dlp", cube, "--port", "/dev/ttyACM9"],
        env=env,
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode != 0
    [line] = done.stderr.splitlines()  # no "error: XDG_RUNTIME_DIR is invalid" from wayland
    assert line.startswith("lipro: error: SDL video driver 'offscreen' shows nothing")


def test_a_display_of_the_old_interface_gets_real_waits(monkeypatch):
    """A plugin's display without ``wait``/``clock`` still works: real time.sleep."""

    class OldDisplay:
        size = (64, 48)

        def __init__(self):
            self.log = []

        def show(self, image):
            return time.monotonic()

        def blank(self):
            pass

        def close(self):
            pass

    slept, sleep = [], time.sleep
    monkeypatch.setattr(time, "sleep", lambda s: (slept.append(s), sleep(s)))
    s = settings(settle_time=0.01)
    layer_plans = plans(s, 2)
    sink, _ = run_job(monkeypatch, s, layer_plans, OldDisplay())
    assert slept[0] == 0.01 and slept[2] == 0.01 and len(slept) == 4  # settle, exposure, ...
    assert all(m >= p.exposure for m, p in zip(sink.exposures, layer_plans, strict=True))
