"""A job on a machine that stops leaves a record; ``lipro resume FILE`` continues it exactly
(issue 18 item 3)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from lipro_sim import ports
from test_safety import ctrl_c_at_layer

from lipro_core import cli

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


@pytest.fixture
def part(tmp_path):
    path = tmp_path / "cube.p3d"
    path.write_text((EXAMPLES / "cube.p3d").read_text())
    return path


def lipro(capsys, *argv):
    ports._last.clear()
    rc = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def test_a_stopped_job_resumes_from_its_record(capsys, monkeypatch, part):
    job = ["run", "--tech", "fff", part, "-D", "size=4", "--set", "layer_height=0.25"]
    ctrl_c_at_layer(monkeypatch, 6)
    rc, out, err = lipro(capsys, *job, "--port", "sim")
    record = part.with_name("cube.lipro-job.json")
    assert rc == 130
    last = err.splitlines()[-1]
    assert last.startswith("lipro: error: stopped by Ctrl-C after 6 of 16 layers")
    assert last.endswith(f"; or resume with: lipro resume {record}")
    data = json.loads(record.read_text())
    resume = data["resume_from"]
    assert f"resume with --resume-from {resume}" in last and 1 <= resume <= 6
    assert {k: data[k] for k in ("technology", "params", "profile", "overrides", "port")} == {
        "technology": "fff",
        "params": {"size": "4"},
        "profile": None,
        "overrides": ["layer_height=0.25"],
        "port": "sim",
    }
    monkeypatch.undo()
    rc, out, err = lipro(capsys, "resume", record)
    assert (rc, err) == (0, "")
    assert f"layers: {16 - resume}\n" in out  # the same 16 layers of 0.25 mm, from `resume`
    resumed = ports.last_printer().job_log()
    rc, _, _ = lipro(capsys, *job, "--port", "sim", "--resume-from", resume)
    assert rc == 0 and ports.last_printer().job_log() == resumed  # exactly the expert's way
    rc, _, _ = lipro(capsys, "run", "--tech", "fff", part, "--port", "sim", "--resume-from", resume)
    assert ports.last_printer().job_log() != resumed  # retyped without the settings: other layers


def test_a_changed_model_is_refused_unless_forced(capsys, monkeypatch, part):
    ctrl_c_at_layer(monkeypatch, 3)
    assert lipro(capsys, "run", "--tech", "fff", part, "--port", "sim")[0] == 130
    monkeypatch.undo()
    record = part.with_name("cube.lipro-job.json")
    part.write_text(part.read_text().replace("20.0", "25.0"))
    rc, out, err = lipro(capsys, "resume", record)
    assert (rc, out) == (2, "")
    assert err == (
        f"lipro: error: {record}: the model {part} has changed since the job stopped, so its "
        "layers may differ; start again with `lipro run`, or resume anyway with --force\n"
    )
    assert lipro(capsys, "resume", record, "--force")[0] == 0
