"""The virtual Marlin printer's protocol suite: every answer and every fault, on the wire."""

import pytest
import serial
from lipro_sim.faults import Faults
from lipro_sim.marlin import VirtualMarlin
from lipro_sim.ports import VirtualPort, open_sim_port

from lipro_core.errors import SettingsError
from lipro_core.printer.gcode import frame


def connect(faults=None, **kw):
    port = VirtualPort(VirtualMarlin(faults or Faults(**kw)), timeout=0.05)
    banner = drain(port)
    assert banner[0] == "start"
    assert talk(port, frame(0, "M110 N0")) == ["ok"]
    return port


def drain(port):
    out = []
    while port.in_waiting:
        out.append(port.readline().decode().strip())
    return out


def talk(port, *lines):
    for line in lines:
        port.write((line + "\n").encode())
    return drain(port)


def test_numbered_lines_ok_and_logged():
    port = connect()
    assert talk(port, frame(1, "G28"), frame(2, "G1 X10 Y5 F3000")) == ["ok", "ok"]
    assert port.printer.job_log() == ["G28", "G1 X10 Y5 F3000"]
    assert port.printer.log[0] == (0, "M110 N0")


def test_wrong_line_number_requests_resend():
    port = connect()
    talk(port, frame(1, "G28"))
    assert talk(port, frame(3, "G1 X1")) == [
        "Error:Line Number is not Last Line Number+1, Last Line: 1",
        "Resend: 2",
        "ok",
    ]
    assert talk(port, frame(1, "G28")) == [  # an old line again is refused too
        "Error:Line Number is not Last Line Number+1, Last Line: 1",
        "Resend: 2",
        "ok",
    ]
    assert port.printer.job_log() == ["G28"]


def test_bad_checksum_requests_resend():
    port = connect()
    good = frame(1, "G1 X1")
    bad = good[: good.index("*") + 1] + str((int(good.split("*")[1]) + 1) % 256)
    assert talk(port, bad) == ["Error:checksum mismatch, Last Line: 0", "Resend: 1", "ok"]
    assert talk(port, "N1 G1 X1") == [
        "Error:No Checksum with line number, Last Line: 0",
        "Resend: 1",
        "ok",
    ]
    assert talk(port, "G1 X1*99") == [
        "Error:No Line Number with checksum, Last Line: 0",
        "Resend: 1",
        "ok",
    ]
    assert talk(port, good) == ["ok"]
    assert port.printer.job_log() == ["G1 X1"]


def test_m110_resets_numbering_and_unnumbered_lines_run():
    port = connect()
    assert talk(port, frame(57, "M110 N57"), frame(58, "G1 X2")) == ["ok", "ok"]
    assert talk(port, "M110 N10", frame(11, "G1 X3")) == ["ok", "ok"]
    assert talk(port, "G1 X4") == ["ok"]
    assert [cmd for _, cmd in port.printer.log][-3:] == ["M110 N10", "G1 X3", "G1 X4"]


def test_m105_temperature_report():
    port = connect()
    assert talk(port, "M105") == ["ok T:20.0 /0.0 B:20.0 /0.0 @:0 B@:0"]
    talk(port, "M104 S215", "M140 S60")
    assert talk(port, "M105") == ["ok T:20.0 /215.0 B:20.0 /60.0 @:0 B@:0"]


def test_m109_waits_in_simulated_time_with_busy_reports():
    port = connect()
    out = talk(port, frame(1, "M109 S200"))
    # 20 -> 200 degC at 5 degC/s: 36 simulated s, a report and a busy line every 2 s.
    assert out[-1] == "ok"
    assert out.count("echo:busy: processing") == 18
    reports = [line for line in out if line.startswith("T:")]
    assert len(reports) == 18 and reports[-1] == "T:200.0 /200.0 B:20.0 /0.0 @:0 B@:0 W:?"
    assert port.printer.state.nozzle == 200.0 and port.printer.state.clock == 36.0


def test_m190_waits_for_the_bed():
    port = connect()
    out = talk(port, frame(1, "M190 S60"))
    assert out[-1] == "ok" and port.printer.state.bed == pytest.approx(60.0, abs=1.0)


def test_m112_halts_then_silence():
    port = connect()
    talk(port, "M104 S200")
    assert talk(port, frame(1, "M112")) == ["Error:Printer halted. kill() called!"]
    assert talk(port, frame(2, "M105"), "M105") == []
    assert port.readline() == b""
    assert port.printer.state.halted and port.printer.state.nozzle_target == 0.0


def test_m400_and_unknown_commands():
    port = connect()
    assert talk(port, frame(1, "M400")) == ["ok"]
    assert talk(port, frame(2, "M9999 P1")) == ['echo:Unknown command: "M9999 P1"', "ok"]
    assert talk(port, "M114") == ["X:0.00 Y:0.00 Z:0.00 E:0.00 Count X:0 Y:0 Z:0", "ok"]


def test_machine_state_follows_modes():
    port = connect()
    for n, cmd in enumerate(
        [
            "G28",
            "G1 X10 Y10 Z0.2 F6000",
            "M83",
            "G1 X20 E1.5",
            "G1 X30 E-0.5",
            "G91",
            "G1 Z1",
            "G90",
            "G92 X0",
            "G1 X5",
            "M82",
            "G92 E0",
            "G1 E2",
            "M106 S128",
            "M84",
        ],
        start=1,
    ):
        assert talk(port, frame(n, cmd)) == ["ok"]
    s = port.printer.state
    assert (s.x, s.y, s.z, s.e) == (5.0, 10.0, 1.2, 2.0)
    assert s.offset["x"] == 30.0  # logical 5 is machine 35
    assert s.high[0] == 35.0 and s.low[0] == 10.0  # extents of the moves' end points
    assert s.extruded == pytest.approx(3.5) and s.fan == 128 and s.homed and not s.motors


# -- faults, each observed on the wire ------------------------------------------------------


def test_fault_checksum_error_fires_once():
    port = connect(checksum_error=(2,))
    assert talk(port, frame(1, "G1 X1"), frame(2, "G1 X2")) == [
        "ok",
        "Error:checksum mismatch, Last Line: 1",
        "Resend: 2",
        "ok",
    ]
    assert talk(port, frame(2, "G1 X2")) == ["ok"]
    assert port.printer.job_log() == ["G1 X1", "G1 X2"]


def test_fault_resend_request():
    port = connect(resend_every=2)
    assert talk(port, frame(1, "G1 X1"), frame(2, "G1 X2")) == ["ok", "Resend: 2", "ok"]


def test_fault_resend_without_ok():
    port = connect(resend_no_ok=(1,))
    assert talk(port, frame(1, "G1 X1")) == ["Error:checksum mismatch, Last Line: 0", "Resend: 1"]


def test_firmware_without_ok_after_resend():
    port = connect(ok_after_resend=False)
    assert talk(port, frame(2, "G1 X1")) == [
        "Error:Line Number is not Last Line Number+1, Last Line: 0",
        "Resend: 1",
    ]


def test_fault_double_resend():
    port = connect(double_resend=(1,))
    assert talk(port, frame(1, "G1 X1")) == ["Resend: 1", "ok", "Resend: 1", "ok"]


def test_fault_lost_ok_executes_silently():
    port = connect(lost_ok=(1,))
    assert talk(port, frame(1, "G1 X1")) == []
    assert port.printer.job_log() == ["G1 X1"]


def test_fault_missing_line_number_error_without_resend():
    port = connect(no_line_number=(1,))
    assert talk(port, frame(1, "G1 X1")) == [
        "Error:No Line Number with checksum, Last Line: 0",
        "ok",
    ]
    assert port.printer.job_log() == []


def test_fault_busy():
    port = connect(busy=(1,), busy_count=2)
    assert talk(port, frame(1, "G28")) == ["echo:busy: processing"] * 2 + ["ok"]


def test_fault_slow_ack_arrives_later():
    port = connect(slow_ack=(1,), slow_ack_delay=0.03)
    assert talk(port, frame(1, "G1 X1")) == []
    assert port.readline() == b"ok\n"


def test_fault_garbage_line():
    port = connect(garbage=(1,))
    out = talk(port, frame(1, "G1 X1"))
    assert len(out) == 2 and "\ufffd" in out[0] and out[1] == "ok"


def test_fault_fatal_halts():
    port = connect(fatal=(2,))
    assert talk(port, frame(1, "M104 S200"), frame(2, "G1 X1")) == [
        "ok",
        "Error:Thermal Runaway, system stopped! Heater_ID: 0",
        "Error:Printer halted. kill() called!",
    ]
    assert port.printer.state.nozzle_target == 0.0


def test_fault_disconnect():
    port = connect(disconnect_after=2)
    talk(port, frame(1, "G1 X1"))
    port.write(frame(2, "G1 X2").encode() + b"\n")
    with pytest.raises(serial.SerialException, match="disconnected"):
        port.write(b"M105\n")
    with pytest.raises(serial.SerialException):
        port.readline()


def test_fault_short_writes():
    port = VirtualPort(VirtualMarlin(Faults(short_writes=4, banner=False)), timeout=0.05)
    assert port.write(b"M105\nM105\n") == 4
    assert port.write(b"\n") == 1
    assert drain(port) == ["ok T:20.0 /0.0 B:20.0 /0.0 @:0 B@:0"]


def test_faults_from_url_query():
    port = open_sim_port(
        "sim:?checksum_error=120&resend_every=300&lost_ok=500,900&busy=800"
        "&busy_interval=0.5&ok_after_resend=false&fatal_message=MAXTEMP",
        {},
    )
    f = port.printer.faults
    assert (f.checksum_error, f.resend_every, f.lost_ok, f.busy) == (120, 300, (500, 900), 800)
    assert f.busy_interval == 0.5 and f.ok_after_resend is False and f.fatal_message == "MAXTEMP"
    assert open_sim_port("sim", {}).printer.faults == Faults()


def test_unknown_fault_is_a_settings_error():
    with pytest.raises(SettingsError, match="unknown sim printer fault 'lots_of_ok'; valid:"):
        open_sim_port("sim:?lots_of_ok=3", {})
    with pytest.raises(SettingsError, match=r"lost_ok='x': expected int"):
        open_sim_port("sim:?lost_ok=x", {})
