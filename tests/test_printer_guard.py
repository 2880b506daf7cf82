"""Safety limits: the guard refuses out-of-volume moves, hot temperatures and fast feeds."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lipro_core.errors import MachineError
from lipro_core.printer.guard import Limits


class Box:
    def build_volume(self, settings):
        return np.array([[0.0, 0.0, 0.0], [200.0, 180.0, 150.0]])


SETTINGS = {"max_nozzle_temperature": 260.0, "max_bed_temperature": 100.0, "max_speed": 150.0}


def limits(settings=SETTINGS):
    return Limits.from_settings(Box(), settings)


def test_from_settings():
    g = limits()
    assert g.volume.tolist() == [[0, 0, 0], [200, 180, 150]]
    assert (g.max_nozzle, g.max_bed, g.max_feed) == (260.0, 100.0, 9000.0)


def test_moves_inside_pass():
    g = limits()
    g.check_all(["G28", "G1 X200 Y180 Z150 F9000", "G0 X0 Y0", "G1 X100.00005"])
    assert g.position == {"X": 100.00005, "Y": 0.0, "Z": 150.0}


@pytest.mark.parametrize(
    "line, axis, value",
    [("G1 X200.5", "X", 200.5), ("G0 Y-1", "Y", -1), ("G1 Z150.01", "Z", 150.01)],
)
def test_absolute_move_outside_refused(line, axis, value):
    with pytest.raises(MachineError, match=rf"{axis} would go to {value:g} mm, outside the build"):
        limits().check(line)


def test_relative_moves_tracked():
    g = limits()
    g.check_all(["G28", "G1 Z140", "G91", "G1 Z5", "G1 Z5"])
    with pytest.raises(MachineError, match="Z would go to 155 mm"):
        g.check("G1 Z5")


def test_relative_move_unknown_position_is_not_checked():
    g = limits()
    g.check_all(["G91", "G1 Z500"])  # never homed: position unknown, nothing to compare
    assert g.position["Z"] is None


def test_g92_offsets_shift_absolute_checks():
    g = limits()
    g.check_all(["G28", "G1 X100", "G92 X0"])  # logical 0 is machine 100
    g.check("G1 X100")  # machine 200: the edge
    with pytest.raises(MachineError, match="X would go to 201 mm"):
        g.check("G1 X101")


def test_g92_before_homing_declares_position():
    g = limits()
    g.check("G92 Z140")
    g.check("G91")
    with pytest.raises(MachineError, match="Z would go to 151 mm"):
        g.check("G1 Z11")


@pytest.mark.parametrize(
    "line, name",
    [
        ("M104 S270", "max_nozzle_temperature 260"),
        ("M109 R261", "max_nozzle"),
        ("M140 S101", "max_bed_temperature 100"),
        ("M190 S120", "max_bed"),
    ],
)
def test_hot_temperatures_refused(line, name):
    with pytest.raises(MachineError, match=name):
        limits().check(line)


def test_temperatures_at_limit_pass():
    limits().check_all(["M104 S260", "M109 S260", "M140 S100", "M190 R100", "M104 S0"])


def test_fast_feed_refused():
    with pytest.raises(MachineError, match=r"F9001 mm/min is above max_speed 150 mm/s"):
        limits().check("G1 X10 F9001")


def test_absent_limits_are_the_cores_machine_defaults_never_skipped():
    g = limits({})
    assert (g.max_nozzle, g.max_bed, g.max_feed) == (260.0, 110.0, 300.0 * 60)
    g.check_all(["M104 S260", "M140 S110", "G1 X10 F18000"])
    for line, key in (
        ("M104 S261", "max_nozzle"),
        ("M140 S111", "max_bed"),
        ("G1 F18060", "max_sp"),
    ):
        with pytest.raises(MachineError, match=key):
            g.check(line)
    with pytest.raises(MachineError, match="outside the build volume"):
        g.check("G1 X300")


@pytest.mark.parametrize(
    "line, msg",
    [
        ("G1 X", "X has no number"),
        ("G20", "inch"),
        ("G1 X10 F0", "positive feed"),
        ("M104 S-5", "temperature >= 0"),
        ("G1 X1e999", "not a finite number"),
        ("M117 *** printing ***", "start of the checksum"),
    ],
)
def test_malformed_lines_refused(line, msg):
    with pytest.raises(MachineError, match=msg):
        limits().check(line)


def test_where_names_the_line():
    with pytest.raises(MachineError, match=r"^layer 3 line 2: refused 'G1 X999'"):
        limits().check_all(["G28", "G1 X999"], "layer 3")


_LINE = st.one_of(
    st.builds(
        lambda code, words: code + "".join(f" {a}{v}" for a, v in words),
        st.sampled_from(["G0", "G1"]),
        st.lists(
            st.tuples(
                st.sampled_from("XYZEF"),
                st.sampled_from(
                    # 400 digits overflow to inf; "٣" is a digit to float() but not to Marlin
                    ["0", "5", "199.5", "250", "-1", "1.", ".5", "nan", "3e2", "0.0", "007"]
                    + ["-0", "1" * 400, "1.2.3", "-", "٣", "5E2", "12.34567", "12.3456789012345"]
                    + ["0.30000000000000004", "199.50001", "-0.000", "0.1", "200.00009"]
                ),
            ),
            max_size=4,
        ),
    ),
    st.sampled_from(
        [
            "G90",
            "G91",
            "G92 X10",
            "G28",
            ";LAYER:1",
            "G1 X5 ; c",
            "M106 S255",
            "G1 X5*3",
            "M104 S300",
            "",
            "G1  X5",
            "G1 X5 ",
            "G01 X5",
            "G1 x5",
            "G1 X5\nG1 X999",
            "G1 X5\rG1 X999",
        ]
    ),
)


@given(st.lists(_LINE, max_size=30))
@settings(max_examples=300, deadline=None)
def test_block_check_is_the_same_as_line_by_line(lines):
    """check_all's numpy fast path refuses exactly what check() refuses, with the same
    message, and leaves the same tracked position."""
    fast, slow = limits(), limits()
    fast_error = slow_error = None
    try:
        fast.check_all(lines, "layer 3")
    except MachineError as e:
        fast_error = str(e)
    try:
        for i, line in enumerate(lines, 1):
            slow.check(line, f"layer 3 line {i}")
    except MachineError as e:
        slow_error = str(e)
    assert fast_error == slow_error
    assert (fast.position, fast.offset, fast.absolute) == (
        slow.position,
        slow.offset,
        slow.absolute,
    )


def test_check_all_returns_the_text_it_checked():
    lines = ["G28", "G1 X1 Y2 F1800", "G1 X3 E0.5", ";LAYER:1", "G0 X4"]
    assert limits().check_all(lines) == "G28\nG1 X1 Y2 F1800\nG1 X3 E0.5\n;LAYER:1\nG0 X4\n"
    assert limits().check_all([]) == ""


def test_a_run_of_moves_names_the_refused_line():
    lines = ["G28", ";LAYER:0", *(f"G1 X{i} Y1 E0.1" for i in range(50)), f"G1 X1 Y1 E{'1' * 400}"]
    with pytest.raises(MachineError, match=r"^layer 2 line 53: refused .*E is not a finite"):
        limits().check_all(lines, "layer 2")
    with pytest.raises(MachineError, match=r"^layer 2 line 4: refused 'G1 X2 F0'"):
        limits().check_all(["G28", "G1 X1", "G1 X1.5", "G1 X2 F0", "G1 X3"], "layer 2")


def test_a_zero_max_speed_refuses_every_feed_rate_in_a_run():
    g = limits({"max_speed": 0.0})
    with pytest.raises(MachineError, match=r"line 2: .*F100 mm/min is above max_speed 0 mm/s"):
        g.check_all(["G28", "G1 X1 F100", "G1 X2"], "job")


def test_a_run_of_moves_is_read_as_float_reads_it():
    """The fast path reads each number exactly as float() does (up to 15 digits by
    scaling, more line by line), so the tracked position is the last number's float."""
    rng = np.random.default_rng(7)
    g = limits()
    g.check_all(["G28"])
    for places in range(0, 9):
        xs = rng.uniform(0, 179, 40)
        words = [f"{x:.{places}f}" for x in xs] + ["123.4567890123456789"[: 5 + places]]
        g.check_all([f"G1 X{w} Y{w} E0.01" for w in words])
        assert g.position["X"] == g.position["Y"] == float(words[-1])
