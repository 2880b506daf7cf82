"""Setting.check / parse / Schema.resolve: types, ranges, and one clear sentence per error."""

import pytest

from lipro_core.errors import SettingsError
from lipro_core.settings import Schema, Setting

SCHEMA = Schema(
    [
        Setting("layer_height", "float", 0.2, "mm", "layer thickness", minimum=0.01, maximum=1.0),
        Setting("perimeters", "int", 2, "", "shells", minimum=0, maximum=20),
        Setting("center", "bool", True),
        Setting("bed_size", "list", [220.0, 220.0], "mm", minimum=1, maximum=2000),
    ]
)


def test_defaults_then_layers_then_overrides():
    s = SCHEMA.resolve(
        ("profile p.toml", {"perimeters": 3}),
        overrides=["layer_height=0.1", "center=no", "bed_size=100,120"],
    )
    assert (s.layer_height, s.perimeters, s.center, s.bed_size) == (0.1, 3, False, [100, 120])


@pytest.mark.parametrize(
    ("item", "message"),
    [
        (
            "layer_height=2",
            "setting 'layer_height' (from --set): 2.0 mm is out of range; valid: 0.01 to 1.0 mm",
        ),
        ("perimeters=two", "setting 'perimeters': 'two' is not a valid int; expected 0 to 20"),
        (
            "bed_size=nan,220",
            "setting 'bed_size' (from --set): [nan, 220.0] has nan; every item "
            "must be a finite number",
        ),
        ("layer_height=inf", "setting 'layer_height' (from --set): inf is not a finite number"),
        (
            "perimiters=3",
            "unknown setting 'perimiters' in --set; did you mean 'perimeters'? "
            "(see `lipro settings`)",
        ),
        ("layer_height", "--set 'layer_height': expected key=value, for example layer_height=0.2"),
    ],
)
def test_bad_overrides_name_key_and_valid_range(item, message):
    with pytest.raises(SettingsError) as err:
        SCHEMA.resolve(overrides=[item])
    assert str(err.value) == message


def test_profile_value_of_wrong_type_names_its_origin():
    with pytest.raises(
        SettingsError,
        match=r"^setting 'center' \(from profile p.toml\): 'maybe' "
        r"is a str, expected bool \(yes/no, on/off, true/false or 1/0\)$",
    ):
        SCHEMA.resolve(("profile p.toml", {"center": "maybe"}))
