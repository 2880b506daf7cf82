"""Change and continue through the server: a 20 mm cube at 20 % infill, paused, PATCHed to
60 %, resumed; what the virtual printer on a pseudo-terminal executed is compared line by
line with separate runs."""

import os

import pytest
from lipro_web.config import Printer
from lipro_web.machine import GcodeMachine
from web_support import EXAMPLES, FAST, Live, executed, extrusion_by_z, pty_printer, wire, z_heights

from lipro_core import runner

pytestmark = pytest.mark.skipif(not hasattr(os, "openpty"), reason="needs a pseudo-terminal")

#: Small and quick: solid bottom only on layer 0, so layers 1.. are sparse infill.
MACHINE = {"bottom_layers": 1, "perimeters": 2}
LAYERS, PAUSE = "0:10", 5


@pytest.fixture
def fast_sender(monkeypatch):
    monkeypatch.setattr(GcodeMachine, "sender_options", FAST)


@pytest.fixture
def fff(tmp_path, fast_sender):
    pty = pty_printer()
    live = Live(tmp_path, {"fff1": Printer("fff1", "fff", "generic-marlin", pty.path, MACHINE)})
    yield live, pty
    live.close()
    pty.stop()


def separate(density: float):
    """The job at one infill density, planned apart: (setup, layers' G-code by index)."""
    overrides = [f"{k}={v}" for k, v in MACHINE.items()] + [f"infill_density={density}"]
    work = runner.setup(EXAMPLES / "cube.p3d", "fff", {}, "generic-marlin", overrides, LAYERS)
    plans = work.job.plan(work.layers)
    return work, {p.index: wire(p.gcode) for p in plans}


def test_pause_patch_infill_resume_continues_at_60_percent(fff):
    live, pty = fff
    r = live.post(
        "/api/v1/jobs",
        {"file": "cube.p3d", "printer": "fff1", "settings": {"infill_density": 20},
         "layers": LAYERS, "pause_at": PAUSE},
    )  # fmt: skip
    assert r.status == 201, r.body
    job = live.wait(r.json["id"], ("paused",))
    assert (job["layer"], job["layers"], job["progress"]) == (PAUSE, [0, 10], 50.0)

    # refused changes: with the reason, the job untouched
    for key, value in [("layer_height", 0.3), ("filament_diameter", 2.85)]:
        bad = live.patch(f"/api/v1/jobs/{job['id']}", {"settings": {key: value}})
        assert bad.status == 422 and key in bad.json["error"], bad.body
    bad = live.patch(f"/api/v1/jobs/{job['id']}", {"printer": "other"})
    assert bad.status == 422 and "printer" in bad.json["error"]

    r = live.patch(f"/api/v1/jobs/{job['id']}", {"settings": {"infill_density": 60}})
    assert r.status == 200, r.body
    assert r.json["changes"] == [
        {"layer": PAUSE, "params": {}, "settings": {"infill_density": 60}, "warnings": []}
    ]
    assert r.json["settings"] == {"infill_density": 60}
    assert live.post(f"/api/v1/jobs/{job['id']}/resume").status == 200
    done = live.wait(job["id"], ("done",))
    assert (done["layer"], done["progress"], done["error"]) == (10, 100.0, None)
    assert done["changes"][0]["layer"] == PAUSE
    history = live.get(f"/api/v1/jobs/{job['id']}/history").json
    assert [(h["state"], h["layer"], h["message"]) for h in history] == [
        ("queued", None, ""),
        ("running", 0, ""),
        ("paused", PAUSE, ""),
        ("paused", PAUSE, "changed"),
        ("running", PAUSE, ""),
        ("done", 10, ""),
    ]

    work20, at20 = separate(20)
    work60, at60 = separate(60)
    before = wire(work20.job.prologue())
    for k in range(PAUSE):
        before += at20[k]
    # the layers after the pause are planned from layer 5 on: the first travel of the job's
    # plan comes from nowhere, as in a resumed plan
    resumed = [line for p in work60.job.plan(range(PAUSE, 10)) for line in wire(p.gcode)] + wire(
        work60.job.epilogue()
    )

    got = executed(pty.printer)
    assert got[: len(before)] == before  # the layers up to the pause: 20 %, line for line
    assert got[len(got) - len(resumed) :] == resumed  # after it: the 60 % plan, line for line
    middle = got[len(before) : len(got) - len(resumed)]
    x, y = (float(w[1:]) for w in at20[PAUSE - 1][-1].split()[1:3])
    z = 0.2 + (PAUSE - 1) * 0.2
    assert middle == [
        "G91",
        "G1 E-0.80000 F2400",  # retract
        "G90",
        f"G0 Z{z + 5:.3f} F600",  # lift max(z_hop 0, 5 mm)
        "G0 X0.000 Y220.000 F9000",  # park
        "M400",
        "M190 S60",  # temperatures kept: the resume only waits for them
        "M109 S205",
        f"G0 X{x:.3f} Y{y:.3f} F9000",  # back over the position
        f"G0 Z{z:.3f} F600",
        "G91",
        "G1 E0.80000 F2400",  # prime
        "G90",
    ]

    # no line lost or doubled: the printer saw every line number once, in order
    numbers = [n for n, cmd in pty.printer.log if n is not None and not cmd.startswith("M110")]
    assert numbers == list(range(1, len(numbers) + 1))

    # extrusion per layer within 2 % of the separate runs (and 20 % and 60 % do differ)
    end = wire(work60.job.epilogue())
    assert got[len(got) - len(end) :] == end
    start = len(wire(work20.job.prologue()))
    e_got = extrusion_by_z(got[start : len(got) - len(end)])
    e20 = extrusion_by_z(line for k in range(10) for line in at20[k])
    e60 = extrusion_by_z(line for k in range(10) for line in at60[k])
    tops = [round(0.2 + 0.2 * k, 3) for k in range(10)]
    for k, top in enumerate(tops):
        want = e20[top] if k < PAUSE else e60[top]
        assert abs(e_got[top] - want) <= 0.02 * want, (k, e_got[top], want)
        if k >= 1:
            assert e60[top] > 1.1 * e20[top]  # the densities are told apart

    # Z continuous: every layer top once, in order; the pause goes up and back to the same Z
    heights = z_heights(got[start:])
    park = heights[-1]
    assert heights == [*tops[:PAUSE], round(z + 5, 3), round(z, 3), *tops[PAUSE:], park]


def test_params_change_continues_with_the_new_model_and_warns_about_made_layers(fff):
    live, pty = fff
    r = live.post(
        "/api/v1/jobs",
        {"file": "cube.p3d", "printer": "fff1", "params": {"size": 4}, "pause_at": 2},
    )
    assert r.status == 201, r.body
    assert (r.json["layers"], r.json["layer_count"]) == ([0, 20], 20)
    live.wait(r.json["id"], ("paused",))
    too_low = live.patch(f"/api/v1/jobs/{r.json['id']}", {"params": {"size": 0.3}})
    assert too_low.status == 422  # out of the parameter's range: the CLI's sentence
    assert "parameter 'size' must be a number from 1 to 200" in too_low.json["error"]
    changed = live.patch(f"/api/v1/jobs/{r.json['id']}", {"params": {"size": 3}})
    assert changed.status == 200, changed.body
    job = changed.json
    warning = (
        "params {'size': 3} change layer 0, which is already made; the layers before 2 stay "
        "as printed"
    )
    assert job["warnings"] == [warning]
    assert job["changes"] == [{"layer": 2, "params": {"size": 3}, "settings": {},
                              "warnings": [warning]}]  # fmt: skip
    assert (job["params"], job["layers"], job["layer_count"]) == ({"size": 3}, [0, 15], 15)
    live.post(f"/api/v1/jobs/{job['id']}/resume")
    done = live.wait(job["id"], ("done",))
    assert (done["layer"], done["progress"]) == (15, 100.0)
    heights = z_heights(executed(pty.printer))
    assert round(0.2 * 15, 3) in heights and round(0.2 * 16, 3) not in heights  # the new top
