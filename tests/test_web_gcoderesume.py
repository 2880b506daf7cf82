"""A G-code file's state at a layer and the lines that restart it there (lipro_web.gcoderesume)."""

import os
import time

import pytest
from lipro_web.gcoderesume import FileState, layer_z, restart

from lipro_core.errors import LiproError

#: A PrusaSlicer-like start: absolute extrusion, heats, homes, primes.
START = [
    "M140 S70", "M104 S215", "M190 S70", "M109 S215", "G28", "G90", "M82", "G92 E0",
    "M220 S90", "M221 S95", "M204 P800 T1500",
    "G1 Z0.3 F720", "G1 X10 Y5 E4.5 F1200", "G92 E0",
]  # fmt: skip
#: Layer 1 at Z 0.3 (absolute E), the fan on for the second fan only.
LAYER_1 = [
    ";LAYER_CHANGE", "G1 Z0.3", "G1 X20 Y5 E0.8", "G1 X20 Y15 E1.6 F1800",
    "M106 P1 S128", "G1 E0.8 F2100", "G1 X40 Y40 F9000",
]  # fmt: skip
#: Layer 2 goes to Z 0.5 before it lays anything.
LAYER_2 = [";LAYER_CHANGE", "G1 Z0.5 F720", "G1 X41 Y41 E1.9", "M204 P900 T1500"]


def state_after(*chunks):
    state = FileState()
    for k, chunk in enumerate(chunks):
        state.follow(chunk, f"layer {k}")
    return state


def test_absolute_extrusion_restarts_with_its_e_temperatures_settings_fans_and_feed():
    state = state_after(START, LAYER_1)
    assert state.position == {"X": 40.0, "Y": 40.0, "Z": 0.3, "E": 0.8}
    assert (state.nozzle, state.bed, state.feed, state.printing_z) == (215.0, 70.0, 9000.0, 0.3)
    assert restart(state, 2, LAYER_2, 0.5, 250.0) == [
        ";RESUME_FROM_LAYER:2",
        "M140 S70", "M104 S215", "M190 S70", "M109 S215",
        "G90", "G92 Z0.500 E0", "G0 Z5.500 F600", "G28 X0 Y0",
        "M220 S90", "M221 S95", "M204 P800 T1500", "M106 P1 S128",
        "G0 X40.000 Y40.000 F6000", "G0 Z0.500 F600",  # down to layer 2's own Z
        "G92 E0.80000", "M82", "G1 F9000",
    ]  # fmt: skip


def test_the_last_setting_of_each_kind_is_put_back_in_the_order_they_were_last_set():
    state = state_after(START, LAYER_1, LAYER_2, ["G1 X1 Y1 E2.0", "M220 S100"])
    assert list(state.settings.values()) == ["M221 S95", "M204 P900 T1500", "M220 S100"]


def test_relative_moves_at_the_stop_come_back_relative_and_the_lift_stays_in_the_volume():
    state = state_after(["G28", "M83", "G1 Z10 F600", "G1 X5 Y5 E1", "G91", "G1 X1 E0.5"])
    assert state.position["X"] == 6.0 and not state.absolute and not state.absolute_e
    lines = restart(state, 3, ["G1 X1 Y1 E0.1"], None, 12.0)
    assert lines[lines.index("G90") + 1 : lines.index("G28 X0 Y0")] == [
        "G92 Z10.000 E0",  # no head height known: where the layer starts
        "G0 Z12.000 F600",  # lifted, but not above the machine's top
    ]
    assert lines[-4:] == ["G0 Z10.000 F600", "M83", "G91", "G1 F600"]


def test_a_layer_that_lays_material_before_it_moves_z_is_reached_where_it_starts():
    state = state_after(["G28", "G90", "M83", "G1 Z0.2 F600", "G1 X5 Y5 E1"])
    assert layer_z(["G1 X6 Y5 E0.1", "G1 Z0.4"], state) is None
    assert layer_z(["G1 E-0.8", "G0 F9000 X3 Y4 Z0.4"], state) == 0.4  # Cura's layer start
    assert "G0 Z0.200 F600" in restart(state, 2, ["G1 X6 Y5 E0.1"], 0.4, 250.0)


@pytest.mark.parametrize(
    ("lines", "reason"),
    [
        (["G28", "T1", "G1 X1 Y1 Z1"], "layer 0 line 2 changes to another extruder ('T1')"),
        (["G28", "G92 X5", "G1 X1 Y1 Z1"], "layer 0 line 2 shifts X with G92 ('G92 X5')"),
        (["G90", "G1 X1 Y1"], "the lines before it do not say where Z is"),
        (["M82", "G1 Z1", "G92 E"], "the lines before it do not say where X and Y are"),
    ],
)
def test_what_cannot_restart_safely_is_refused_with_the_reason(lines, reason):
    with pytest.raises(LiproError) as e:
        restart(state_after(lines), 4, [], None, 250.0)
    assert str(e.value) == f"it cannot restart at layer 4: {reason}"


def test_homing_again_undoes_a_g92_shift_of_x_and_y():
    state = state_after(["G28", "G92 X5 Y5", "G28 X Y", "G1 X1 Y1 Z1 F600"])
    assert restart(state, 1, [], None, 250.0)[-5:] == [
        "G0 X1.000 Y1.000 F6000", "G0 Z1.000 F600", "G92 E0.00000", "M82", "G1 F600"
    ]  # fmt: skip


@pytest.fixture
def interrupted(tmp_path, monkeypatch):
    """``make(text, pause_at)``: a G-code job paused at ``pause_at``, the server stopped and
    started again on the same data (the job ``interrupted``): (live, job id, printer)."""
    from lipro_web.config import Printer
    from lipro_web.machine import GcodeMachine
    from web_support import FAST, Live, pty_printer

    monkeypatch.setattr(GcodeMachine, "sender_options", FAST)
    made = []

    def make(text: str, pause_at: int):
        pty = pty_printer()
        printers = {"p": Printer("p", "fff", "generic-marlin", pty.path, {})}
        live = Live(tmp_path, printers)
        made.append((live, pty))
        (live.root / "part.gcode").write_text(text)
        job = live.post(
            "/api/v1/jobs", {"file": "part.gcode", "printer": "p", "pause_at": pause_at}
        )
        assert job.status == 201, job.body
        live.wait(job.json["id"], ("paused",))
        live.close()
        again = Live(tmp_path, printers)
        made.append((again, pty))
        assert again.get(f"/api/v1/jobs/{job.json['id']}").json["state"] == "interrupted"
        return again, job.json["id"], pty

    yield make
    for live, pty in made:
        live.close()
        pty.stop()


LAYERED = "\n".join(["G28", "G90", "M83", "M104 S200", "G1 Z0.2 F600", *LAYER_1[:4]])


def test_an_interrupted_file_with_a_second_extruder_keeps_the_409_with_the_reason(interrupted):
    text = LAYERED + "\nT1\n" + "\n".join(LAYER_2 + LAYER_2)
    live, job_id, pty = interrupted(text, pause_at=2)
    n_log = len(pty.printer.log)
    r = live.post(f"/api/v1/jobs/{job_id}/resume")
    assert (r.status, r.json) == (409, {"error": (
        f"job {job_id} cannot resume: part.gcode: it cannot restart at layer 2: layer 1 line 5 "
        "changes to another extruder ('T1'); slice it again from that layer"
    )})  # fmt: skip
    assert live.get(f"/api/v1/jobs/{job_id}").json["state"] == "interrupted"
    assert len(pty.printer.log) == n_log  # nothing sent


def test_an_interrupted_file_resumes_where_the_pause_left_the_head(interrupted):
    text = LAYERED + "\n" + "\n".join(LAYER_2 + [";LAYER_CHANGE", "G1 Z0.7", "G1 X42 Y42 E1"])
    live, job_id, pty = interrupted(text, pause_at=2)
    n_log = len(pty.printer.log)
    assert live.post(f"/api/v1/jobs/{job_id}/resume").json["state"] == "queued"
    assert live.wait(job_id, ("done",))["layer"] == 4
    after = [cmd for n, cmd in pty.printer.log[n_log:] if n is not None and cmd != "M105"]
    assert after == [
        "M110 N0", "M104 S200", "M109 S200", "G90",
        "G92 Z5.300 E0",  # where the pause lifted it: layer 1's Z 0.3 + 5 mm
        "G0 Z10.300 F600", "G28 X0 Y0",
        "G0 X20.000 Y15.000 F6000", "G0 Z0.500 F600", "M83", "G1 F1800",
        "G1 Z0.5 F720", "G1 X41 Y41 E1.9", "M204 P900 T1500",
        "G1 Z0.7", "G1 X42 Y42 E1",
    ]  # fmt: skip


def test_an_interrupted_file_that_changed_since_the_job_started_is_refused(interrupted):
    """The job records the file's size and mtime; a resume finds the file edited."""
    text = LAYERED + "\n" + "\n".join(LAYER_2 + [";LAYER_CHANGE", "G1 Z0.7", "G1 X42 Y42 E1"])
    live, job_id, pty = interrupted(text, pause_at=2)
    path = live.root / "part.gcode"
    old = path.stat()
    row = live.get(f"/api/v1/jobs/{job_id}").json
    path.write_text(text.replace("E1.9", "E2.9"))  # the same size: only the mtime tells
    os.utime(path, ns=(old.st_atime_ns, old.st_mtime_ns + 2_000_000_000))
    new = path.stat()
    n_log = len(pty.printer.log)
    r = live.post(f"/api/v1/jobs/{job_id}/resume")

    def when(ns: int) -> str:
        return time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(ns / 1e9))

    assert (r.status, r.json) == (409, {"error": (
        f"job {job_id} cannot resume: part.gcode changed since the job started "
        f"({old.st_size} bytes, modified {when(old.st_mtime_ns)}; now {new.st_size} bytes, "
        f"modified {when(new.st_mtime_ns)}), so its layers may not be the ones printed; "
        "start it again as a new job"
    )})  # fmt: skip
    assert live.get(f"/api/v1/jobs/{job_id}").json["state"] == row["state"] == "interrupted"
    assert len(pty.printer.log) == n_log  # nothing sent
    # put back as it was (content and mtime), it resumes
    path.write_text(text)
    os.utime(path, ns=(old.st_atime_ns, old.st_mtime_ns))
    r = live.post(f"/api/v1/jobs/{job_id}/resume")
    assert r.json.get("state") == "queued", r.json
    assert live.wait(job_id, ("done",))["layer"] == 4


def test_a_database_from_before_the_file_columns_gets_them_and_its_jobs_resume(tmp_path):
    import sqlite3

    from lipro_web.store import Store

    old = tmp_path / "old.sqlite3"
    db = sqlite3.connect(old)
    db.execute(
        "CREATE TABLE jobs (id INTEGER PRIMARY KEY AUTOINCREMENT, printer TEXT NOT NULL, "
        "file TEXT NOT NULL, technology TEXT, state TEXT NOT NULL, queue_order REAL, params "
        "TEXT, settings TEXT, layers TEXT, first INTEGER, stop INTEGER, layer_count INTEGER, "
        "layer INTEGER, z REAL, pause_at INTEGER, shift TEXT, error TEXT, warnings TEXT, "
        "created REAL, started REAL, finished REAL, elapsed REAL DEFAULT 0)"
    )
    db.execute("INSERT INTO jobs (printer, file, state) VALUES ('p', 'part.gcode', 'interrupted')")
    db.commit()
    db.close()
    store = Store(old)
    try:
        job = store.job(1)
        assert (job["file"], job["file_size"], job["file_mtime_ns"]) == ("part.gcode", None, None)
        store.update_job(1, file_size=10, file_mtime_ns=5)
        assert (store.job(1)["file_size"], store.job(1)["file_mtime_ns"]) == (10, 5)
    finally:
        store.close()
    Store(old).close()  # opened again: nothing left to add
