"""param()'s step=, group= and unit= (shown by `lipro params`), and presets: NAME.p3d.json in
OpenSCAD's Customizer format, used by `lipro run`/`lipro export` with --preset/--preset-file."""

from __future__ import annotations

import json

import pytest

from lipro_core import cli, presets
from lipro_core.geometry.mesh import load_stl
from lipro_core.model import ModelError, ParamError, describe_params, load

BOX = """\
from lipro_core import *

size = param("size", 20.0, min=1, max=100, step=0.5, unit="mm", group="Body", help="edge")
height = param("height", 10.0, min=1, max=100, step=0.5, unit="mm", group="Body")
hollow = param("hollow", False, group="Options", help="cut a hole")
square = polygon(size / sqrt(2), 4, start_angle=45)
PL = [sweep(square, square, [[0, 0, 0], [0, 0, height]])]
OL = [1]
"""


@pytest.fixture
def box(tmp_path):
    path = tmp_path / "box.p3d"
    path.write_text(BOX)
    return path


def run(capsys, *argv):
    code = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_step_unit_and_group_are_declared_and_listed(box, capsys):
    size, height, hollow = describe_params(box)
    assert (size.step, size.unit, size.group) == (0.5, "mm", "Body")
    assert size.to_dict() | {"value": None} == {
        "name": "size", "type": "float", "default": 20.0, "value": None, "minimum": 1,
        "maximum": 100, "choices": None, "help": "edge", "step": 0.5, "group": "Body",
        "unit": "mm",
    }  # fmt: skip
    assert (hollow.step, hollow.unit, hollow.group) == (None, "", "Options")
    code, out, _ = run(capsys, "params", box)
    assert code == 0
    assert out.splitlines() == [
        "name    type   default  valid                   step  unit  group    help",
        "size    float  20.0     a number from 1 to 100  0.5   mm    Body     edge",
        "height  float  10.0     a number from 1 to 100  0.5   mm    Body",
        "hollow  bool   false    true or false                       Options  cut a hole",
    ]


@pytest.mark.parametrize(
    "args, message",
    [
        ("step=0", "param('x'): step=0 must be a positive number"),
        ("step=1", "param('x'): step=1 needs a numeric default"),
        ("unit=3", "param('x'): unit=3 must be a string such as 'mm'"),
        ("group=None", "param('x'): group=None must be a string"),
    ],
)
def test_bad_declarations_are_one_sentence(tmp_path, args, message):
    default = '"a"' if args == "step=1" else "1.0"
    path = tmp_path / "bad.p3d"
    path.write_text(f"from lipro_core import *\nx = param('x', {default}, {args})\n")
    with pytest.raises(ModelError) as err:
        describe_params(path)
    assert str(err.value) == f"{path}, line 2: {message}"


def test_presets_from_the_file_beside_the_script(box, tmp_path, capsys):
    presets.preset_file(box).write_text(
        json.dumps(
            {
                "fileFormatVersion": "1",
                "parameterSets": {"big": {"size": "30", "height": 30}, "flat": {"height": "2"}},
            }
        )
    )
    assert presets.values(box, "big") == {"size": "30", "height": "30"}
    out = tmp_path / "big.stl"
    assert run(capsys, "export", box, "--preset", "big", "-o", out)[0] == 0
    assert load_stl(out).volume == pytest.approx(30 * 30 * 30)
    # -D wins over the preset
    assert run(capsys, "export", box, "--preset", "big", "-D", "height=10", "-o", out)[0] == 0
    assert load_stl(out).volume == pytest.approx(30 * 30 * 10)
    code, _, err = run(capsys, "export", box, "--preset", "tall", "-o", out)
    assert code == 2
    assert err == (
        f"lipro: error: --preset tall: {box}.json has no preset 'tall'; its presets: big, flat\n"
    )


def test_preset_file_elsewhere_and_its_errors(box, tmp_path, capsys):
    other = tmp_path / "sets.json"
    other.write_text('{"fileFormatVersion": "1", "parameterSets": {"wide": {"size": "40"}}}')
    out = tmp_path / "wide.stl"
    assert run(capsys, "export", box, "--preset-file", other, "--preset", "wide", "-o", out)[0] == 0
    assert load_stl(out).volume == pytest.approx(40 * 40 * 10)
    assert run(capsys, "export", box, "--preset-file", other, "-o", out)[2] == (
        "lipro: error: --preset-file needs --preset NAME, the parameter set to use\n"
    )
    assert run(capsys, "export", box, "--preset", "wide", "-o", out)[2] == (
        f"lipro: error: --preset wide: {box}.json does not exist; save presets there or give "
        f"--preset-file FILE\n"
    )
    other.write_text('{"parameterSets": [1, 2]}')
    with pytest.raises(ParamError, match=r"sets\.json: expected \{\"fileFormatVersion\""):
        presets.values(box, "wide", other)


def test_a_preset_value_is_checked_like_a_define(box, capsys):
    presets.preset_file(box).write_text('{"parameterSets": {"huge": {"size": "500"}}}')
    assert describe_params(box)[0].value == 20.0
    with pytest.raises(ParamError, match="-D size=500: 500.0 is out of range"):
        load(box, presets.values(box, "huge"))
