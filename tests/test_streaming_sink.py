"""PrinterSink: guard first, then stream; close summary; abort makes the printer safe."""

import logging

import numpy as np
import pytest
from lipro_sim import ports

from lipro_core.errors import MachineError
from lipro_core.printer import PrinterSink, emergency_stop, open_port, strip_comment
from lipro_core.technology import Technology
from lipro_core.toolpath import LayerPlan

SETTINGS = {"max_nozzle_temperature": 260.0, "max_bed_temperature": 100.0, "max_speed": 200.0}
PROLOGUE = ["M140 S60", "M104 S200", "G28", "M190 S60", "M109 S200", "G92 E0", "M83"]
EPILOGUE = ["M104 S0", "M140 S0", "G91", "G1 Z5 F600", "G90", "M84"]
ABORT = ["M104 S0", "M140 S0", "M107", "G91", "G1 Z10 F600", "G90"]


class Dummy(Technology):
    name = "dummy"

    def build_volume(self, settings):
        return np.array([[0.0, 0.0, 0.0], [200.0, 200.0, 180.0]])

    def abort(self, settings):
        return list(ABORT)


class FastSink(PrinterSink):
    sender_options = dict(timeout=0.15, poll=0.01, boot_quiet=0.02, resend_grace=0.03)
    abort_timeout = 0.5


def layers(n=20, per_layer=150):
    for k in range(n):
        z = 0.2 * (k + 1)
        lines = [f";LAYER:{k}", f"G1 Z{z:.2f} F600"]
        lines += [
            f"G1 X{20 + (i * 13) % 160} Y{20 + (i * 29) % 160} E0.05 F3000"
            for i in range(per_layer)
        ]
        yield LayerPlan(index=k, z=z, height=0.2, gcode=tuple(lines))


def commands(lines):
    return [c for c in map(strip_comment, lines) if c]


def run(target, plans, epilogue=EPILOGUE):
    sink = FastSink(target, Dummy(), SETTINGS, model=None)
    sink.open(list(PROLOGUE))
    for plan in plans:
        sink.write(plan)
    return sink, sink.close(list(epilogue))


def test_job_streams_identically_with_faults():
    plans = list(layers())
    sink, summary = run("sim:?checksum_error=97&lost_ok=700&resend_every=301&busy=211", plans)
    job = commands(PROLOGUE) + [c for p in plans for c in commands(p.gcode)] + EPILOGUE
    assert ports.last_printer().job_log() == job
    assert summary["lines"] == len(job) and summary["last_layer"] == 19
    assert summary["resends"] == len(job) // 97 + len(job) // 301
    assert summary["pokes"] == len(job) // 700
    state = ports.last_printer().state
    assert state.homed and state.nozzle_target == 0.0 and not state.motors


def test_bad_start_gcode_is_refused_before_the_port_opens():
    ports._last.clear()
    sink = FastSink("sim", Dummy(), SETTINGS, model=None)
    with pytest.raises(MachineError, match=r"start G-code line 2: refused 'M104 S300'.*260"):
        sink.open(["M140 S60", "M104 S300", "G28"])
    assert ports.last_printer() is None


def test_bad_layer_is_refused_before_any_of_its_lines_is_sent():
    plans = list(layers(3, 20))
    bad = LayerPlan(
        index=3,
        z=0.8,
        height=0.2,
        gcode=("G1 Z0.8", "G1 X50 Y50 E1", "G1 X250 Y50 E1", "G1 X60 Y60"),
    )
    sink = FastSink("sim", Dummy(), SETTINGS, model=None)
    sink.open(list(PROLOGUE))
    for p in plans:
        sink.write(p)
    with pytest.raises(MachineError, match=r"layer 3 line 3: refused 'G1 X250 Y50 E1'"):
        sink.write(bad)
    sink.sender.wait_idle()
    assert ports.last_printer().job_log()[-1] == commands(plans[-1].gcode)[-1]
    summary = sink.abort("refused layer 3")
    assert summary["resume_from"] == 3 and summary["safe"]


def test_feed_above_max_speed_is_refused():
    sink = FastSink("sim", Dummy(), SETTINGS, model=None)
    sink.open(list(PROLOGUE))
    with pytest.raises(MachineError, match="above max_speed 200 mm/s"):
        sink.write(LayerPlan(index=0, z=0.2, height=0.2, gcode=("G1 X10 F13000",)))
    sink.abort("test")


def test_abort_makes_the_printer_safe_and_reports_the_resume_point(caplog):
    sink = FastSink("sim", Dummy(), SETTINGS, model=None)
    sink.open(list(PROLOGUE))
    for p in list(layers(5, 30)):
        sink.write(p)
    sink.sender.wait_idle()
    with caplog.at_level(logging.WARNING, logger="lipro.printer"):
        summary = sink.abort("Ctrl-C")
    printer = ports.last_printer()
    assert [c for _, c in printer.log][-len(ABORT) :] == ABORT
    assert printer.state.nozzle_target == 0.0 and printer.state.bed_target == 0.0
    assert printer.state.z == pytest.approx(11.0)  # layer 4 top (1.0) + 10 mm lift
    assert summary["safe"] and summary["resume_from"] == 5
    assert "heaters off" in caplog.text and "resume with" not in caplog.text  # the runner says it


def test_abort_when_the_printer_is_dead_says_so(caplog):
    sink = FastSink("sim:?fatal=40", Dummy(), SETTINGS, model=None)
    sink.open(list(PROLOGUE))
    with pytest.raises(MachineError, match="Thermal Runaway"):
        for p in layers(3, 30):
            sink.write(p)
    with caplog.at_level(logging.WARNING, logger="lipro.printer"):
        summary = sink.abort("printer error")
    assert not summary["safe"] and summary["resume_from"] == 1  # layer 0 ended on line 39
    assert "did not confirm the safe-stop commands" in caplog.text


def test_ctrl_c_in_the_middle_of_a_layer_then_abort():
    sink = FastSink("sim", Dummy(), SETTINGS, model=None)
    sink.open(list(PROLOGUE))
    plans = list(layers(4, 100))
    for p in plans[:2]:
        sink.write(p)
    port = sink.sender.port
    calls = {"n": 0}
    real = port.readline

    def interrupted():
        calls["n"] += 1
        if calls["n"] == 50:
            raise KeyboardInterrupt
        return real()

    port.readline = interrupted
    with pytest.raises(KeyboardInterrupt):
        sink.write(plans[2])
    port.readline = real
    summary = sink.abort("Ctrl-C")
    printer = ports.last_printer()
    assert summary["safe"] and summary["resume_from"] == 2
    assert [c for _, c in printer.log][-len(ABORT) :] == ABORT
    done = printer.job_log()
    assert done[: len(commands(PROLOGUE))] == commands(PROLOGUE)


def test_emergency_stop_sends_m112():
    emergency_stop("sim")
    printer = ports.last_printer()
    assert printer.state.halted and "M112" in printer.wire_in


def test_missing_port_is_one_clear_sentence():
    with pytest.raises(MachineError) as info:
        open_port("/dev/ttyLIPRO-none", {"baudrate": 250000})
    message = str(info.value)
    assert message.startswith(
        "cannot open the printer port '/dev/ttyLIPRO-none': it does not exist"
    )
    assert message.endswith("`python -m serial.tools.list_ports`") and "\n" not in message


def test_sink_reports_a_missing_port():
    sink = FastSink("/dev/ttyLIPRO-none", Dummy(), SETTINGS, model=None)
    with pytest.raises(MachineError, match="does not exist"):
        sink.open(list(PROLOGUE))


def test_a_printer_that_never_answers_gets_no_abort_commands(monkeypatch):
    class Mute:
        timeout = 0.01
        written = []

        def write(self, data):
            self.written.append(bytes(data))
            return len(data)

        def readline(self):
            return b""

        def close(self):
            pass

    mute = Mute()
    monkeypatch.setattr("lipro_core.printer.sink.open_port", lambda url, settings: mute)

    class MuteSink(FastSink):
        sender_options = {**FastSink.sender_options, "connect_timeout": 0.3}

    sink = MuteSink("/dev/ttyACM0", Dummy(), SETTINGS, model=None)
    with pytest.raises(MachineError, match="no answer from a printer on /dev/ttyACM0"):
        sink.open(list(PROLOGUE))
    before = len(mute.written)
    summary = sink.abort("no printer")
    assert len(mute.written) == before and not summary["safe"]
    assert all(w.startswith(b"N0 M110 N0*125") for w in mute.written)


def test_abort_after_the_port_never_opened_says_nothing_was_sent(caplog):
    sink = FastSink("/dev/ttyLIPRO-none", Dummy(), SETTINGS, model=None)
    with pytest.raises(MachineError, match="does not exist"):
        sink.open(list(PROLOGUE))
    with caplog.at_level(logging.DEBUG, logger="lipro.printer"):
        summary = sink.abort("cannot open the port")
    assert summary["message"] == (
        "printer job stopped (cannot open the port) before anything of the job was sent to "
        "/dev/ttyLIPRO-none"
    )
    assert not summary["safe"] and summary["lines"] == 0 and summary["skipped_abort_lines"] == []
    assert "safe-stop" not in caplog.text and "--resume-from" not in caplog.text


def test_lipro_run_to_a_missing_port_is_one_line_without_safe_stop_talk(tmp_path, capsys):
    from lipro_core import cli
    from lipro_core.testing import box_mesh

    part = tmp_path / "cube.stl"
    box_mesh((10, 10, 2)).save_stl(part)
    rc = cli.main(["run", "--tech", "fff", str(part), "--port", "/dev/ttyLIPRO-none"])
    out, err = capsys.readouterr()
    assert rc != 0 and out == ""
    assert err.startswith("lipro: error: cannot open the printer port '/dev/ttyLIPRO-none'")
    assert err.count("\n") == 1 and "safe-stop" not in err
