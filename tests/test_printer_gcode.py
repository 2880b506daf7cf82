"""The G-code line parser and Marlin's line framing."""

import math

import pytest

from lipro_core.errors import MachineError
from lipro_core.printer.gcode import GcodeError, checksum, frame, parse, strip_comment, unframe


def test_parse_words_and_comment():
    assert parse("G1 X10 Y-2.5 F1800 ; travel") == ("G1", {"X": 10.0, "Y": -2.5, "F": 1800.0})


def test_parse_normalises_code_and_case():
    assert parse("g01 x.5 e-1.25") == ("G1", {"X": 0.5, "E": -1.25})
    assert parse("G1X10Y20") == ("G1", {"X": 10.0, "Y": 20.0})
    assert parse("G29.1")[0] == "G29.1"


def test_parse_flags_are_nan():
    code, p = parse("G28 X Y")
    assert code == "G28" and set(p) == {"X", "Y"} and all(math.isnan(v) for v in p.values())


def test_parse_blank_and_comments():
    assert parse("") == ("", {})
    assert parse("   ; just a comment") == ("", {})
    assert parse("(paren comment) M104 S200") == ("M104", {"S": 200.0})


def test_parse_text_commands_keep_no_params():
    assert parse("M117 Printing layer 3 of 10") == ("M117", {})


def test_parse_framed_line():
    assert parse("N12 G1 X5*33") == ("G1", {"X": 5.0})
    assert unframe("N12 G1 X5*33") == "G1 X5"


@pytest.mark.parametrize("bad", ["hello", "X10 Y10", "G1 X1.2.3", "G1 X10 %"])
def test_parse_refuses_non_gcode(bad):
    with pytest.raises(MachineError, match="G-code line"):
        parse(bad)


def test_strip_comment():
    assert strip_comment("  G1 X1 ;LAYER:3 ") == "G1 X1"
    assert strip_comment(";LAYER:3") == ""


def test_checksum_and_frame():
    # The well-known handshake line: N0 M110 N0*125.
    assert checksum("N0 M110 N0") == 125
    assert frame(0, "M110 N0") == "N0 M110 N0*125"
    body = "N7 G1 X1"
    x = 0
    for b in body.encode():
        x ^= b
    assert frame(7, "G1 X1") == f"{body}*{x}"


@pytest.mark.parametrize("line", ["G1 X1_0", "G1 X--1"])
def test_numbers_python_would_read_are_not_gcode_numbers(line):
    with pytest.raises(MachineError, match="cannot read"):
        parse(line)


def test_inf_is_letters_not_a_number():
    code, p = parse("G1 Xinf")
    assert code == "G1" and list(p) == ["X", "I", "N", "F"]
    assert all(math.isnan(v) for v in p.values())


@pytest.mark.parametrize("line", ["G1 X999\rG1 X5", "G1 X5 ; note\nG1 X999", "M117 a\rG28"])
def test_a_line_break_inside_a_line_is_refused(line):
    # Marlin would run each piece as a command of its own; the guard sees only one
    with pytest.raises(GcodeError, match="line break inside"):
        parse(line)
    assert parse("G1 X5\r\n") == ("G1", {"X": 5.0})  # a line's own ending is fine
