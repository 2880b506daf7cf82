"""``lipro settings --tech fff`` shows the values ``lipro run`` would use (the default
profile's, or ``--profile``'s) next to the schema default (issue 18 item 7)."""

from __future__ import annotations

import json

import pytest

from lipro_core import cli


def shown(capsys, *argv):
    """The first line and the layer_height row (name type unit default value) of the table."""
    assert cli.main(["settings", "--tech", "fff", *argv]) == 0
    out = capsys.readouterr().out.splitlines()
    head = next(i for i, line in enumerate(out) if line.startswith("name "))
    assert out[head].split()[:5] == ["name", "type", "unit", "default", "value"]
    row = next(line for line in out if line.startswith("layer_height "))
    return out[0], row.split()[:5]


def test_the_default_profile_values_are_shown_next_to_the_defaults(capsys):
    note, row = shown(capsys)
    assert note == "value column: profile generic-marlin (the default, as `lipro run` uses it)"
    assert row == ["layer_height", "float", "mm", "0.1", "0.2"]
    assert cli.main(["settings", "--tech", "fff", "--json"]) == 0
    data = {d["name"]: d for d in json.loads(capsys.readouterr().out)}
    assert (data["perimeters"]["default"], data["perimeters"]["value"]) == (5, 3)


@pytest.mark.parametrize(("extra", "value"), [((), "0.1"), (("--set", "layer_height=0.3"), "0.3")])
def test_another_profile_and_overrides(capsys, extra, value):
    note, row = shown(capsys, "--profile", "ultimaker2go", *extra)
    assert note.startswith("value column: profile ultimaker2go (given with --profile")
    assert row == ["layer_height", "float", "mm", "0.1", value]
