"""``scale``, ``rotate`` and ``mirror``: applied before centring, for STL and P3D input,
shown in the summary (issue 18 item 11)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from lipro_core import cli
from lipro_core.errors import SettingsError
from lipro_core.model import Component, Model
from lipro_core.placement import describe, orient
from lipro_core.testing import box_mesh

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def summary(capsys, model, tmp_path, *sets):
    argv = ["run", "--tech", "fff", str(model), "-o", str(tmp_path / "out.gcode")]
    rc = cli.main(argv + [a for s in sets for a in ("--set", s)])
    out, err = capsys.readouterr()
    assert (rc, err) == (0, ""), err
    return dict(line.split(": ", 1) for line in out.splitlines() if ": " in line)


@pytest.mark.parametrize(
    ("sets", "layers", "placement"),
    [
        ((), "20", None),  # 4 mm at 0.2 mm
        (("scale=2",), "40", "scale 2"),
        (("scale=1,1,0.5",), "10", "scale 1,1,0.5"),
        (("rotate=90",), "20", "rotate z 90°"),  # about z: still 4 mm high
        (("rotate=90,0,0",), "50", "rotate x 90°"),  # laid down: 10 mm high
        (("rotate=0,90,0", "scale=2"), "100", "scale 2, rotate y 90°"),  # 20 x 20 x 8 -> 20 high
        (("mirror=x",), "20", "mirror x"),
    ],
)
def test_placement_settings_through_lipro_run(capsys, cube, tmp_path, sets, layers, placement):
    got = summary(capsys, cube, tmp_path, *sets)
    assert got["layers"] == layers
    assert got.get("placement") == placement


def test_a_p3d_part_is_scaled_too(capsys, tmp_path):
    got = summary(capsys, EXAMPLES / "cube.p3d", tmp_path, "scale=0.5")  # 20 mm -> 10 mm
    assert (got["layers"], got["placement"]) == ("50", "scale 0.5")


def test_too_big_names_scale_and_scale_makes_it_fit(capsys, tmp_path):
    big = tmp_path / "big.stl"
    box_mesh((300, 10, 4)).save_stl(big)
    rc = cli.main(["run", "--tech", "fff", str(big), "-o", str(tmp_path / "b.gcode")])
    err = capsys.readouterr().err
    assert rc == 2 and "scale the part down (--set scale=0.5)" in err
    assert summary(capsys, big, tmp_path, "scale=0.5")["layers"] == "10"  # 2 mm high


def test_mirror_flips_the_part_and_keeps_it_outward():
    mesh = box_mesh((10, 4, 2))
    model = Model((Component(mesh),), source="box")
    mirrored = orient(model, {"mirror": "x"}).components[0].mesh
    v, f = np.asarray(mirrored.vertices), np.asarray(mirrored.faces)
    assert np.array_equal(v, np.asarray(mesh.vertices) * [-1, 1, 1])
    tri = v[f]
    volume = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6
    assert volume == pytest.approx(80.0)  # positive: the normals still point out


def test_wrong_counts_are_refused():
    with pytest.raises(SettingsError, match=r"^setting 'scale': expected one value or three"):
        orient(Model((Component(box_mesh((1, 1, 1))),)), {"scale": [1.0, 2.0]})
    assert describe({"scale": [1.0], "rotate": [0.0], "mirror": "none"}) == ""


def test_dlp_rotate_turns_the_part_and_image_rotate_the_image(capsys, tmp_path):
    """``rotate`` is the core's on dlp too (it was the image's turn, now ``image_rotate``):
    a 20 x 10 mm plate turned 90° about z lights 10 columns by 20 rows of 1 mm pixels;
    image_rotate = 90 then turns the 30 x 20 px image itself (and the part with it)."""
    import zipfile

    from PIL import Image

    script = tmp_path / "plate.p3d"
    script.write_text(
        "from lipro_core import *\n"
        "PL = [sweep(rectangle(20, 10), rectangle(20, 10), [[0, 0, 0], [0, 0, 1]])]\nOL = [1]\n"
    )
    sets = ["resolution_x=30", "resolution_y=20", "pixel_size=1", "antialias=1",
            "layer_height=0.5", "first_layer_height=0.5", "workers=1"]  # fmt: skip

    def lit(name, *more):
        out = tmp_path / f"{name}.sl1"
        argv = ["run", "--tech", "dlp", str(script), "-o", str(out)]
        assert cli.main(argv + [a for x in (*sets, *more) for a in ("--set", x)]) == 0
        with zipfile.ZipFile(out) as z:
            image = np.asarray(Image.open(z.open(f"{name}00000.png")))
        rows, cols = np.nonzero(image)
        return image.shape, int(np.ptp(rows)) + 1, int(np.ptp(cols)) + 1, capsys.readouterr().out

    assert lit("plain")[:3] == ((20, 30), 10, 20)
    shape, high, wide, out = lit("turned", "rotate=90")
    assert (shape, high, wide) == ((20, 30), 20, 10)
    assert "placement: rotate z 90°\n" in out
    assert lit("image", "image_rotate=90")[:3] == ((30, 20), 20, 10)


def test_a_dlp_profile_that_sets_rotate_is_refused_with_the_new_name(capsys, cube, tmp_path):
    old = tmp_path / "old.toml"
    old.write_text('technology = "dlp"\n[settings]\nrotate = 90\n')
    out = tmp_path / "c.sl1"
    argv = ["run", "--tech", "dlp", str(cube), "-o", str(out), "--profile", str(old)]
    assert cli.main(argv) == 2
    assert capsys.readouterr().err == (
        f"lipro: error: profile {old}: setting 'rotate' of a dlp profile is now 'image_rotate' "
        "(turn the image counter-clockwise, after mirroring (rotate turns the part)); rename it "
        "there ('rotate': turn the part before placing it: degrees about z, or x,y,z (x first: "
        "lay it down))\n"
    )
    assert not out.exists()


def test_a_technology_may_not_redefine_a_core_setting():
    from lipro_core import profiles
    from lipro_core.settings import Schema, Setting
    from lipro_core.technology import Technology

    class Turner(Technology):
        name = "turner"
        settings = Schema([Setting("rotate", "int", 0, "deg", "turn the image")])

    with pytest.raises(SettingsError, match=(
        r"^technology 'turner' defines a setting 'rotate' of its own; that name is the core's "
        r"\(turn the part before placing it: .*\), for every technology: give the plugin's "
        r"another name$")):  # fmt: skip
        profiles.resolve(Turner())


def test_a_dlp_job_going_on_keeps_its_image_rotate(cube):
    from lipro_core import profiles
    from lipro_core.model import load
    from lipro_core.plugins import technology

    tech = technology("dlp")
    job = tech.start(load(str(cube)), profiles.resolve(tech, "prusa-sl1"))
    with pytest.raises(SettingsError, match=(
        r"^setting 'image_rotate' cannot change while a job goes on \(90 -> 0\): the layers "
        r"already made fix it; start a new job instead$")):  # fmt: skip
        job.with_settings({"image_rotate": 0})
    assert job.with_settings({"exposure_time": 8.0}).settings["image_rotate"] == 90
