"""fff G-code read back: plastic volume, build volume, flavour, templates, resume and abort."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from lipro_fff import estimate
from lipro_fff.gcode import (
    Head,
    completion,
    extrusion_lines,
    feature_type,
    retracts,
    write_layer,
)
from lipro_fff.ordering import nearest_order, seam_first, seams_first
from meshes import box

from lipro_core import plugins, profiles
from lipro_core.errors import MachineError, SettingsError
from lipro_core.model import Component, Model
from lipro_core.printer.gcode import parse
from lipro_core.toolpath import PATH_KINDS, Path


@pytest.fixture(scope="module")
def fff():
    return plugins.technology("fff")


@pytest.fixture(scope="module")
def cube_job(fff):
    s = profiles.resolve(fff, overrides=["infill_density=100"])
    model = Model((Component(box(100, 100, 0, 120, 120, 20)),))
    plans = list(fff.start(model, s).plan())
    return s, model, plans


def extruded(lines):
    return sum(parse(ln)[1].get("E", 0.0) for ln in lines if parse(ln)[0] == "G1")


def test_solid_cube_gets_its_own_volume(cube_job):
    s, _, plans = cube_job
    e = extruded([ln for p in plans for ln in p.gcode])
    volume = e * math.pi * (s["filament_diameter"] / 2) ** 2
    assert volume == pytest.approx(8000.0, rel=0.03)
    assert sum(p.material for p in plans) == pytest.approx(volume, rel=1e-4)  # E has 5 decimals


def test_every_move_is_inside_the_build_volume(fff, cube_job):
    s, model, plans = cube_job
    lo, hi = fff.build_volume(s)
    lines = (
        fff.start(model, s).prologue()
        + [ln for p in plans for ln in p.gcode]
        + fff.start(model, s).epilogue()
    )
    seen = 0
    for ln in lines:
        code, args = parse(ln)
        if code in ("G0", "G1"):
            for i, axis in enumerate("XYZ"):
                if axis in args:
                    assert lo[i] <= args[axis] <= hi[i], ln
                    seen += 1
    assert seen > 10000


def test_layer_comments_speeds_temperatures_and_fan(cube_job):
    s, _, plans = cube_job
    assert [p.gcode[0] for p in plans] == [f";LAYER:{k}" for k in range(len(plans))]
    first = {parse(ln)[1].get("F") for ln in plans[0].gcode if "E" in ln and "X" in ln}
    assert first == {None, s["first_layer_speed"] * 60}
    later = {parse(ln)[1].get("F") for ln in plans[1].gcode if "E" in ln and "X" in ln}
    assert later == {None, s["print_speed"] * 60}
    assert f"M104 S{s['nozzle_temperature']:g}" in plans[1].gcode
    assert "M106 S255" in plans[s["fan_from_layer"]].gcode
    assert [p.z for p in plans[:3]] == pytest.approx([0.2, 0.4, 0.6])


def test_prologue_header_relative_extrusion_and_templates(fff, cube_job):
    s, model, _ = cube_job
    pro = fff.start(model, s).prologue()
    assert pro[0] == ";FLAVOR:Marlin"
    assert ";  infill_density = 100.0" in pro
    assert "M83" in pro and "G90" in pro
    assert f"M190 S{s['bed_temperature']:g}" in pro
    epi = fff.start(model, s).epilogue()
    assert "G0 Z30 F600" in epi and "M84" in epi
    bad = s.replace(start_gcode="M104 S{nozzle_temp}\n")
    with pytest.raises(SettingsError, match=r"unknown placeholder \{nozzle_temp\}"):
        fff.start(model, bad).prologue()


def test_resume_prologue_homes_xy_only_and_sets_z(fff, cube_job):
    s, model, _ = cube_job
    pro = fff.start(model, s).resume_prologue(10)
    codes = [ln for ln in pro if not ln.startswith(";")]
    assert "G28 X0 Y0" in codes and "G28" not in codes
    assert "G92 Z7.200 E0" in codes  # top of layer 10 (2.2 mm) + the 5 mm abort lift
    assert codes.index("M109 S205") < codes.index("G28 X0 Y0")
    plans = list(fff.start(model, s).plan(range(10, 12)))
    assert [p.index for p in plans] == [10, 11]
    # the first move of a resumed job travels over the part before going down
    moves = [ln for ln in plans[0].gcode if ln.startswith("G0")]
    assert moves[0].startswith("G0 X") and moves[1] == "G0 Z2.200"


def test_abort_makes_the_machine_safe(fff, cube_job):
    s = cube_job[0]
    assert fff.abort(s) == ["M104 S0", "M140 S0", "M107", "G91", "G1 Z5 F600", "G90", "M84"]


def test_travel_between_islands_retracts_and_hops(fff):
    s = profiles.resolve(fff, overrides=["z_hop=0.4", "retract_before_travel=50"])
    model = Model((Component(box(50, 50, 0, 60, 60, 1)), Component(box(62, 50, 0, 72, 60, 1))))
    plan = next(iter(fff.start(model, s).plan(range(2, 3))))
    g = list(plan.gcode)
    retracts = [i for i, ln in enumerate(g) if ln.startswith("G1 E-")]
    assert len(retracts) == 2  # layer change + the hop to the other island
    i = retracts[1]
    assert g[i + 1] == "G0 Z1.000 F9000" and g[i + 3] == "G0 Z0.600"
    assert g[i + 4].startswith("G1 E0.8")


def test_trapezoid_time():
    t = estimate.trapezoid_time(np.array([100.0]), np.array([50.0]), np.zeros(1), np.zeros(1), 1000)
    assert t == pytest.approx(100 / 50 + 50 / 1000)
    t = estimate.trapezoid_time(np.array([1.0]), np.array([50.0]), np.zeros(1), np.zeros(1), 1000)
    assert t == pytest.approx(2 * math.sqrt(1000) / 1000)


def test_too_thick_layers_are_refused_when_the_settings_resolve(fff):
    with pytest.raises(SettingsError, match="'layer_height': 0.5 mm must be smaller than the line"):
        profiles.resolve(fff, overrides=["layer_height=0.5"])


def test_impeller_gcode_stays_inside_the_build_volume(fff):
    from pathlib import Path

    from lipro_core import model as model_mod
    from lipro_core.printer.guard import Limits
    from lipro_core.runner import place

    path = Path(__file__).resolve().parents[1] / "examples" / "impeller.p3d"
    s = profiles.resolve(fff, "ultimaker2go")
    model = place(model_mod.load(str(path)), fff.build_volume(s))
    n = fff.start(model, s).layer_count
    assert n == 399  # 0.2 mm first layer + 398 × 0.1 mm = 40 mm
    plans = list(fff.start(model, s).plan(range(0, n, 57)))
    assert [p.index for p in plans] == list(range(0, n, 57))
    lines = (
        fff.start(model, s).prologue()
        + [ln for p in plans for ln in p.gcode]
        + fff.start(model, s).epilogue()
    )
    limits = Limits.from_settings(fff, s)
    lo, hi = fff.build_volume(s)
    for ln in lines:
        limits.check(ln)
        code, args = parse(ln)
        if code in ("G0", "G1"):
            xyz = [args.get(a) for a in "XYZ"]
            assert all(v is None or lo[i] <= v <= hi[i] for i, v in enumerate(xyz)), ln
    assert all(p.material > 0 and p.time > 0 for p in plans)


def test_layer_time_of_a_square_loop_and_its_travel(fff):
    s = profiles.resolve(fff, overrides=["retract_length=0", "acceleration=1000"])
    ring = np.array([[10.0, 10.0], [30.0, 10.0], [30.0, 30.0], [10.0, 30.0]])
    loop = Path("external_perimeter", ring, 0.45, 0.2, 30.0, closed=True)
    moves = write_layer(3, 0.8, 0.2, [loop], s, Head(0.0, 10.0), None)
    edge = 20 / 30 + 30 / 1000  # right-angle corners: each edge starts and stops at rest
    v = s["travel_speed"]
    travel = 10 / v + v / 1000 if v * v / 1000 <= 10 else 2 * math.sqrt(10 / 1000)
    assert moves.time == pytest.approx(4 * edge + travel)
    assert moves.material == pytest.approx(80 * (0.25 * 0.2 + math.pi * 0.01), rel=1e-4)
    assert [p.kind for p in moves.paths] == ["travel", "external_perimeter"]
    marks = [";LAYER:3", ";LAYER_CHANGE", ";Z:0.8", ";HEIGHT:0.2"]
    moves_ = ["G0 Z0.800 F9000", "G0 X10.000 Y10.000", ";TYPE:External perimeter"]
    assert moves.lines[:7] == marks + moves_
    e = 20 * (0.25 * 0.2 + math.pi * 0.01) / (math.pi * 0.875**2)  # 0.67698 mm of filament
    assert moves.lines[7] == f"G1 X30.000 Y10.000 E{e:.5f} F1800"
    assert len(moves.lines) == 11


def test_a_layer_outside_the_build_volume_is_refused(fff):
    s = profiles.resolve(fff)
    model = Model((Component(box(210, 100, 0, 230, 120, 1)),))  # the bed is 220 mm wide
    with pytest.raises(MachineError, match=r"layer 0: .* X 0\.\.220 Y 0\.\.220 Z 0\.\.250 mm"):
        next(iter(fff.start(model, s).plan()))


def test_an_empty_layer_has_no_marker_but_keeps_its_commands(fff):
    s = profiles.resolve(fff, overrides=["fan_from_layer=4"])
    head = Head(5.0, 6.0)
    moves = write_layer(4, 1.0, 0.2, [], s, head, None)
    assert moves.lines == ["M106 S255"] and moves.paths == []  # the fan still goes on
    assert (moves.time, moves.material, head.x, head.y) == (0.0, 0.0, 5.0, 6.0)
    assert write_layer(5, 1.2, 0.2, [], s, head, None).lines == []


def test_type_comments_name_each_feature_when_it_changes(fff):
    s = profiles.resolve(fff, overrides=["retract_length=0"])
    sq = np.array([[10.0, 10.0], [30.0, 10.0], [30.0, 30.0], [10.0, 30.0]])
    line = np.array([[12.0, 12.0], [28.0, 12.0]])
    kinds = ["perimeter", "external_perimeter", "bottom_skin", "bottom_skin", "support"]
    shapes = [sq + 1, sq, line, line + [0, 1], line + [0, 2]]
    paths = [
        Path(k, p, 0.45, 0.2, 30.0, closed=len(p) == 4) for k, p in zip(kinds, shapes, strict=True)
    ]
    types = [x for x in write_layer(0, 0.2, 0.2, paths, s, Head(), None).lines if "TYPE" in x]
    names = ["Perimeter", "External perimeter", "Solid infill", "Support material"]
    assert types == [f";TYPE:{n}" for n in names]
    above = [x for x in write_layer(7, 1.6, 0.2, paths, s, Head(), None).lines if "TYPE" in x]
    assert above[2] == ";TYPE:Bridge infill"  # a bottom skin above layer 0 lies on air
    assert feature_type("support_interface", 3) == "Support material interface"
    assert all(feature_type(k, 1) in PRUSA_NAMES for k in PATH_KINDS if k != "travel")


#: The feature names PrusaSlicer 2.5's G-code viewer recognises after ``;TYPE:``.
PRUSA_NAMES = {
    "Perimeter", "External perimeter", "Overhang perimeter", "Internal infill",
    "Solid infill", "Top solid infill", "Ironing", "Bridge infill", "Gap fill",
    "Skirt/Brim", "Support material", "Support material interface", "Wipe tower", "Custom",
}  # fmt: skip


def _greedy(starts, ends, pos):
    """The nearest-neighbour tour written plainly, one item at a time (a start wins ties)."""
    left, out, p = list(range(len(starts))), [], np.asarray(pos, float)
    while left:
        options = [(float(((starts[i] - p) ** 2).sum()), 0, i) for i in left]
        if ends is not None:
            options += [(float(((ends[i] - p) ** 2).sum()), 1, i) for i in left]
        _, rev, i = min(options, key=lambda o: (o[0], o[1], left.index(o[2])))
        left.remove(i)
        out.append((i, bool(rev)))
        p = (starts[i] if rev else ends[i]) if ends is not None else starts[i]
    return out


def test_nearest_order_matches_the_plain_greedy_tour_ties_included():
    rng = np.random.default_rng(7)
    grid = rng.integers(0, 6, size=(40, 2)).astype(float)  # many equal distances
    ends = rng.integers(0, 6, size=(40, 2)).astype(float)
    assert nearest_order(grid, None, (2.0, 3.0)) == _greedy(grid, None, (2.0, 3.0))
    tour = nearest_order(grid, ends, (2.0, 3.0))
    assert tour == _greedy(grid, ends, (2.0, 3.0))
    assert sorted(i for i, _ in tour) == list(range(40)) and any(rev for _, rev in tour)
    assert nearest_order(np.zeros((0, 2)), None, (0.0, 0.0)) == []


def test_loops_start_at_the_vertex_nearest_the_seam():
    square = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]])
    tri = np.array([[50.0, 50.0], [60.0, 50.0], [55.0, 60.0]])
    seam = np.array([0.0, 220.0])
    out = seams_first([square, tri, square[::-1]], seam)
    assert out[0].tolist() == [[0, 10], [0, 0], [10, 0], [10, 10]]
    assert out[1].tolist() == [[55, 60], [50, 50], [60, 50]]
    assert out[2] is not square and out[2].tolist() == [[0, 10], [10, 10], [10, 0], [0, 0]]
    assert seam_first(tri, seam).tolist() == out[1].tolist()


def _printf(xy, e):
    rows = zip(xy.tolist(), e.tolist(), strict=True)
    return [f"G1 X{x:.3f} Y{y:.3f} E{v:.5f}" for (x, y), v in rows]


#: values that "%f" rounds at a tie, or whose product by 10**places lands near one
_VALUE = st.one_of(
    st.floats(-1200, 1200),
    st.sampled_from([0.0625, 12.3455, 2.0005, 0.0005, 99.9995, 998.9996, 0.000005, 1.234565]),
    st.sampled_from([-0.0, -0.0004, -12.3455, 998.99, 999.0, float("nan"), float("inf")]),
    st.integers(-999999, 999999).map(lambda i: i / 1000 + 0.0005),
)


@given(st.lists(st.tuples(_VALUE, _VALUE, _VALUE), max_size=40))
@settings(max_examples=300, deadline=None)
def test_extrusion_lines_are_printf_formatting(rows):
    values = np.array(rows, dtype=float).reshape(-1, 3)
    assert extrusion_lines(values[:, :2], values[:, 2]) == _printf(values[:, :2], values[:, 2])


def test_extrusion_lines_of_many_rounded_coordinates():
    rng = np.random.default_rng(3)
    values = np.round(rng.uniform(0, 300, (20000, 3)), 4) + rng.choice([0, 5e-6, -5e-4], (20000, 3))
    assert extrusion_lines(values[:, :2], values[:, 2]) == _printf(values[:, :2], values[:, 2])
    assert extrusion_lines(np.zeros((0, 2)), np.zeros(0)) == []


def test_a_written_file_gets_its_time_filament_and_progress(fff, tmp_path):
    """The file sink completes the file: ``;TIME:``, ``M73`` after each layer's opening
    comments, at the share of the plan's time done before it (a small box: 10 layers)."""
    from lipro_core import runner

    stl, out = tmp_path / "box.stl", tmp_path / "box.gcode"
    box(100, 100, 0, 110, 110, 2).save_stl(stl)
    work = runner.prepare(stl, "fff", output=out)
    plans = list(work.job.plan())
    summary = runner.execute(work)
    total = sum(p.time for p in plans)
    text = out.read_text()
    lines = text.splitlines()
    assert lines[:3] == [
        ";FLAVOR:Marlin",
        f";TIME:{round(total)}",
        f";Filament used: {sum(p.info['filament_length'] for p in plans) / 1000:.5f}m",
    ]
    m73 = [ln for ln in lines if ln.startswith("M73")]
    done = np.cumsum([0.0] + [p.time for p in plans])
    want = [f"M73 P{int(100 * t / total)} R{round((total - t) / 60)}" for t in done[:-1]]
    assert m73 == [*want, "M73 P100 R0"]
    at = lines.index(";LAYER:3")
    assert lines[at : at + 5] == [";LAYER:3", ";LAYER_CHANGE", ";Z:0.8", ";HEIGHT:0.2", want[3]]
    assert lines[-3].startswith("; estimated printing time (normal mode) = 0h ")
    assert summary["gcode_lines"] == len(lines)
    off = tmp_path / "off.gcode"
    runner.run(stl, "fff", output=off, overrides=["remaining_times=false"])
    assert "M73" not in off.read_text() and off.read_text().startswith(";FLAVOR:Marlin\n;TIME:")


def test_completion_skips_layers_without_a_marker():
    """An empty layer (no marker, no time) does not shift the progress of the next ones."""
    s = {"filament_diameter": 1.75, "filament_density": 1.24, "remaining_times": True}
    text = ";FLAVOR:Marlin\n;LAYER:0\n;Z:0.2\nG1 X1\n;LAYER:2\nG1 X2\n;END\n"
    done = completion(s, [(0, 120.0, 10.0), (1, 0.0, 0.0), (2, 60.0, 5.0)])(text)
    assert [ln for ln in done.splitlines() if ln[:3] in (";TI", "M73")] == [
        ";TIME:180", "M73 P0 R3", "M73 P66 R1", "M73 P100 R0"
    ]  # fmt: skip


def test_travels_inside_the_section_do_not_retract_with_combing(fff):
    """A 40 mm square section; travels 0: the layer change (inside), 1: 30 mm inside,
    2: 1 mm inside, 3: 30 mm out of it and back, 4: 1 mm across a notch-free edge out."""
    import shapely

    part = shapely.box(100, 100, 140, 140)
    travels = np.array(
        [
            [[110, 110], [112, 110]],
            [[105, 105], [135, 105]],
            [[120, 120], [121, 120]],
            [[105, 139], [135, 139]],
            [[139.5, 120], [140.5, 120]],
        ],
        float,
    )
    travels[3, 1] = [135, 150]  # leaves the part
    length = np.linalg.norm(travels[:, 1] - travels[:, 0], axis=1)

    def which(*over):
        s = profiles.resolve(fff, overrides=list(over))
        return np.nonzero(retracts(travels, length, s, part, 0.45)[0])[0].tolist()

    assert which() == [3, 4]  # combing on, no retraction on the layer change
    assert which("combing=0") == [1, 3, 4]  # the old rule: long travels retract
    assert which("combing_max_distance=20") == [1, 3, 4]
    assert which("retract_layer_change=1") == [0, 3, 4]
    assert which("retract_length=0") == []


def test_progress_goes_after_the_opening_comments_of_each_layer_marker_at_a_line_start():
    from lipro_fff.gcode import _marked

    text = ";LAYER:0\n;Z:0.2\nG1 X1\nG1 X2 ;LAYER:7\n;LAYER:1\n;LAYER:2\n;c\nG1 X3\n;LAYER:\n"
    assert _marked(text, lambda n: f"M73 P{n}\n") == (
        ";LAYER:0\n;Z:0.2\nM73 P0\nG1 X1\nG1 X2 ;LAYER:7\n"  # mid-line: not a marker
        ";LAYER:1\n;LAYER:2\n;c\nM73 P1\nG1 X3\n;LAYER:\n"  # 2 is one of 1's comments
    )
