"""Crash safety: ``lipro serve`` killed with SIGKILL mid-job finds the job interrupted at its
layer on restart and resumes it from there; SIGTERM pauses the running job first."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from web_support import EXAMPLES, Client, executed, pty_printer, wire

from lipro_core import runner

pytestmark = pytest.mark.skipif(not hasattr(os, "openpty"), reason="needs a pseudo-terminal")

LIPRO = str(Path(sys.executable).parent / "lipro")
MACHINE = {"bottom_layers": 1, "perimeters": 1}


class Process(Client):
    """``lipro serve`` in a child process, on a free port."""

    def __init__(self, tmp: Path, printers: Path):
        self.proc = subprocess.Popen(
            [LIPRO, "serve", "--port", "0", "--root", str(tmp / "files"), "--data",
             str(tmp / "data"), "--printers", str(printers)],
            stdout=subprocess.PIPE,
            text=True,
        )  # fmt: skip
        line = self.proc.stdout.readline()
        assert line.startswith("LIPRO server on http://127.0.0.1:"), line
        url, _, key = line.split()[3], line.split()[4], line.split()[6]
        super().__init__(url.rstrip("/"), key)
        self.line = line


@pytest.fixture
def setup(tmp_path):
    pty = pty_printer(slow_ack=1, slow_ack_delay=0.002)
    (tmp_path / "files").mkdir()
    (tmp_path / "files" / "cube.p3d").write_bytes((EXAMPLES / "cube.p3d").read_bytes())
    printers = tmp_path / "printers.toml"
    printers.write_text(
        f'[printers.p1]\ntechnology = "fff"\nprofile = "generic-marlin"\nport = "{pty.path}"\n'
        "[printers.p1.settings]\nbottom_layers = 1\nperimeters = 1\n"
    )
    procs = []

    def start():
        procs.append(Process(tmp_path, printers))
        return procs[-1]

    yield start, pty
    for p in procs:
        if p.proc.poll() is None:
            p.proc.kill()
        p.proc.wait(10)
    pty.stop()


def _work():
    overrides = [f"{k}={v}" for k, v in MACHINE.items()]
    return runner.setup(EXAMPLES / "cube.p3d", "fff", {}, "generic-marlin", overrides, "0:8")


def _layers(work, which):
    return [wire(p.gcode) for p in work.job.plan(which)]


def test_kill_9_mid_job_then_restart_resumes_from_the_interrupted_layer(setup):
    start, pty = setup
    server = start()
    assert server.line.endswith(f"API key: {server.key}\n") and len(server.key) >= 32
    job = server.post("/api/v1/jobs", {"file": "cube.p3d", "printer": "p1", "layers": "0:8"})
    assert job.status == 201, job.body
    job_id = job.json["id"]
    while server.get(f"/api/v1/jobs/{job_id}").json["layer"] < 3:
        time.sleep(0.01)
    server.proc.send_signal(signal.SIGKILL)
    server.proc.wait(10)
    time.sleep(0.1)  # what was on the wire is executed
    before_restart = executed(pty.printer)
    n_log = len(pty.printer.log)

    again = start()
    assert again.key == server.key  # the key is kept in the data folder
    job = again.get(f"/api/v1/jobs/{job_id}").json
    assert job["state"] == "interrupted"
    k = job["layer"]
    assert 3 <= k < 8

    # before the kill: the start, layers 0..k-1 whole, then part of layer k
    work = _work()
    layers = _layers(work, work.layers)
    head = wire(work.job.prologue()) + sum(layers[:k], [])
    assert before_restart[: len(head)] == head
    rest = before_restart[len(head) :]
    assert rest == layers[k][: len(rest)] and len(rest) <= len(layers[k])

    r = again.post(f"/api/v1/jobs/{job_id}/resume")
    assert r.status == 200, r.body
    done = again.wait(job_id, ("done",), timeout=60)
    assert (done["layer"], done["progress"]) == (8, 100.0)

    # after the restart: the resume sequence at layer k, then layers k..7 and the end
    z = 0.2 + 0.2 * k
    resume = []
    for line in wire(work.job.resume_prologue(k)):
        if line.startswith("G92 Z"):
            resume += [f"G92 Z{z:.3f} E0", f"G0 Z{z + 5:.3f} F600"]  # where the head stood
        else:
            resume.append(line)
    tail = sum(_layers(work, range(k, 8)), []) + wire(work.job.epilogue())
    after = [cmd for n, cmd in pty.printer.log[n_log:] if n is not None and cmd != "M105"]
    assert after[0].startswith("M110")
    assert after[1:] == resume + tail


def test_sigterm_pauses_the_running_job_and_a_restart_finds_it_interrupted(setup):
    start, pty = setup
    server = start()
    job_id = server.post(
        "/api/v1/jobs", {"file": "cube.p3d", "printer": "p1", "layers": "0:8"}
    ).json["id"]
    while server.get(f"/api/v1/jobs/{job_id}").json["layer"] < 2:
        time.sleep(0.01)
    server.proc.send_signal(signal.SIGTERM)
    assert server.proc.wait(30) == 0
    log = executed(pty.printer)
    # paused at a layer boundary (retract, lift, park), then heaters off for the night
    assert log[-6:-3] == ["G91", "G1 E-0.80000 F2400", "G90"]
    assert log[-2].startswith("G0 X0.000 Y220.000") and log[-1] == "M400"
    assert [cmd for n, cmd in pty.printer.log[-2:]] == ["M104 S0", "M140 S0"]
    again = start()
    job = again.get(f"/api/v1/jobs/{job_id}").json
    assert job["state"] == "interrupted" and 2 <= job["layer"] < 8
    # an interrupted job takes changes too, and resumes with them
    k, n_log = job["layer"], len(pty.printer.log)
    changed = again.patch(f"/api/v1/jobs/{job_id}", {"settings": {"fan_speed": 50}})
    assert changed.status == 200 and changed.json["changes"] == [
        {"layer": k, "params": {}, "settings": {"fan_speed": 50}, "warnings": []}
    ]
    assert again.post(f"/api/v1/jobs/{job_id}/resume").json["state"] == "queued"
    assert again.wait(job_id, ("done",), timeout=60)["layer"] == 8
    after = [cmd for n, cmd in pty.printer.log[n_log:] if n is not None]
    lifted = 0.2 * k + 5  # where the pause left the nozzle: layer k-1's top + 5 mm
    assert after[:11] == [
        "M110 N0", "M140 S60", "M104 S205", "M190 S60", "M109 S205", "G90", "M83",
        f"G92 Z{lifted:.3f} E0", f"G0 Z{lifted + 5:.3f} F600", "G28 X0 Y0",
        "M106 S127",  # the changed fan: 50 %
    ]  # fmt: skip


def test_kill_9_mid_gcode_file_then_restart_resumes_the_file_at_its_layer(setup, tmp_path):

    start, pty = setup
    gcode = tmp_path / "files" / "cube8.gcode"
    overrides = [f"{k}={v}" for k, v in MACHINE.items()]
    runner.run(EXAMPLES / "cube.p3d", "fff", {}, "generic-marlin", overrides, output=gcode,
               layers="0:8")  # fmt: skip
    text = gcode.read_text().splitlines()
    marks = [i for i, line in enumerate(text) if line.startswith(";LAYER:")]  # as the server splits
    bounds = [0, *marks[1:], len(text)]  # the start goes with layer 0
    parts = [text[a:b] for a, b in zip(bounds[:-1], bounds[1:], strict=True)]
    assert len(parts) == 8  # the file's layers 0..7, numbered by their ;LAYER:n
    server = start()
    job_id = server.post("/api/v1/jobs", {"file": "cube8.gcode", "printer": "p1"}).json["id"]
    while server.get(f"/api/v1/jobs/{job_id}").json["layer"] < 4:
        time.sleep(0.01)
    server.proc.send_signal(signal.SIGKILL)
    server.proc.wait(10)
    time.sleep(0.1)
    before_restart, n_log = executed(pty.printer), len(pty.printer.log)

    again = start()
    job = again.get(f"/api/v1/jobs/{job_id}").json
    k = job["layer"]
    assert job["state"] == "interrupted" and 4 <= k < 8
    head = sum((wire(p) for p in parts[:k]), [])
    assert before_restart[: len(head)] == head  # parts 0..k-1 whole, then part of part k
    rest = before_restart[len(head) :]
    assert rest == wire(parts[k])[: len(rest)]
    assert again.post(f"/api/v1/jobs/{job_id}/resume").json["state"] == "queued"
    assert again.wait(job_id, ("done",), timeout=60)["layer"] == 8

    # where layer k-1 left the head: its last X/Y, and the Z of the file's layer k
    x, y = (float(w[1:]) for w in next(
        line.split()[1:3] for line in reversed(wire(parts[k - 1])) if " X" in line and " Y" in line
    ))  # fmt: skip
    z_layer = 0.2 * (k + 1)  # layer k's Z, where the kill left the head
    after = [cmd for n, cmd in pty.printer.log[n_log:] if n is not None and cmd != "M105"]
    assert after[0] == "M110 N0"
    assert after[1:16] == [
        "M140 S60", "M104 S205", "M190 S60", "M109 S205",
        "G90", f"G92 Z{z_layer:.3f} E0", f"G0 Z{z_layer + 5:.3f} F600", "G28 X0 Y0",
        "M106 S255",  # the fan as the file left it
        f"G0 X{x:.3f} Y{y:.3f} F6000",
        f"G0 Z{z_layer:.3f} F600",  # part k goes to its Z before it lays anything
        "M83", "G1 F3000",
        *wire(parts[k])[:2],
    ]  # fmt: skip
    assert after[14:] == sum((wire(p) for p in parts[k:]), [])
