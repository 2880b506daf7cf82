"""The runner: validation before anything opens, placement, sink choice, the planning pipeline."""

from __future__ import annotations

import threading
import time
from types import SimpleNamespace

import numpy as np
import pytest

from lipro_core import plugins, progress, runner
from lipro_core.errors import Cancelled, LiproError, ModelError, SettingsError
from lipro_core.hookspecs import hookimpl
from lipro_core.model import Component, Model
from lipro_core.sinks import GcodeFileSink
from lipro_core.testing import RecordingSink, box_mesh, cube_model, installed
from lipro_core.testing.box import BoxTechnology, box_plugin

VOLUME = np.array([[0.0, 0.0, 0.0], [100.0, 100.0, 100.0]])


@pytest.fixture(autouse=True)
def box():
    RecordingSink.instances.clear()
    with installed(box_plugin, "box", "lipro-box", "1.0"):
        yield plugins.technology("box")


@pytest.fixture
def cube_stl(tmp_path):
    """A 10 x 10 x 4 mm box STL, deliberately off-centre and below z = 0."""
    path = tmp_path / "cube.stl"
    box_mesh((10, 10, 4), (-30, 7, -2)).save_stl(path)
    return path


# -- placement ---------------------------------------------------------------


def test_place_centres_in_xy_and_puts_the_lowest_point_on_z0():
    placed = runner.place(cube_model((10, 20, 4), (-30, 7, -2)), VOLUME)
    np.testing.assert_allclose(placed.bounds, [[45, 40, 0], [55, 60, 4]])


def test_place_without_centring_keeps_the_scripts_xy():
    placed = runner.place(cube_model((10, 20, 4), (30, 7, 5)), VOLUME, center=False)
    np.testing.assert_allclose(placed.bounds, [[30, 7, 0], [40, 27, 4]])


def test_a_part_too_big_is_refused_with_both_sizes():
    with pytest.raises(
        ModelError,
        match=r"the part is 120 x 20 x 4 mm but the build volume is "
        r"100 x 100 x 100 mm",
    ):
        runner.place(cube_model((120, 20, 4)), VOLUME)


def test_a_part_outside_the_volume_without_centring_is_refused():
    with pytest.raises(ModelError, match=r"spans x -5..5 mm, outside the build volume's x 0..100"):
        runner.place(cube_model((10, 10, 4), (-5, 0, 0)), VOLUME, center=False)


def test_an_empty_model_is_refused():
    with pytest.raises(ModelError, match="no components"):
        runner.place(Model((), {}, "empty.p3d"), VOLUME)


# -- layer ranges --------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("2:5", range(2, 5)),
        (":3", range(0, 3)),
        ("17:", range(17, 20)),
        ("0:20", range(20)),
    ],
)
def test_layer_ranges(text, expected):
    assert runner.layer_range(text, 20) == expected


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("3", "expected A:B"),
        ("a:b", "expected A:B"),
        ("-1:4", "start at 0"),
        ("5:3", "0 <= A < B <= 20"),
        ("0:21", "the model has 20 layers"),
        ("4:4", "0 <= A < B"),
    ],
)
def test_bad_layer_ranges(text, message):
    with pytest.raises(SettingsError, match=message):
        runner.layer_range(text, 20)


def test_resume_from_range_and_conflicts():
    assert runner.layer_range(None, 20, resume_from=7) == range(7, 20)
    with pytest.raises(SettingsError, match="has 20 layers"):
        runner.layer_range(None, 20, resume_from=20)
    with pytest.raises(SettingsError, match="not both"):
        runner.layer_range("1:2", 20, resume_from=3)


# -- sink choice -----------------------------------------------------------------


def test_sinks_are_chosen_by_suffix_and_by_port(box):
    assert runner.choose_sink(box, output="out/Part.GCODE") is GcodeFileSink
    assert runner.choose_sink(box, output="part.rec") is RecordingSink
    assert runner.choose_sink(box, port="/dev/ttyUSB0") is RecordingSink


def test_a_suffix_no_sink_writes_for_this_technology(box):
    with pytest.raises(SettingsError, match=r"-o part\.sl1: .*valid suffixes: .*\.gcode.*\.rec"):
        runner.choose_sink(box, output="part.sl1")


def test_port_errors(box):
    with pytest.raises(SettingsError, match="not both"):
        runner.choose_sink(box, port="sim", output="x.gcode")

    class NoPort(BoxTechnology):
        port_sink = None

    with pytest.raises(SettingsError, match="cannot drive a machine"):
        runner.choose_sink(NoPort(), port="sim")

    class MissingSink(BoxTechnology):
        port_sink = "laser"

    with pytest.raises(LiproError, match="sink 'laser', which is not installed"):
        runner.choose_sink(MissingSink(), port="sim")


# -- whole jobs --------------------------------------------------------------------


def test_a_gcode_file_holds_prologue_layers_and_epilogue(cube_stl, tmp_path):
    out = tmp_path / "cube.gcode"
    summary = runner.run(cube_stl, "box", output=out, overrides=["layer_height=1"])
    lines = out.read_text().splitlines()
    assert lines[:3] == ["; box", "G90", "G28"] and lines[-1] == "M84"
    assert [x for x in lines if x.startswith(";LAYER:")] == [f";LAYER:{k}" for k in range(4)]
    assert lines[3:9] == [
        ";LAYER:0",
        "G0 Z1.000",
        "G1 X45.000 Y45.000 F1800",
        "G1 X55.000 Y45.000 F1800",
        "G1 X55.000 Y55.000 F1800",
        "G1 X45.000 Y55.000 F1800",
    ]
    assert len(lines) == 3 + 4 * 7 + 1
    assert summary["layers"] == 4 and summary["gcode_lines"] == len(lines)
    assert summary["output"] == str(out)
    assert summary["material_ml"] == 0.064  # 4 layers x 40 mm x 0.4 mm x 1 mm = 64 mm³
    assert not list(out.parent.glob("*.part"))


def test_the_default_output_is_the_model_stem_in_the_cwd(cube_stl, tmp_path, monkeypatch):
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    runner.run(cube_stl, "box")
    assert (work / "cube.gcode").read_text().startswith("; box\n")


def test_a_port_job_streams_to_the_technologys_port_sink(cube_stl):
    summary = runner.run(cube_stl, "box", port="/dev/fake", overrides=["layer_height=0.5"])
    (sink,) = RecordingSink.instances
    assert sink.target == "/dev/fake"
    assert sink.events == [
        ("open", ["; box", "G90", "G28"]),
        *[("write", k) for k in range(8)],
        ("close", ["M84"]),
    ]
    assert summary["recorded"] == 8 and summary["layers"] == 8


def test_layers_and_resume_from(cube_stl):
    runner.run(cube_stl, "box", port="p", layers="2:5")
    runner.run(cube_stl, "box", port="p", resume_from=17)
    a, b = RecordingSink.instances
    assert [layer.index for layer in a.layers] == [2, 3, 4]
    assert [layer.index for layer in b.layers] == [17, 18, 19]
    assert b.events[0] == ("open", ["; box resumed at layer 17", "G90", "G28 X Y"])


def test_resume_is_refused_by_a_technology_that_cannot(cube_stl):
    class NoResume(BoxTechnology):
        resume_prologue = BoxTechnology.__mro__[1].resume_prologue

    with pytest.raises(LiproError, match="cannot resume"):
        runner.run(cube_stl, NoResume(), port="p", resume_from=3)
    assert RecordingSink.instances == []


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"overrides": ["layer_height=99"]}, "'layer_height'.*out of range"),
        ({"overrides": ["nozzle=1"]}, "unknown setting 'nozzle'"),
        (
            {"overrides": ["bed_size=5,5"]},
            "the part is 10 x 10 x 4 mm but the build volume is 5 x 5",
        ),
        ({"layers": "0:99"}, "the model has 20 layers"),
        ({"profile": "no-such-profile"}, "unknown profile 'no-such-profile'"),
    ],
)
def test_nothing_is_opened_before_the_job_is_valid(cube_stl, kwargs, message):
    with pytest.raises(LiproError, match=message):
        runner.run(cube_stl, "box", port="p", **kwargs)
    assert RecordingSink.instances == []


def test_component_settings_are_checked(box, monkeypatch):
    bad = Model((Component(box_mesh(), 1, {"speed": 9999.0}),), {}, "part.p3d")
    monkeypatch.setattr(runner, "_load_model", lambda path, params: bad)
    with pytest.raises(
        SettingsError, match=r"'speed' \(from component 0 of part.p3d\).*out of range"
    ):
        runner.run("part.p3d", "box", port="p")
    assert RecordingSink.instances == []


def test_a_missing_model_file_is_a_model_error(tmp_path):
    with pytest.raises(ModelError, match="no-such.stl"):
        runner.run(tmp_path / "no-such.stl", "box", port="p")


def test_process_layer_hooks_chain_in_pluggy_order_on_every_layer(cube_stl):
    class Tag:
        def __init__(self, text):
            self.text = text

        @hookimpl
        def lipro_process_layer(self, layer):
            from dataclasses import replace

            return replace(layer, gcode=(*layer.gcode, self.text))

    pm = plugins.manager()
    pm.register(Tag("; first"), name="tag1")
    pm.register(Tag("; second"), name="tag2")
    runner.run(cube_stl, "box", port="p", layers="0:2")
    (sink,) = RecordingSink.instances
    # pluggy calls the plugin registered last first; each gets the previous one's result
    assert [layer.gcode[-2:] for layer in sink.layers] == [("; second", "; first")] * 2


# -- faults and cancellation -----------------------------------------------------------


class _Breaking(BoxTechnology):
    def plan(self, job, layers=None):
        for layer in super().plan(job, layers):
            if layer.index == 3:
                raise LiproError("layer 3 cannot be planned")
            yield layer


def test_a_planning_fault_aborts_the_sink_and_names_the_resume_point(cube_stl):
    with pytest.raises(
        LiproError,
        match=r"layer 3 cannot be planned \(stopped after 3 of 20 "
        r"layers; resume with --resume-from 3\)",
    ):
        runner.run(cube_stl, _Breaking(), port="p")
    (sink,) = RecordingSink.instances
    assert sink.events[-1] == ("abort", "layer 3 cannot be planned")
    assert [e for e in sink.events if e[0] == "write"] == [("write", k) for k in range(3)]


def test_a_failed_file_job_leaves_no_file(cube_stl, tmp_path):
    out = tmp_path / "x.gcode"
    with pytest.raises(LiproError, match="layer 3 cannot be planned"):
        runner.run(cube_stl, _Breaking(), output=out)
    assert list(tmp_path.iterdir()) == [cube_stl]


class _Interrupting(RecordingSink):
    def write(self, layer):
        super().write(layer)
        if layer.index == 2:
            raise KeyboardInterrupt


def _job(tech, sink_cls, model=None, **over):
    from lipro_core import profiles

    settings = profiles.resolve(tech, None, [f"{k}={v}" for k, v in over.items()])
    model = runner.place(model or cube_model(), tech.build_volume(settings))
    n = tech.start(model, settings).layer_count
    sink = sink_cls("p", tech, settings, model)
    return runner.Run(tech.start(model, settings), range(n), sink, machine=True)


def test_ctrl_c_stops_the_worker_and_aborts(box):
    job = _job(box, _Interrupting, delay=0.01)
    with pytest.raises(
        Cancelled, match="stopped by Ctrl-C after 2 of 20 layers; resume with --resume-from 2"
    ):
        runner.execute(job)
    assert job.sink.events[-1] == ("abort", "interrupted (Ctrl-C)")
    assert not [t for t in threading.enumerate() if t.name == "lipro-planner"]


def test_the_planner_runs_ahead_by_a_bounded_number_of_layers(box):
    planned = []

    class Count:
        @hookimpl
        def lipro_process_layer(self, layer):
            planned.append(layer.index)

    seen = {}

    class Slow(RecordingSink):
        def write(self, layer):
            super().write(layer)
            if layer.index == 0:  # wait until the planner is blocked by the full queue
                deadline = time.monotonic() + 5
                while len(planned) < 2 + runner.QUEUE_SIZE and time.monotonic() < deadline:
                    time.sleep(0.005)
                time.sleep(0.05)
                seen["while writing layer 0"] = list(planned)

    plugins.manager().register(Count(), name="count")
    runner.execute(_job(box, Slow))
    # layer 0 taken, QUEUE_SIZE waiting in the queue, one more in the planner's hands
    assert seen["while writing layer 0"] == list(range(2 + runner.QUEUE_SIZE))
    assert planned == list(range(20))


def test_a_sink_whose_abort_fails_still_reports_the_first_error(box):
    class BadAbort(_Interrupting):
        def abort(self, reason):
            raise OSError("port gone")

    with pytest.raises(Cancelled):
        runner.execute(_job(box, BadAbort))


def test_an_internal_error_in_a_technology_is_raised_unchanged(box):
    class Buggy(BoxTechnology):
        def plan(self, job, layers=None):
            yield from ()
            raise ZeroDivisionError("oops")

    with pytest.raises(ZeroDivisionError):
        runner.execute(_job(Buggy(), RecordingSink))


def test_progress_on_a_terminal_shows_layer_rate_eta_and_lookahead(box):
    out = SimpleNamespace(text="")
    stream = SimpleNamespace(write=lambda s: setattr(out, "text", out.text + s), flush=lambda: None)
    runner.execute(_job(box, RecordingSink), progress.TerminalProgress(stream))
    last = out.text.split("\r")[-2]
    assert last.startswith("layer 20 of 20  ") and "layers/s  ETA 0:00  0 planned ahead" in last
    assert out.text.endswith("\r\033[K")


def test_the_gcode_sink_refuses_a_move_outside_the_build_volume(cube_stl, tmp_path):
    from lipro_core.errors import MachineError

    class Wild(BoxTechnology):
        def epilogue(self, job):
            return ["G0 X500 Y10"]  # the bed is 100 mm wide

    out = tmp_path / "wild.gcode"
    with pytest.raises(MachineError, match="G0 X500 Y10"):
        runner.run(cube_stl, Wild(), output=out)
    assert not out.exists() and not list(tmp_path.glob("*.part"))


def test_progress_is_quiet_unless_asked(monkeypatch):
    import sys

    monkeypatch.setattr(sys.stderr, "isatty", lambda: False, raising=False)
    assert type(progress.auto_progress()) is progress.Progress
    assert type(progress.auto_progress(verbose=True)) is progress.LogProgress
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True, raising=False)
    assert type(progress.auto_progress()) is progress.TerminalProgress
    assert type(progress.auto_progress(quiet=True)) is progress.Progress
