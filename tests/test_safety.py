"""A job that stops leaves a safe machine: heaters off, nozzle lifted, projector dark.

End to end through ``lipro`` (``cli.main`` in-process with the sim plugin's virtual printer
and projector, or the real command against a virtual printer on a pseudo-terminal), with
the fault injected where it happens in real life: the printer (fatal error, lost cable),
the planner (a bad layer, Ctrl-C while planning), the sink (Ctrl-C while streaming or
exposing) and a real SIGINT.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest
from lipro_fff.technology import ABORT_LIFT
from lipro_sim import ports
from lipro_sim import projector as sim_projector
from lipro_sim.faults import Faults
from lipro_sim.marlin import VirtualMarlin
from lipro_sim.ports import PtyServer

from lipro_core import cli
from lipro_core.errors import SettingsError
from lipro_core.plugin import hookimpl
from lipro_core.printer import LineSender, parse
from lipro_core.testing import HookSet, box_mesh, installed

FFF_ABORT = ["M104 S0", "M140 S0", "M107", "G91", f"G1 Z{ABORT_LIFT:g} F600", "G90", "M84"]
needs_pty = pytest.mark.skipif(not hasattr(os, "openpty"), reason="needs a pseudo-terminal")


@pytest.fixture
def cube(tmp_path):
    path = tmp_path / "cube.stl"
    box_mesh((10, 10, 2)).save_stl(path)  # 10 layers at the generic-marlin 0.2 mm
    return str(path)


@pytest.fixture(autouse=True)
def short_abort_waits(monkeypatch):
    """A halted printer never confirms the safe-stop lines: wait 0.3 s for that, not 3 s."""
    real = LineSender.send_now

    def send_now(self, lines, timeout=3.0):
        return real(self, lines, timeout=min(timeout, 0.3))

    monkeypatch.setattr(LineSender, "send_now", send_now)


def lipro(capfd, *argv):
    ports._last.clear()
    status = cli.main([str(a) for a in argv])
    out, err = capfd.readouterr()
    assert "Traceback" not in out + err
    return status, err.splitlines()


def last_z(commands):
    """The absolute Z the job last moved to (fff jobs run in G90)."""
    zs = [p["Z"] for code, p in map(parse, commands) if code in ("G0", "G1") and "Z" in p]
    return zs[-1]


def fail_at(layer_index, exc):
    """A plugin whose lipro_process_layer raises ``exc`` on one layer (the planner thread)."""

    @hookimpl
    def lipro_process_layer(layer):
        if layer.index == layer_index:
            raise exc
        return None

    return HookSet(lipro_process_layer=lipro_process_layer)


def assert_fff_safe(printer, commands_before_abort):
    s = printer.state
    assert s.nozzle_target == 0.0 and s.bed_target == 0.0 and s.fan == 0 and not s.motors
    assert s.z == pytest.approx(last_z(commands_before_abort) + ABORT_LIFT)
    assert s.absolute  # G90 again after the relative lift
    unnumbered = [cmd for n, cmd in printer.log if n is None]
    assert unnumbered[-len(FFF_ABORT) :] == FFF_ABORT


# ---- FFF ------------------------------------------------------------------------------


def test_a_fatal_printer_error_mid_job_stops_sending(capfd, cube):
    """Marlin halts itself (kill(): heaters and motors off); LIPRO sends nothing after it."""
    status, err = lipro(capfd, "run", "--tech", "fff", cube, "--port", "sim:?fatal=250")
    printer = ports.last_printer()
    assert status == 3 and len(err) == 2
    assert "the printer did not confirm the safe-stop commands: check it now" in err[0]
    assert err[-1].startswith("lipro: error: the printer reported a fatal error: 'Thermal Runaway")
    assert "resume with --resume-from " in err[-1]
    assert printer.state.halted
    assert printer.state.nozzle_target == printer.state.bed_target == 0.0
    assert not printer.state.motors
    assert len(printer.job_log()) == 249  # line 250 and everything after it never ran


@pytest.mark.parametrize(
    ("exc", "status", "says"),
    [
        (SettingsError("layer 3: refused by a test plugin"), 2, "refused by a test plugin"),
        (KeyboardInterrupt(), 130, "stopped by Ctrl-C"),
        (ZeroDivisionError("a bug"), 1, "internal error: ZeroDivisionError: a bug"),
    ],
)
def test_a_fault_while_planning_makes_the_printer_safe(capfd, cube, exc, status, says):
    with installed(fail_at(3, exc), "fault"):
        code, err = lipro(capfd, "run", "--tech", "fff", cube, "--port", "sim")
    printer = ports.last_printer()
    assert code == status and len(err) <= 3 and says in err[-1]
    if status != 1:
        assert "after 3 of 10 layers; resume with --resume-from 3" in err[-1]
    job = printer.job_log()
    assert ";LAYER:3" not in job and job.count("G92 E0") >= 1
    assert_fff_safe(printer, job)


def test_ctrl_c_in_the_middle_of_a_layer_makes_the_printer_safe(capfd, cube, monkeypatch):
    real_send = LineSender.send
    calls = []

    def send(self, line):
        calls.append(line)
        if len(calls) == 400:  # inside a layer, not at a layer boundary
            raise KeyboardInterrupt
        return real_send(self, line)

    monkeypatch.setattr(LineSender, "send", send)
    status, err = lipro(capfd, "run", "--tech", "fff", cube, "--port", "sim")
    printer = ports.last_printer()
    assert status == 130 and len(err) <= 3
    assert err[-1].startswith("lipro: error: stopped by Ctrl-C after ")
    job = printer.job_log()
    assert len(job) == 399 - sum(1 for line in calls[:399] if not line.split(";")[0].strip())
    assert_fff_safe(printer, job)


def test_a_lost_connection_is_reported_with_the_resume_point(capfd, cube):
    status, err = lipro(capfd, "run", "--tech", "fff", cube, "--port", "sim:?disconnect_after=300")
    assert status == 3 and len(err) <= 3
    assert "lost the connection to the printer" in err[-1]
    assert "resume with --resume-from " in err[-1]
    assert len(ports.last_printer().job_log()) == 299


def _run_on_pty(cube_path, server, *extra):
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "lipro_core.cli",
            "run",
            "--tech",
            "fff",
            cube_path,
            "--port",
            server.path,
            *extra,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


@needs_pty
def test_a_real_sigint_makes_the_printer_on_a_pty_safe(tmp_path):
    part = tmp_path / "plate.stl"
    box_mesh((30, 30, 2)).save_stl(part)
    server = PtyServer(VirtualMarlin(Faults(slow_ack=1, slow_ack_delay=0.004))).start()
    try:
        proc = _run_on_pty(str(part), server)
        deadline = time.monotonic() + 30
        while len(server.printer.job_log()) < 150 and time.monotonic() < deadline:
            assert proc.poll() is None, proc.communicate()
            time.sleep(0.02)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
        before = [cmd for n, cmd in server.printer.log if n is not None]
    finally:
        server.stop()
    lines = err.splitlines()
    assert proc.returncode == 130 and "Traceback" not in err
    assert 1 <= len(lines) <= 3 and lines[-1].startswith("lipro: error: stopped by Ctrl-C after ")
    assert "resume with --resume-from " in lines[-1]
    assert_fff_safe(server.printer, before)


@needs_pty
def test_lipro_stop_sends_m112_to_a_printer_on_a_pty():
    server = PtyServer(VirtualMarlin(Faults(banner=False))).start()
    try:
        proc = subprocess.run(
            [sys.executable, "-m", "lipro_core.cli", "stop", "--port", server.path],
            capture_output=True,
            text=True,
            timeout=30,
        )
        deadline = time.monotonic() + 5
        while not server.printer.state.halted and time.monotonic() < deadline:
            time.sleep(0.02)
    finally:
        server.stop()
    assert (proc.returncode, proc.stderr) == (0, "")
    assert proc.stdout == f"sent M112 (emergency stop) to {server.path}\n"
    assert "M112" in server.printer.wire_in and server.printer.state.halted
    assert server.printer.state.nozzle_target == 0.0 and not server.printer.state.motors


def test_lipro_stop_on_a_missing_port_is_one_line(capfd):
    status, err = lipro(capfd, "stop", "--port", "/dev/ttyNOPE")
    assert status == 3 and len(err) == 1
    assert err[0].startswith("lipro: error: cannot open the printer port '/dev/ttyNOPE'")


@pytest.mark.parametrize(
    ("setting", "says"),
    [
        ("start_gcode=M140 S60\nM104 S275\nG28", "refused 'M104 S275': 275 °C is above"),
        ("start_gcode=G28\nG0 Z300 F600", "refused 'G0 Z300 F600': Z would go to 300 mm"),
        ("start_gcode=G28\nG91\nG0 X-5", "refused 'G0 X-5': X would go to -5 mm"),
        ("end_gcode=M190 S130", "refused 'M190 S130': 130 °C is above max_bed_temperature"),
        ("end_gcode=G0 X0 Y240 F3000", "refused 'G0 X0 Y240 F3000': Y would go to 240 mm"),
    ],
)
def test_bad_templates_are_refused_before_the_port_opens(capfd, cube, setting, says):
    status, err = lipro(capfd, "run", "--tech", "fff", cube, "--port", "sim", "--set", setting)
    assert status == 3 and len(err) == 1 and says in err[0]
    assert ports.last_printer() is None  # the port was never opened


def test_a_nan_bed_size_cannot_switch_the_volume_check_off(capfd, cube):
    """NaN compares false with every bound; the guard refuses such a volume outright."""
    status, err = lipro(
        capfd,
        "run",
        "--tech",
        "fff",
        cube,
        "--port",
        "sim",
        "--set",
        "bed_size=nan,220",
        "--set",
        "center=false",
        "--set",
        "end_gcode=G0 X5000 F3000",
    )
    assert status in (2, 3) and len(err) == 1 and "nan" in err[0]
    assert ports.last_printer() is None


# ---- DLP ------------------------------------------------------------------------------

DLP = [
    "--set",
    "resolution_x=240",
    "--set",
    "resolution_y=200",
    "--set",
    "pixel_size=0.1",
    "--set",
    "layer_height=0.1",
    "--set",
    "first_layer_height=0.1",
]


class Recorder:
    """Wraps the sim projector: every show/blank with how many commands the stage had run."""

    def __init__(self, monkeypatch, interrupt_on_frame=None):
        self.events: list[tuple[str, int]] = []
        self.projectors: list = []
        rec = self

        class Projector(sim_projector.VirtualProjector):
            def __init__(self, *a, **k):
                super().__init__(*a, **k)
                rec.projectors.append(self)

            def show(self, image):
                rec.events.append(("show", rec._stage_log()))
                return super().show(image)

            def blank(self):
                super().blank()
                rec.events.append(("blank", rec._stage_log()))

            def wait(self, seconds):  # the exposure and settle waits, on the virtual clock
                if self.is_lit and len(self.frames) == interrupt_on_frame:
                    raise KeyboardInterrupt
                super().wait(seconds)

        monkeypatch.setattr(sim_projector, "VirtualProjector", Projector)

    @staticmethod
    def _stage_log() -> int:
        printer = ports.last_printer()
        return len(printer.log) if printer else 0


def test_ctrl_c_during_an_exposure_blanks_the_projector_before_the_stage_stops(
    capfd, cube, monkeypatch
):
    rec = Recorder(monkeypatch, interrupt_on_frame=3)
    status, err = lipro(capfd, "run", "--tech", "dlp", cube, "--port", "sim", *DLP)
    printer, (proj,) = ports.last_printer(), rec.projectors
    assert status == 130 and len(err) <= 3 and "stopped by Ctrl-C after 2 of 20 layers" in err[-1]
    assert len(proj.frames) == 3 and not proj.is_lit and proj.closed
    assert proj.frames[-1].duration is not None
    stop = [i for i, (n, cmd) in enumerate(printer.log) if cmd == "M410"]
    assert len(stop) == 1 and printer.log[stop[0]][0] is None  # sent at once, unnumbered
    kind, stage_commands_then = rec.events[-1]
    assert kind == "blank" and stage_commands_then <= stop[0]  # dark before the stage stops
    assert printer.job_log()[-1] == "M400"  # no stage move after the interrupt


def test_a_fatal_stage_error_leaves_the_projector_dark(capfd, cube, monkeypatch):
    rec = Recorder(monkeypatch)
    status, err = lipro(capfd, "run", "--tech", "dlp", cube, "--port", "sim:?fatal=20", *DLP)
    (proj,) = rec.projectors
    assert status == 3 and len(err) <= 3 and "fatal error" in err[-1]
    assert not proj.is_lit and proj.closed and rec.events[-1][0] == "blank"
    assert ports.last_printer().state.halted


def test_a_dlp_template_outside_the_volume_is_refused_before_anything_is_shown(
    capfd, cube, monkeypatch
):
    rec = Recorder(monkeypatch)
    status, err = lipro(
        capfd, "run", "--tech", "dlp", cube, "--port", "sim", *DLP, "--set", "start_gcode=G1 Z900"
    )
    assert status == 3 and len(err) == 1 and "refused 'G1 Z900'" in err[0]
    assert rec.projectors == [] and ports.last_printer() is None


def test_a_dlp_end_template_outside_the_volume_is_refused_before_anything_is_shown(
    capfd, cube, monkeypatch
):
    rec = Recorder(monkeypatch)
    status, err = lipro(
        capfd, "run", "--tech", "dlp", cube, "--port", "sim", *DLP, "--set", "end_gcode=G1 Z900"
    )
    assert status == 3 and "refused 'G1 Z900'" in err[-1]
    assert rec.projectors == [] and ports.last_printer() is None


def ctrl_c_at_layer(monkeypatch, layer: int) -> None:
    """A Ctrl-C just as the first line of ``layer`` is about to be sent to the printer."""
    real_send = LineSender.send

    def send(self, line):
        if line == f";LAYER:{layer}":
            raise KeyboardInterrupt
        return real_send(self, line)

    monkeypatch.setattr(LineSender, "send", send)


def _layer_of_each_line(gcode: list[str]) -> list[int]:
    """For each line a printer is sent (comments and blank lines left out), its layer: -1
    before ``;LAYER:0``, N from ``;LAYER:N`` to the next marker."""
    layer, out = -1, []
    for line in gcode:
        if line.startswith(";LAYER:"):
            layer = int(line.split(":")[1])
        elif line.split(";")[0].strip():
            out.append(layer)
    return out


@pytest.mark.parametrize("stop_at", [2, 4, 6])
def test_one_resume_number_the_first_layer_the_printer_did_not_finish(
    capfd, cube, monkeypatch, tmp_path, stop_at
):
    """Ctrl-C while layer N is being sent, the printer slow to acknowledge: one number, the
    first layer whose lines the printer has not all executed."""
    gcode = tmp_path / "cube.gcode"
    # the lines a printer is sent: a file without the M73 progress only a file gets
    assert (
        lipro(capfd, "run", "--tech", "fff", cube, "-o", gcode, "--set", "remaining_times=0")[0]
        == 0
    )
    layer_of = _layer_of_each_line(gcode.read_text().splitlines())
    ctrl_c_at_layer(monkeypatch, stop_at)
    status, err = lipro(capfd, "run", "--tech", "fff", cube, "--port", "sim")
    assert status == 130
    said = [
        line.split("--resume-from ", 1)[1].split(";")[0] for line in err if "--resume-from" in line
    ]
    assert len(said) == 1, err
    executed = len(ports.last_printer().job_log())  # numbered lines, in order
    assert layer_of[executed - 1] < stop_at  # nothing of layer N ran
    unfinished = layer_of[executed]  # the layer of the first line not executed
    assert int(said[0]) == unfinished, err
