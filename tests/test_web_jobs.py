"""Jobs through a real uvicorn: the queue, cancel's safe end, emergency stop, two printers at
once, and a DLP pause on the virtual projector."""

import os

import pytest
from lipro_web.config import Printer
from lipro_web.machine import GcodeMachine
from web_support import EXAMPLES, FAST, Live, executed, pty_printer, wire

from lipro_core import runner

pytestmark = pytest.mark.skipif(not hasattr(os, "openpty"), reason="needs a pseudo-terminal")

MACHINE = {"bottom_layers": 1, "perimeters": 1}
#: What cancel sends (fff's abort lines): heaters off, fan off, lift, motors off.
SAFE_END = ["M104 S0", "M140 S0", "M107", "G91", "G1 Z5 F600", "G90", "M84"]


@pytest.fixture
def printers(tmp_path, monkeypatch):
    """``start(n, **faults)``: a Live server with printers p1..pn on pseudo-terminals."""
    monkeypatch.setattr(GcodeMachine, "sender_options", FAST)
    made = []

    def start(n=1, **faults):
        ptys = [pty_printer(**faults) for _ in range(n)]
        table = {
            f"p{i + 1}": Printer(f"p{i + 1}", "fff", "generic-marlin", p.path, MACHINE)
            for i, p in enumerate(ptys)
        }
        live = Live(tmp_path, table)
        made.append((live, ptys))
        return live, ptys

    yield start
    for live, ptys in made:
        live.close()
        for p in ptys:
            p.stop()


def job_lines(layers: str, pause: int | None = None) -> tuple[list[str], list[str]]:
    """The cube at MACHINE's settings as sent: (prologue and the layers before ``pause``, the
    layers from ``pause`` planned again and the epilogue); all in the first without a pause."""
    overrides = [f"{k}={v}" for k, v in MACHINE.items()]
    work = runner.setup(EXAMPLES / "cube.p3d", "fff", {}, "generic-marlin", overrides, layers)
    _tech, todo = work.technology, work.layers
    cut = todo.stop if pause is None else pause

    def lines(which):
        return [x for p in work.job.plan(which) for x in wire(p.gcode)]

    before = wire(work.job.prologue()) + lines(range(todo.start, cut))
    after = lines(range(cut, todo.stop)) if cut < todo.stop else []
    after += wire(work.job.epilogue())
    return before, after


def unnumbered(printer) -> list[str]:
    return [cmd for n, cmd in printer.log if n is None]


def test_second_job_waits_in_the_queue_then_runs_after_a_cancel(printers):
    live, (pty,) = printers()
    first = live.post(
        "/api/v1/jobs", {"file": "cube.p3d", "printer": "p1", "layers": "0:6", "pause_at": 3}
    ).json
    second = live.post("/api/v1/jobs", {"file": "cube.p3d", "printer": "p1", "layers": "0:2"})
    assert second.status == 201 and second.json["state"] == "queued"
    live.wait(first["id"], ("paused",))
    p1 = live.get("/api/v1/printers/p1").json
    assert (p1["state"], p1["job"], p1["queue"]) == ("paused", first["id"], [second.json["id"]])
    assert live.get(f"/api/v1/jobs/{second.json['id']}").json["state"] == "queued"
    third = live.post("/api/v1/jobs", {"file": "cube.p3d", "printer": "p1", "layers": "0:1"}).json
    moved = live.post(f"/api/v1/jobs/{third['id']}/move", {"before": second.json["id"]})
    assert moved.status == 200
    assert live.get("/api/v1/printers/p1").json["queue"] == [third["id"], second.json["id"]]
    assert live.post(f"/api/v1/jobs/{first['id']}/move", {"before": None}).status == 409
    n_paused = len(pty.printer.log)

    r = live.post(f"/api/v1/jobs/{first['id']}/cancel")
    assert r.status == 200 and r.json["state"] == "cancelled"
    done = live.wait(second.json["id"], ("done",))
    assert done["layer"] == 2
    third = live.get(f"/api/v1/jobs/{third['id']}").json
    assert third["state"] == "done" and third["finished"] < done["started"]  # moved ahead
    # the safe end reached the printer right after the pause, before the second job
    log = [cmd for _, cmd in pty.printer.log[n_paused:]]
    assert log[: len(SAFE_END)] == SAFE_END
    assert unnumbered(pty.printer) == SAFE_END
    # then the third job and the second, whole: the printer's log ends with their lines
    tail = sum(job_lines("0:1"), []) + sum(job_lines("0:2"), [])
    assert executed(pty.printer)[-len(tail) :] == tail
    history = live.get("/api/v1/jobs?printer=p1").json
    assert [(j["id"], j["state"]) for j in history] == [
        (third["id"], "done"),
        (second.json["id"], "done"),
        (first["id"], "cancelled"),
    ]


def test_cancel_of_a_running_job_stops_mid_layer_with_the_safe_end(printers):
    live, (pty,) = printers(slow_ack=1, slow_ack_delay=0.002)
    job = live.post("/api/v1/jobs", {"file": "cube.p3d", "printer": "p1", "layers": "0:8"}).json
    while live.get(f"/api/v1/jobs/{job['id']}").json["layer"] < 2:
        pass
    r = live.post(f"/api/v1/jobs/{job['id']}/cancel")
    assert r.status == 200 and r.json["state"] == "cancelled"
    assert unnumbered(pty.printer) == SAFE_END
    sent = executed(pty.printer)
    whole = sum(job_lines("0:8"), [])
    assert len(sent) < len(whole) and sent == whole[: len(sent)]  # stopped, nothing extra
    assert pty.printer.state.nozzle_target == 0 and not pty.printer.state.motors


def test_emergency_stop_reaches_the_printer_at_once(printers):
    live, (pty,) = printers(slow_ack=1, slow_ack_delay=0.002)
    job = live.post("/api/v1/jobs", {"file": "cube.p3d", "printer": "p1", "layers": "0:8"}).json
    while live.get(f"/api/v1/jobs/{job['id']}").json["layer"] < 1:
        pass
    r = live.post("/api/v1/printers/p1/emergency-stop")
    assert (r.status, r.json) == (200, {"printer": "p1", "sent": "M112"})
    failed = live.wait(job["id"], ("failed",), timeout=10)
    assert failed["error"] == "stopped by an emergency stop (M112)"
    assert pty.printer.state.halted and "M112" in unnumbered(pty.printer)
    assert pty.printer.state.nozzle_target == 0 and pty.printer.state.bed_target == 0
    assert live.get("/api/v1/printers/p1").json["state"] == "halted"


def test_two_printers_print_two_jobs_at_once(printers):
    live, ptys = printers(2)
    ids = [
        live.post(
            "/api/v1/jobs", {"file": "cube.p3d", "printer": p, "layers": "0:4", "pause_at": 2}
        ).json["id"]
        for p in ("p1", "p2")
    ]
    for i in ids:
        live.wait(i, ("paused",))
    states = {p["name"]: p["state"] for p in live.get("/api/v1/printers").json}
    assert states == {"p1": "paused", "p2": "paused"}  # both at layer 2 at the same time
    for i in ids:
        assert live.post(f"/api/v1/jobs/{i}/resume").status == 200
    for i in ids:
        assert live.wait(i, ("done",))["layer"] == 4
    before, after = job_lines("0:4", pause=2)
    for pty in ptys:
        got = executed(pty.printer)
        assert len(got) == len(before) + 13 + len(after)  # the job and one pause (13 lines)
        assert got[: len(before)] == before and got[len(got) - len(after) :] == after


@pytest.fixture
def dlp_paused(tmp_path):
    """A DLP job of 6 layers on the virtual projector, paused before layer 3: (live, job)."""
    live = Live(tmp_path, {"d": Printer("d", "dlp", "generic-dlp", "sim", {})})
    job = live.post(
        "/api/v1/jobs", {"file": "cube.p3d", "printer": "d", "layers": "0:6", "pause_at": 3}
    ).json
    yield live, live.wait(job["id"], ("paused",))
    live.close()


def test_dlp_pause_blanks_and_lifts_then_exposes_every_layer(dlp_paused):
    from lipro_sim.ports import last_printer
    from lipro_sim.projector import last_projector

    live, paused = dlp_paused
    projector, stage = last_projector(), last_printer()
    assert paused["layer"] == 3 and len(projector.frames) == 3
    assert projector._lit is None  # dark
    top2 = 0.05 * 3  # generic-dlp: 0.05 mm layers; layer 2's top
    assert stage.state.z == pytest.approx(top2 + 5.0)  # lifted by max(lift_distance, 5)
    assert live.post(f"/api/v1/jobs/{paused['id']}/resume").status == 200
    assert live.wait(paused["id"], ("done",))["layer"] == 6
    assert len(projector.frames) == 6


def test_dlp_emergency_stop_darkens_the_projector_and_halts_the_stage(dlp_paused):
    from lipro_sim.ports import last_printer
    from lipro_sim.projector import last_projector

    live, paused = dlp_paused
    assert live.post("/api/v1/printers/d/emergency-stop").status == 200
    failed = live.wait(paused["id"], ("failed",))
    assert failed["error"] == "stopped by an emergency stop (M112)"
    stage = last_printer()
    assert stage.state.halted and "M112" in [cmd for _, cmd in stage.log]
    assert last_projector()._lit is None and len(last_projector().frames) == 3


FLOATING = """\
from lipro_core import *
base = sweep(rectangle(10, 10), rectangle(10, 10), [[0, 0, 0], [0, 0, 0.6]])
block = sweep(rectangle(4, 4), rectangle(4, 4), [[20, 0, 1.0], [20, 0, 1.4]])
PL = [base, block]
OL = [1, 1]
"""


def test_a_job_with_an_island_has_the_one_islands_warning(printers):
    live, _ = printers(1)
    (live.root / "floating.p3d").write_text(FLOATING)
    job = live.post("/api/v1/jobs", {"file": "floating.p3d", "printer": "p1"}).json
    done = live.wait(job["id"], ("done",))
    # the block's first layer (cut at z 1.1 mm); the part (x -5..22 mm) centred on the bed
    assert done["warnings"] == [
        "floating.p3d: 1 island starts in mid-air, with nothing under it: layer 5 z 1.10 at "
        "x 121.50 y 110.00 (16.00 mm²); add supports or turn the part"
    ]


def test_a_dlp_cancel_darkens_the_projector_within_the_exposure_then_stops_the_stage(tmp_path):
    """On a projector in real time (``sim:?realtime=1``) the first layer is lit for the
    bottom exposure (35 s); cancel ends it at once: dark, then the stage's safe stop."""
    from lipro_sim.ports import last_printer
    from lipro_sim.projector import last_projector

    from lipro_core import plugins, profiles

    bottom = profiles.resolve(plugins.technology("dlp"), "generic-dlp")["bottom_exposure_time"]
    live = Live(tmp_path, {"d": Printer("d", "dlp", "generic-dlp", "sim:?realtime=1", {})})
    try:
        earlier = last_projector()
        job = live.post("/api/v1/jobs", {"file": "cube.p3d", "printer": "d", "layers": "0:2"})
        while (p := last_projector()) is earlier or not p.is_lit:
            pass
        r = live.post(f"/api/v1/jobs/{job.json['id']}/cancel")
        assert (r.status, r.json["state"], r.json["layer"]) == (200, "cancelled", 0)
        projector, stage = last_projector(), last_printer()
        assert bottom == 35.0 and len(projector.frames) == 1 and not projector.is_lit
        assert projector.frames[0].duration < bottom  # cut short, not exposed to the end
        assert [cmd for n, cmd in stage.log if n is None][-1:] == ["M410"]  # the stage stopped
    finally:
        live.close()
