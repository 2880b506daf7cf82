"""The OctoPrint-compatible subset, driven the way PrusaSlicer's "send to OctoPrint" does."""

import os

import pytest
from lipro_web.config import Printer
from lipro_web.machine import GcodeMachine
from web_support import EXAMPLES, FAST, Live, executed, pty_printer, wire

from lipro_core import __version__, runner

pytestmark = pytest.mark.skipif(not hasattr(os, "openpty"), reason="needs a pseudo-terminal")

BOUNDARY = "------------------------PrusaSlicerBoundary"


@pytest.fixture
def live(tmp_path, monkeypatch):
    monkeypatch.setattr(GcodeMachine, "sender_options", FAST)
    pty = pty_printer(slow_ack=1, slow_ack_delay=0.002)
    live = Live(tmp_path, {"mk": Printer("mk", "fff", "generic-marlin", pty.path, {})})
    yield live, pty
    live.close()
    pty.stop()


def cube_gcode() -> list[str]:
    """A LIPRO G-code file of the cube's first 6 layers, with its comments."""
    work = runner.setup(EXAMPLES / "cube.p3d", "fff", {}, "generic-marlin", [], "0:6")
    lines = list(work.job.prologue())
    for plan in work.job.plan(work.layers):
        lines += plan.gcode
    return lines + list(work.job.epilogue())


def prusaslicer_upload(live, name: str, data: bytes, start: bool):
    """The request PrusaSlicer sends: X-Api-Key, multipart with print, path and the file."""
    parts = [
        ("print", None, b"true" if start else b"false"),
        ("path", None, b"prints"),
        ("file", name, data),
    ]
    body = b""
    for field, filename, value in parts:
        disposition = f'form-data; name="{field}"'
        if filename:
            disposition += f'; filename="{filename}"'
        body += f"--{BOUNDARY}\r\nContent-Disposition: {disposition}\r\n".encode()
        if filename:
            body += b"Content-Type: application/octet-stream\r\n"
        body += b"\r\n" + value + b"\r\n"
    body += f"--{BOUNDARY}--\r\n".encode()
    headers = {"Content-Type": f"multipart/form-data; boundary={BOUNDARY}"}
    return live.request("POST", "/api/files/local", body, headers=headers)


def test_prusaslicer_upload_with_print_true_starts_the_print(live):
    live, pty = live
    version = live.get("/api/version").json  # PrusaSlicer's "Test" button
    assert version == {
        "api": "0.1",
        "server": __version__,
        "text": f"OctoPrint (LIPRO {__version__})",
    }
    lines = cube_gcode()
    r = prusaslicer_upload(live, "cube.gcode", "\n".join(lines).encode() + b"\n", start=True)
    assert r.status == 201, r.body
    assert r.headers["location"].endswith("/api/files/local/prints/cube.gcode")
    local = r.json["files"]["local"]
    assert r.json["done"] is True
    assert (local["name"], local["path"], local["origin"]) == (
        "cube.gcode",
        "prints/cube.gcode",
        "local",
    )

    seen = set()
    while True:
        job = live.get("/api/job").json
        seen.add(job["state"])
        if job["state"] == "Printing":
            assert job["job"]["file"]["name"] == "cube.gcode"
            # 100 while the end sequence is still going out (OctoPrint reports it so too)
            assert 0.0 <= job["progress"]["completion"] <= 100.0
            state = live.get("/api/printer").json["state"]
            assert state["flags"]["printing"] is (state["text"] == "Printing")
            seen.add("printer " + state["text"])
        if job["state"] == "Operational" and "Printing" in seen:
            break
    ours = live.get("/api/v1/jobs").json
    assert [(j["state"], j["error"]) for j in ours] == [("done", None)]
    assert job["progress"]["completion"] == 100.0
    assert "printer Printing" in seen
    assert job["job"]["file"] == {
        "name": "cube.gcode",
        "path": "prints/cube.gcode",
        "display": "cube.gcode",
        "origin": "local",
        "size": len("\n".join(lines)) + 1,
        "date": job["job"]["file"]["date"],
    }
    assert executed(pty.printer) == wire(lines)  # every line of the file, once, in order
    ours = live.get("/api/v1/jobs").json
    assert [(j["file"], j["state"], j["layers"]) for j in ours] == [
        ("prints/cube.gcode", "done", [0, 6])  # layers by ;LAYER:n, the start in layer 0
    ]
    temps = live.get("/api/printer").json["temperature"]
    # the last report (every 2 s): during the first layer (210) or after it (205)
    assert temps["tool0"]["target"] in (210.0, 205.0) and temps["bed"]["target"] == 60.0


def test_uploaded_gcode_goes_through_the_guard_before_any_line_is_sent(live):
    live, pty = live
    bad = ["G28", "G1 X10 Y10 Z0.3 F3000", ";LAYER:1", "G1 X500 Y10 E1"]
    r = prusaslicer_upload(live, "bad.gcode", "\n".join(bad).encode(), start=True)
    assert r.status == 422
    assert r.json["error"] == (
        "bad.gcode line 4: refused 'G1 X500 Y10 E1': X would go to 500 mm, outside the "
        "build volume X 0..220 mm"
    )
    assert pty.printer.log == []
    assert live.get("/api/v1/jobs").json == []


def test_octoprint_job_commands_pause_resume_cancel(live):
    live, pty = live
    r = prusaslicer_upload(live, "cube.gcode", "\n".join(cube_gcode()).encode(), start=False)
    assert r.status == 201 and live.get("/api/v1/jobs").json == []  # print=false: stored only
    assert live.post("/api/job", {"command": "start"}).status == 409  # nothing selected
    live.server.selected["mk"] = "prints/cube.gcode"
    assert live.post("/api/job", {"command": "start"}).status == 204
    job_id = live.get("/api/v1/jobs").json[0]["id"]
    live.wait(job_id, ("running",))
    assert live.post("/api/job", {"command": "pause", "action": "pause"}).status == 204
    assert live.wait(job_id, ("paused",))
    assert live.get("/api/job").json["state"] == "Paused"
    assert live.get("/api/printer").json["state"]["flags"]["paused"] is True
    assert live.post("/api/job", {"command": "pause", "action": "toggle"}).status == 204
    live.wait(job_id, ("running", "done"))
    assert live.post("/api/job", {"command": "cancel"}).status in (204, 409)
    assert live.wait(job_id, ("cancelled", "done"))["state"] in ("cancelled", "done")
    assert live.post("/api/job", {"command": "jump"}).status == 400
    conn = live.get("/api/connection").json
    assert conn["current"]["port"] == pty.path and conn["current"]["state"] == "Operational"
    files = live.get("/api/files/local").json["files"]
    assert [(f["path"], f["type"]) for f in files] == [
        ("cube.p3d", "model"),
        ("prints/cube.gcode", "machinecode"),
    ]
