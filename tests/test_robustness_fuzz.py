"""Hypothesis fuzz across module boundaries: hostile input ends in a LiproError or valid output.

- random printer profiles (right and wrong types, out-of-range, NaN, junk keys and braces in
  the templates) -> profiles.resolve -> the fff technology -> planned G-code the guard accepts;
- hostile sweep profiles and guides (repeated, collinear, U-turning points, odd shapes) ->
  sweep -> xsect;
- the fff plugin's shells and infill on random polygons with holes: rings simple, inside
  the section, shells and infill never crossing each other;
- the G-code parser and the guard against random lines, and the guard against the virtual
  printer: no line the guard lets through moves the machine outside the build volume.

The existing fuzz tests (test_section_fuzz, test_streaming_fuzz, test_geometry_sweep) cover
valid meshes, the sender's replies and gentle sweeps; these fill the gaps between them.
"""

from __future__ import annotations

import functools
import json
import math
import tempfile
import warnings
from pathlib import Path

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st
from lipro_fff.clip import to_region
from lipro_fff.infill import fill
from lipro_fff.perimeters import perimeters
from lipro_sim.faults import Faults
from lipro_sim.marlin import VirtualMarlin
from shapely.geometry import LinearRing, LineString, Polygon

from lipro_core import plugins, profiles
from lipro_core.errors import LiproError, MachineError, ModelError, SettingsError
from lipro_core.geometry import sweep
from lipro_core.geometry.mesh import MeshWarning
from lipro_core.printer import Limits, frame, parse
from lipro_core.printer.gcode import GcodeError
from lipro_core.section import OpenMeshWarning, xsect
from lipro_core.testing import cube_model

FUZZ = dict(deadline=None, suppress_health_check=[HealthCheck.too_slow])


# ---- random printer profiles -----------------------------------------------------------

FFF = plugins.technology("fff")
SCHEMA = profiles.schema_for(FFF)
JUNK_KEYS = ["nozzle_temp", "speed", "Layer_Height", "bed", "x"]
GCODE_WORDS = ["G28", "G90", "G91", "G1", "G0", "M104", "M140", "M109", "X", "Y", "Z", "F", "S"]


def _numbers(s, integer: bool):
    lo = -1e6 if s.minimum is None else s.minimum
    hi = 1e6 if s.maximum is None else s.maximum
    inside = st.integers(math.ceil(lo), math.floor(hi)) if integer else st.floats(lo, hi)
    outside = st.sampled_from([lo - 1, hi + 1, -1e9, 1e9])
    extra = [] if integer else [st.just(math.nan), st.just(math.inf)]
    bad = st.one_of(outside.map(int if integer else float), *extra)
    return st.one_of(*[inside] * 8, bad)


def _template():
    word = st.one_of(
        st.sampled_from(GCODE_WORDS),
        st.integers(-50, 400).map(str),
        st.sampled_from(["{nozzle_temperature}", "{bed_size_y}", "{park_z}", "{nope}", "{", "}"]),
    )
    line = st.lists(word, min_size=1, max_size=4).map(" ".join)
    return st.lists(line, max_size=5).map("\n".join)


def value_for(s):
    """Mostly plausible values for setting ``s``, often of the wrong type or out of range."""
    wrong = st.one_of(st.text(max_size=5), st.booleans(), st.lists(st.integers(0, 9), max_size=3))
    if s is None:
        return wrong
    right = {
        "int": _numbers(s, True),
        "float": _numbers(s, False),
        "bool": st.booleans(),
        "str": _template(),
        "list": st.lists(_numbers(s, False), min_size=0, max_size=3),
    }[s.type]
    if s.choices is not None:
        right = st.sampled_from(list(s.choices))
    return st.one_of(*[right] * 10, wrong)


@st.composite
def printer_profiles(draw):
    keys = draw(st.lists(st.sampled_from(sorted(SCHEMA) * 6 + JUNK_KEYS), max_size=5, unique=True))
    return {k: draw(value_for(SCHEMA.get(k))) for k in keys}


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if math.isinf(v) else repr(v))
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return json.dumps(v)  # a JSON string is a TOML basic string
    return "[" + ", ".join(toml_value(x) for x in v) + "]"


@settings(max_examples=60, **FUZZ)
@given(printer_profiles(), st.sampled_from(["fff"] * 8 + ["dlp", None]))
def test_random_printer_profiles_resolve_or_name_the_problem(values, technology):
    head = "" if technology is None else f'technology = "{technology}"\n'
    text = head + "[settings]\n" + "".join(f"{k} = {toml_value(v)}\n" for k, v in values.items())
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "p.toml"
        path.write_text(text)
        try:
            s = profiles.resolve(FFF, path)
        except SettingsError as exc:
            message = str(exc)
            assert "\n" not in message and str(path) in message or "--set" not in message
            return
    assert technology == "fff"
    for key, value in values.items():  # every value given is the value used
        if isinstance(value, list):
            assert np.array_equal(s[key], np.array(value, dtype=float), equal_nan=True)
        else:
            assert s[key] == value
    model = cube_model((6.0, 6.0, 1.0))
    try:
        count = FFF.start(model, s).layer_count
        volume = FFF.build_volume(s)
        if np.any(np.ptp(model.bounds, axis=0) > volume[1] - volume[0]):
            return
        model = model.translated(*(volume[1] - volume[0] - 6.0) / 2 * np.array([1, 1, 0]))
        prologue, epilogue = FFF.start(model, s).prologue(), FFF.start(model, s).epilogue()
        guard = Limits.from_settings(FFF, s)
        guard.check_all(prologue, "start G-code")
    except LiproError:
        return
    for layer in FFF.start(model, s).plan(range(min(2, count))):
        guard.check_all(layer.gcode, f"layer {layer.index}")  # the planner never breaks a limit
    with pytest.raises(MachineError) if _refused(epilogue, s) else _nothing():
        Limits.from_settings(FFF, s).check_all(epilogue)


def _refused(lines, s) -> bool:
    try:
        Limits.from_settings(FFF, s).check_all(lines)
    except MachineError:
        return True
    return False


class _nothing:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


@settings(max_examples=150, **FUZZ)
@given(
    st.lists(
        st.one_of(
            st.text(max_size=25),
            st.builds(
                "{}={}".format,
                st.sampled_from(sorted(SCHEMA) + JUNK_KEYS),
                st.one_of(st.text(max_size=8), st.floats().map(repr), st.integers().map(str)),
            ),
        ),
        max_size=4,
    )
)
def test_random_set_overrides_resolve_or_name_the_key(overrides):
    try:
        s = profiles.resolve(FFF, None, overrides)
    except SettingsError as exc:
        assert "\n" not in str(exc)
        return
    for item in overrides:  # every override that resolved is a valid, finite value
        key = item.partition("=")[0].strip()
        value = s[key]
        if isinstance(value, float):
            assert math.isfinite(value)


# ---- hostile sweeps --------------------------------------------------------------------

GRID = st.integers(-3, 3).map(float)  # a coarse grid: repeated and collinear points are common


def arrays(cols: int, max_rows: int = 7):
    return st.lists(
        st.lists(GRID, min_size=cols, max_size=cols), min_size=0, max_size=max_rows
    ).map(lambda rows: np.array(rows, dtype=float).reshape(-1, cols))


@settings(max_examples=150, **FUZZ)
@given(
    st.one_of(arrays(2), arrays(3, 4), st.just(np.zeros(4))),
    st.one_of(arrays(2), st.just([[0, 0], [1, 0], [math.nan, 1]])),
    st.one_of(arrays(3), arrays(2), st.just([[0, 0, 0], [0, 0, math.inf]])),
    st.one_of(st.floats(-1000, 1000), st.just(math.nan), st.just("x")),
    st.one_of(st.none(), st.floats(-1, 3), st.lists(st.floats(0, 3), max_size=3)),
    st.floats(-4, 4),
)
def test_hostile_sweeps_give_a_mesh_or_a_model_error(a, b, guide, twist, scale, z):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MeshWarning)
        try:
            mesh = sweep(a, b, guide, twist=twist, scale=scale)
        except ModelError as exc:
            assert str(exc).startswith("sweep: ") and "\n" not in str(exc)
            return
    assert np.isfinite(mesh.vertices).all()
    assert mesh.faces.min() >= 0 and mesh.faces.max() < len(mesh.vertices)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OpenMeshWarning)
        section = xsect([mesh], [1], z)
    assert section.to_shapely().is_valid
    assert section.area >= 0 and np.isfinite(section.area)


# ---- fff shells and infill on random polygons ----------------------------------------


@st.composite
def stars(draw, r_lo=2.0, r_hi=12.0, centre=None):
    n = draw(st.integers(3, 14))
    gaps = np.array(draw(st.lists(st.floats(0.2, 1.0), min_size=n, max_size=n)))
    ang = np.cumsum(gaps) / gaps.sum() * 2 * np.pi
    r = np.array(draw(st.lists(st.floats(r_lo, r_hi), min_size=n, max_size=n)))
    cx, cy = centre if centre is not None else (draw(st.floats(-8, 8)), draw(st.floats(-8, 8)))
    return np.column_stack([cx + r * np.cos(ang), cy + r * np.sin(ang)])


@st.composite
def sections(draw):
    """Rings of 1-3 overlapping stars and maybe a hole in the first: (rings, shapely truth)."""
    outers = draw(st.lists(stars(), min_size=1, max_size=3))
    rings, shape = list(outers), shapely.union_all([Polygon(r) for r in outers])
    if draw(st.booleans()):
        c = outers[0].mean(axis=0)
        inner = np.min(np.hypot(*(outers[0] - c).T)) * 0.9  # a star ring contains this disc?
        if inner > 1.0 and Polygon(outers[0]).contains(shapely.Point(c).buffer(inner)):
            hole = draw(stars(0.3 * inner, inner, centre=tuple(c)))[::-1]  # clockwise
            rings.append(hole)
            rest = shapely.union_all([Polygon(r) for r in outers[1:]])
            shape = shapely.union(Polygon(outers[0]).difference(Polygon(hole)), rest)
    return rings, shape


def shape_of(region) -> shapely.Geometry:
    """A clipper region (outer rings CCW, holes CW, nested, disjoint) as one shapely shape."""
    return functools.reduce(
        shapely.symmetric_difference, [Polygon(r) for r in region.rings()], Polygon()
    )


@settings(max_examples=50, **FUZZ)
@given(
    sections(),
    st.integers(0, 4),
    st.floats(0.3, 1.2),
    st.floats(0.7, 1.0),
    st.floats(0, 180),
    st.floats(0.5, 4.0),
)
def test_shells_and_infill_are_simple_inside_and_never_cross(
    sec, count, width, spacing_ratio, angle, infill_spacing
):
    rings, truth = sec
    assume(truth.area > 1.0)
    spacing = width * spacing_ratio
    loops, inside = perimeters(to_region(rings), count, width, spacing, reach=0.1 * width)
    tol = 1e-3
    grown = truth.buffer(tol)
    shells = []
    for i, loop in enumerate(loops):
        for r in loop:
            assert r.ndim == 2 and r.shape[1] == 2 and len(r) >= 3 and np.isfinite(r).all()
            ring = LinearRing(r)
            assert ring.is_simple, f"shell {i} crosses itself"
            assert grown.covers(ring), f"shell {i} leaves the section"
            shells.append(ring)
    for a in range(len(shells)):
        for b in range(a + 1, len(shells)):
            assert not shells[a].intersects(shells[b]), "two shells cross or touch"
    if len(loops) < count:  # too thin for every shell: no infill
        assert inside == []
    lines = fill(inside, infill_spacing, angle) if inside else []
    room = shape_of(inside).buffer(tol)
    scans = []
    for p in lines:
        assert p.ndim == 2 and len(p) >= 2 and len(p) % 2 == 0 and np.isfinite(p).all()
        # p[0]-p[1], p[2]-p[3], ... are scan lines; the connectors between them are
        # checked by test_infill_connectors_stay_inside_a_notch
        scans += [(p[i], p[i + 1]) for i in range(0, len(p), 2)]
    if scans:
        scan = shapely.MultiLineString(scans)
        assert room.covers(scan) and grown.covers(scan), "an infill line leaves its region"
        assert scan.is_simple, "two infill lines cross or overlap"
        assert all(not scan.intersects(r) for r in shells), "an infill line touches a shell"


def test_the_outer_shell_keeps_half_a_width_from_a_short_edge():
    quad = np.array([[-0.709, 1.870], [-1.497, -1.326], [1.771, -0.929], [2.0, 0.0]])
    loops, _ = perimeters(to_region([quad]), 1, 1.0, 1.0)
    outline = LinearRing(quad)
    assert len(loops) == 1
    assert all(outline.distance(LinearRing(r)) >= 0.5 - 0.01 for r in loops[0])  # today 0.15


def test_infill_connectors_stay_inside_a_notch():
    u = np.array([[0, 0], [10, 0], [10, 10], [7, 10], [7, 3], [3, 3], [3, 10], [0, 10]], float)
    lines = fill(to_region([u]), 3.0, 90.0)
    outside = Polygon(u).buffer(1e-6)
    assert all(outside.covers(LineString(p)) for p in lines)  # today: 3.8 mm across the slot


# ---- the G-code parser and the guard -----------------------------------------------------

LETTERS = "GMTXYZEFSRNPIJ*;() .-+e"
WORD = st.one_of(
    st.sampled_from(["G0", "G1", "G28", "G90", "G91", "G92", "M104", "M140", "M109", "G20", "G2"]),
    st.builds(
        lambda letter, v: f"{letter}{v}",
        st.sampled_from("XYZEFSR"),
        st.one_of(
            st.floats(allow_nan=False, allow_infinity=False, width=32).map(lambda v: f"{v:g}"),
            st.sampled_from(["", "-", "1e999", "nan", "inf", ".", "1.2.3", "+5", "-0"]),
        ),
    ),
    st.text(LETTERS, max_size=4),
)
LINES = st.one_of(st.lists(WORD, max_size=5).map(" ".join), st.text(max_size=20))
VOLUME = np.array([[0.0, 0.0, 0.0], [200.0, 180.0, 150.0]])


class _Tech:
    def build_volume(self, settings):
        return VOLUME


LIMITS = {"max_nozzle_temperature": 250.0, "max_bed_temperature": 100.0, "max_speed": 150.0}


@settings(max_examples=300, **FUZZ)
@given(LINES)
def test_the_parser_reads_a_line_or_says_it_cannot(line):
    try:
        code, params = parse(line)
    except GcodeError as exc:
        assert "\n" not in str(exc)
        return
    assert code == "" or (code[0] in "GMT" and code[1:].replace(".", "", 1).isdigit())
    assert all(len(k) == 1 and k.isupper() for k in params)
    assert all(isinstance(v, float) for v in params.values())


@settings(max_examples=150, **FUZZ)
@given(st.lists(LINES, max_size=25))
def test_the_guard_refuses_with_a_machine_error_only(lines):
    guard = Limits.from_settings(_Tech(), LIMITS)
    for line in lines:
        try:
            guard.check(line)
        except MachineError as exc:
            assert "\n" not in str(exc)


MOVE = st.one_of(
    st.builds(
        lambda code, axes: " ".join([code, *axes]),
        st.sampled_from(["G0", "G1"]),
        st.lists(
            st.builds(lambda a, v: f"{a}{v:.3f}", st.sampled_from("XYZ"), st.floats(-60, 260)),
            min_size=1,
            max_size=3,
        ),
    ),
    st.sampled_from(["G90", "G91", "G28", "G28 X", "G28 Z"]),
    st.builds(lambda a, v: f"G92 {a}{v:.3f}", st.sampled_from("XYZ"), st.floats(-100, 100)),
    st.builds(lambda v: f"M104 S{v:.0f}", st.floats(0, 400)),
    st.builds(lambda v: f"M140 S{v:.0f}", st.floats(0, 200)),
)


@settings(max_examples=150, **FUZZ)
@given(st.lists(MOVE, min_size=1, max_size=30))
@example(["G0 X110", "G0 X-1", "G92 X0", "G0 X91"])  # a refused line once moved the state
def test_nothing_the_guard_accepts_takes_the_printer_outside_its_limits(moves):
    """The guard and an independent model of Marlin (the virtual printer) agree."""
    guard = Limits.from_settings(_Tech(), LIMITS)
    printer = VirtualMarlin(Faults(banner=False))
    accepted = ["G28"]  # homed first: before that the machine's position is unknown
    guard.check("G28")
    for line in moves:
        try:
            guard.check(line)
        except MachineError:
            continue
        accepted.append(line)
    for n, line in enumerate(accepted, 1):
        printer.receive((frame(n, line) + "\n").encode())
    assert printer.job_log() == accepted
    s = printer.state
    low, high = np.array(s.low), np.array(s.high)
    moved = np.isfinite(low)
    assert np.all(low[moved] >= VOLUME[0][moved] - 1e-3), (low, accepted)
    assert np.all(high[moved] <= VOLUME[1][moved] + 1e-3), (high, accepted)
    assert s.nozzle_target <= LIMITS["max_nozzle_temperature"]
    assert s.bed_target <= LIMITS["max_bed_temperature"]
