"""The virtual printer on a pseudo-terminal, opened by path with pyserial."""

import os
import signal
import subprocess
import sys
import time

import pytest
import serial
from lipro_sim.faults import Faults
from lipro_sim.marlin import VirtualMarlin
from lipro_sim.ports import PtyServer

from lipro_core.errors import MachineError
from lipro_core.printer import LineSender, frame

pytestmark = pytest.mark.skipif(not hasattr(os, "openpty"), reason="needs a pseudo-terminal")

FAST = dict(timeout=0.3, poll=0.02, boot_quiet=0.05, resend_grace=0.05, connect_timeout=3.0)


@pytest.fixture
def server():
    servers = []

    def start(**faults):
        s = PtyServer(VirtualMarlin(Faults(**faults))).start()
        servers.append(s)
        return s

    yield start
    for s in servers:
        s.stop()


def test_pyserial_talks_to_the_pty(server):
    s = server(banner=False)
    with serial.Serial(s.path, 115200, timeout=1) as port:
        port.write((frame(0, "M110 N0") + "\nM105\n").encode())
        assert port.readline() == b"ok\n"
        assert port.readline() == b"ok T:20.0 /0.0 B:20.0 /0.0 @:0 B@:0\n"


@pytest.mark.parametrize("window", [1, 3])
def test_stream_over_the_pty_with_faults(server, window):
    s = server(checksum_error=53, lost_ok=301, resend_every=97, double_resend=131, busy=77)
    job = [f"G1 X{i % 150}.{i % 10} Y{(i * 7) % 150} E0.02 F3000" for i in range(1500)]
    with serial.Serial(s.path, 115200, timeout=0.02) as port:
        sender = LineSender(port, window=window, **FAST)
        sender.connect()
        for line in job:
            sender.send(line)
        assert sender.wait_idle(timeout=20)
    assert s.printer.job_log() == job


def test_pty_disconnect_is_a_machine_error(server):
    s = server(disconnect_after=200)
    with serial.Serial(s.path, 115200, timeout=0.02) as port:
        sender = LineSender(port, **FAST)
        sender.connect()
        with pytest.raises(MachineError, match="lost the connection|stopped answering"):
            for i in range(1000):
                sender.send(f"G1 X{i % 100}")
            sender.wait_idle()


def test_sim_printer_command_prints_the_path_and_stops_on_ctrl_c(tmp_path):
    log = tmp_path / "executed.txt"
    code = (
        "import argparse, sys; from lipro_sim import commands; p = argparse.ArgumentParser(); "
        "commands.add_sim_printer(p.add_subparsers()); a = p.parse_args(sys.argv[1:]); "
        "sys.exit(a.func(a))"
    )
    proc = subprocess.Popen(
        [
            sys.executable,
            "-c",
            code,
            "sim-printer",
            "--faults",
            "checksum_error=2",
            "--log",
            str(log),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        path = proc.stdout.readline().strip()
        assert path.startswith("/dev/")
        with serial.Serial(path, 115200, timeout=0.02) as port:
            sender = LineSender(port, **FAST)
            sender.connect()
            for line in ["G28", "G1 X5 Y5", "M105"]:
                sender.send(line)
            assert sender.wait_idle(timeout=5) and sender.stats.resends == 1
        time.sleep(0.1)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=5) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
    assert log.read_text().splitlines() == ["M110 N0", "G28", "G1 X5 Y5", "M105"]
