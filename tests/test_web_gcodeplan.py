"""An uploaded G-code file's layers: numbered by its ``;LAYER:n`` markers (lipro_web.printing)."""

from __future__ import annotations

import pytest
from lipro_web.printing import layer_parts

from lipro_core.errors import LiproError

START = ["G28", "G90", "M83", "G1 Z0.2 F600"]


def lipro_file(*layers: list[str]) -> list[str]:
    """A LIPRO-like file: the start, then ``;LAYER:k`` and the moves of each layer k."""
    out = list(START)
    for k, moves in enumerate(layers):
        out += [f";LAYER:{k}", *moves]
    return out


def test_numbered_markers_name_the_parts_and_an_empty_layer_keeps_its_number():
    lines = lipro_file(["G1 X10 E1"], [], ["G1 Z0.6", "G1 X0 E1"], ["G1 Z0.8", "G1 X9 E1"])
    parts, first = layer_parts(lines, "part.gcode")
    assert first == 0
    assert parts == [
        [*START, ";LAYER:0", "G1 X10 E1"],  # the start goes with the first layer
        [";LAYER:1"],  # nothing but its marker: still layer 1
        [";LAYER:2", "G1 Z0.6", "G1 X0 E1"],
        [";LAYER:3", "G1 Z0.8", "G1 X9 E1"],
    ]


def test_a_skipped_number_is_an_empty_layer_and_a_late_first_layer_keeps_its_number():
    lines = [*START, ";LAYER:5", "G1 X1 E1", ";LAYER:7", "G1 X2 E1"]
    parts, first = layer_parts(lines, "part.gcode")
    assert first == 5
    assert parts == [
        [],
        [],
        [],
        [],
        [],
        [*START, ";LAYER:5", "G1 X1 E1"],
        [],
        [";LAYER:7", "G1 X2 E1"],
    ]


def test_cura_raft_layers_count_up_from_0():
    lines = [";LAYER:-2", "G1 X1 E1", ";LAYER:-1", "G1 X2 E1", ";LAYER:0", "G1 X3 E1"]
    parts, first = layer_parts(lines, "cura.gcode")
    assert (first, [p[0] for p in parts]) == (0, [";LAYER:-2", ";LAYER:-1", ";LAYER:0"])


def test_prusaslicer_layer_changes_follow_the_start():
    lines = [*START, ";LAYER_CHANGE", "G1 X1 E1", ";LAYER_CHANGE", "G1 X2 E1"]
    parts, first = layer_parts(lines, "prusa.gcode")
    assert (first, parts) == (
        0,
        [START, [";LAYER_CHANGE", "G1 X1 E1"], [";LAYER_CHANGE", "G1 X2 E1"]],
    )
    assert layer_parts(START, "plain.gcode") == ([START], 0)


def test_a_marker_that_goes_down_is_refused_naming_its_line():
    with pytest.raises(LiproError) as e:
        layer_parts([";LAYER:0", "G1 X1 E1", ";LAYER:2", ";LAYER:1"], "part.gcode")
    assert str(e.value) == (
        "part.gcode line 4: ;LAYER:1 comes after ;LAYER:2; layer markers must go up"
    )


@pytest.fixture
def server(tmp_path, monkeypatch):
    """``make(text, **job)``: a live server with one virtual printer and ``part.gcode``
    holding text; the job posted: (live, job json, printer)."""
    from lipro_web.config import Printer
    from lipro_web.machine import GcodeMachine
    from web_support import FAST, Live, pty_printer

    monkeypatch.setattr(GcodeMachine, "sender_options", FAST)
    made = []

    def make(text: str, **job):
        pty = pty_printer()
        live = Live(tmp_path, {"p": Printer("p", "fff", "generic-marlin", pty.path, {})})
        made.append((live, pty))
        (live.root / "part.gcode").write_text(text)
        r = live.post("/api/v1/jobs", {"file": "part.gcode", "printer": "p", **job})
        assert r.status == 201, r.body
        return live, r.json, pty

    yield make
    for live, pty in made:
        live.close()
        pty.stop()


def test_a_job_pauses_at_the_files_own_layer_number(server):
    """A LIPRO file whose layers 3 and 4 are empty: 6 layers (counting parts with moves
    after the start gives 5), and pause_at 2 stops before ;LAYER:2's moves."""
    from web_support import executed, wire

    layers = [["G1 X10 Y10 E1"], ["G1 Z0.4", "G1 X20 Y10 E1"], ["G1 Z0.6", "G1 X30 Y10 E1"]]
    layers += [[], [], ["G1 Z1.2", "G1 X60 Y10 E1"]]
    lines = lipro_file(*layers)
    live, job, pty = server("\n".join(lines), pause_at=2)
    assert (job["layers"], job["layer_count"]) == ([0, 6], 6)
    assert live.wait(job["id"], ("paused",))["layer"] == 2
    before = wire(lines[: lines.index(";LAYER:2")])
    sent = executed(pty.printer)
    assert sent[: len(before)] == before  # the start, layers 0 and 1
    assert "G1 X30 Y10 E1" not in sent
