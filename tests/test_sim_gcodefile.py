"""The G-code file check: a file's beads against the model's own sections (issue 15)."""

from __future__ import annotations

import json
import math
import re
import warnings
from pathlib import Path

import numpy as np
import pytest
from lipro_sim.gcodefile import arc, read_gcode
from lipro_sim.technology import GcodeCheckWarning, spans

from lipro_core import runner
from lipro_core.errors import LiproError

pytest.importorskip("lipro_fff.technology")

CUBE = str(Path(__file__).resolve().parents[1] / "examples" / "cube.p3d")
SOLID = ["infill_density=100"]


@pytest.fixture(scope="module")
def cube_gcode(tmp_path_factory) -> Path:
    """The 20 mm cube's first 12 layers, solid, as the FFF technology writes them."""
    out = tmp_path_factory.mktemp("gcode") / "cube.gcode"
    runner.run(CUBE, "fff", overrides=SOLID, output=str(out), layers="0:12")
    return out


def check(gcode: Path, report: Path) -> list[dict]:
    """The sim check of ``gcode`` against the cube: the report's layers, without their
    travel (which depends on where the layer before ended), values to 9 decimals."""
    runner.run(CUBE, "sim", overrides=[*SOLID, f"gcode={gcode}"], output=str(report), layers="0:12")
    layers = json.loads(report.read_text())["layers"]
    return [{k: round(v, 9) for k, v in e.items() if k != "travel_mm"} for e in layers]


def test_the_intact_file_covers_every_layer(cube_gcode, tmp_path):
    layers = check(cube_gcode, tmp_path / "r.json")
    assert [e["index"] for e in layers] == list(range(12))
    assert all(e["coverage"] >= 0.95 for e in layers)
    assert all(e["section_mm2"] == pytest.approx(400.0, abs=0.05) for e in layers)
    assert all(e["outside"] == 0.0 for e in layers)
    # the file's beads are FFF's own: the same coverage as the check of FFF's plan
    planned = tmp_path / "planned.json"
    runner.run(CUBE, "sim", overrides=SOLID, output=str(planned), layers="0:12")
    own = json.loads(planned.read_text())["layers"]
    assert [e["coverage"] for e in layers] == pytest.approx([e["coverage"] for e in own], abs=1e-4)


def without_layer(gcode: Path, k: int, out: Path) -> Path:
    """The file with the lines from ``;LAYER:k`` to ``;LAYER:k+1`` removed."""
    text = gcode.read_text()
    a, b = text.index(f";LAYER:{k}\n"), text.index(f";LAYER:{k + 1}\n")
    out.write_text(text[:a] + text[b:])
    return out


def test_a_removed_layer_is_reported_uncovered(cube_gcode, tmp_path):
    intact = check(cube_gcode, tmp_path / "intact.json")
    broken = without_layer(cube_gcode, 5, tmp_path / "broken.gcode")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        layers = check(broken, tmp_path / "broken.json")
    # one warning, the file's: the model's layer 5 is not empty, so the mesh is not blamed
    assert [(w.category, str(w.message)) for w in caught] == [
        (
            GcodeCheckWarning,
            f"{broken}: 1 layer of the model missing from the G-code, left uncovered: layer 5",
        )
    ]
    assert layers[5]["coverage"] == 0.0  # nothing of the file lies on layer 5
    assert layers[5]["uncovered_mm2"] == pytest.approx(400.0, abs=0.05)
    assert layers[5]["material_mm3"] == 0.0
    others = [e for e in layers if e["index"] != 5]
    assert others == [e for e in intact if e["index"] != 5]


def test_a_removed_first_layer_is_coverage_0_not_the_empty_first_layer_refusal(
    cube_gcode, tmp_path
):
    broken = without_layer(cube_gcode, 0, tmp_path / "no0.gcode")
    with pytest.warns(GcodeCheckWarning) as caught:
        layers = check(broken, tmp_path / "no0.json")
    assert [str(w.message) for w in caught] == [
        f"{broken}: 1 layer of the model missing from the G-code, left uncovered: layer 0"
    ]
    assert (layers[0]["coverage"], layers[0]["material_mm3"]) == (0.0, 0.0)
    assert layers[0]["uncovered_mm2"] == pytest.approx(400.0, abs=0.05)
    assert all(e["coverage"] >= 0.95 for e in layers[1:])


def test_layers_by_z_without_markers(cube_gcode, tmp_path):
    """A file without ;LAYER: markers is split by the Z of its extruding moves."""
    plain = tmp_path / "plain.gcode"
    plain.write_text(re.sub(r"^;LAYER:\d+\n", "", cube_gcode.read_text(), flags=re.M))
    marked = check(cube_gcode, tmp_path / "marked.json")
    assert check(plain, tmp_path / "plain.json") == marked


def test_widths_from_extrusion(tmp_path):
    """Absolute E with G92 resets, then relative E: each bead's width from its E per mm."""
    h, d = 0.2, 1.75
    e_per_mm = ((0.45 - h) * h + math.pi * h * h / 4) / (math.pi * d * d / 4)
    e10 = 10 * e_per_mm
    gcode = tmp_path / "t.gcode"
    gcode.write_text(
        "\n".join(
            [
                "G90",
                "M82",
                "G92 E0",
                "G1 Z0.2 F600",
                "G1 X0 Y0",
                ";TYPE:External perimeter",
                f"G1 X10 Y0 E{e10:.9f}",  # 0.45 wide
                f"G1 X10 Y10 E{2 * e10:.9f}",
                "G1 E1.0 ; retract-like move without X/Y: not a bead",
                "G92 E0",
                ";TYPE:Internal infill",
                f"G1 X0 Y10 E{2 * e10:.9f} ; twice the plastic",
                "M83",
                "G1 Z0.4",
                f"G1 X0 Y0 E{e10:.9f} ; relative",
            ]
        )
    )
    layers = read_gcode(gcode).layers
    assert [(layer.index, layer.z) for layer in layers] == [(None, 0.2), (None, 0.4)]
    first = layers[0].paths(h)
    beads = [(p.kind, len(p.points), round(p.width, 9)) for p in first if p.kind != "travel"]
    rounding = h * (1 - math.pi / 4)  # width - spacing of a bead
    assert beads == [
        ("external_perimeter", 3, 0.45),
        ("infill", 2, round(2 * (0.45 - rounding) + rounding, 9)),  # twice the spacing
    ]
    assert [round(p.width, 9) for p in layers[1].paths(h) if p.kind != "travel"] == [0.45]
    assert layers[0].material == pytest.approx(4 * e10 * math.pi * d * d / 4)


def test_layer_spans():
    assert spans([5]) == "layer 5"
    assert spans([2, 3, 4, 9, 12, 13]) == "layers 2–4, 9, 12–13"


def bead_lines(path: Path) -> list[tuple]:
    """(kind, points, closed) of the beads of every layer of a G-code file, points rounded."""
    return [
        (p.kind, np.round(p.points, 6).tolist(), p.closed)
        for layer in read_gcode(path).layers
        for p in layer.paths(0.2)
        if p.kind != "travel"
    ]


def test_arcs_are_read_as_chords_in_both_forms(tmp_path):
    """A quarter turn counter-clockwise by I J, the next quarter by R, then a clockwise
    full circle: chords of the circle of radius 10 about (10, 0) within ARC_TOLERANCE."""
    gcode = tmp_path / "arcs.gcode"
    gcode.write_text(
        "G90\nM83\nG1 Z0.2\nG1 X20 Y0\n"
        "G3 X10 Y10 I-10 J0 E1\n"  # (20, 0) -> (10, 10) about (10, 0)
        "G3 X0 Y0 R10 E1\n"  # -> (0, 0): the centre (10, 0) from R, left of the chord
        "G17\nG2 X0 Y0 I10 J0 E8\n"  # a full circle clockwise from (0, 0), twice the flow
    )
    (layer,) = read_gcode(gcode).layers
    assert layer.z == 0.2
    ends = layer.end  # the travel before the first bead belongs to no layer
    radius = np.hypot(ends[:, 0] - 10, ends[:, 1])
    assert np.abs(radius - 10).max() < 1e-9  # every chord end on the circle
    step = 2 * math.acos(1 - 0.002 / 10)  # the chord that deviates ARC_TOLERANCE
    per_quarter = math.ceil(math.pi / 2 / step)
    assert len(layer.start) == 2 * per_quarter + math.ceil(2 * math.pi / step)
    assert layer.material == pytest.approx(10 * math.pi * 1.75**2 / 4)
    angles = np.degrees(np.arctan2(ends[:, 1], ends[:, 0] - 10))
    half = 2 * per_quarter
    assert angles[[per_quarter - 1, half - 1]] == pytest.approx([90, 180])  # CCW: 0 -> 90 -> 180
    assert np.all(np.diff(np.unwrap(np.radians(angles[half - 1 :]))) < 0)  # then clockwise
    # the two CCW quarters are one bead (same flow), the full circle another, closed
    assert [(kind, len(pts), closed) for kind, pts, closed in bead_lines(gcode)] == [
        ("infill", 1 + half, False),
        ("infill", len(layer.start) - half, True),
    ]


def test_arc_radius_form_long_way_and_centre_of_a_short_clockwise_arc():
    long_way = arc(np.array([0.0, 0, 0]), np.array([10.0, 0, 0]), {"R": -5.0}, clockwise=True)
    short = arc(np.array([0.0, 0, 0]), np.array([10.0, 0, 0]), {"R": 5.0}, clockwise=True)
    # both about (5, 0): clockwise from (0, 0) goes over the top (y > 0) for half a turn
    assert np.abs(np.hypot(short[:, 0] - 5, short[:, 1]) - 5).max() < 1e-12
    assert short[1:-1, 1].min() > 0 and long_way[1:-1, 1].min() > 0  # a half turn either way


@pytest.mark.parametrize(
    ("lines", "reason"),
    [
        (["G18", "G2 X10 Z5 I5 K0 E1"], "is an arc in the G18 plane; only XY arcs (G17)"),
        (["G2 X10 Y0 E1"], "an arc needs its centre as I J, or a radius R and an end"),
        (["G3 R5 E1"], "an arc needs its centre as I J, or a radius R and an end"),
    ],
)
def test_arcs_that_cannot_be_read_are_refused_naming_the_line(tmp_path, lines, reason):
    gcode = tmp_path / "bad.gcode"
    gcode.write_text("\n".join(["G90", "G1 Z0.2", *lines]))
    with pytest.raises(LiproError) as e:
        read_gcode(gcode)
    assert str(e.value).startswith(f"{gcode}:{len(lines) + 2}: {lines[-1]!r}")
    assert reason in str(e.value)
