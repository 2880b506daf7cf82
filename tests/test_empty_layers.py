"""No silently lost layers: damaged meshes through the `lipro` command, and LayerWatch.

The meshes are made here and damaged by code (reversed faces, deleted faces, a fin),
as in issue 15; the G-code is read back for the layers that extrude and the filament.
"""

from __future__ import annotations

import re
import subprocess
import sys
import warnings

import numpy as np
import pytest
from meshes import reversed_faces, sphere_patch, uv_sphere, without

from lipro_core import cli
from lipro_core.checks import EmptyLayerWarning, LayerWatch, is_empty
from lipro_core.errors import ModelError
from lipro_core.geometry.mesh import Mesh
from lipro_core.section import ExPolygon, Section
from lipro_core.testing import box_mesh
from lipro_core.toolpath import LayerPlan, Path

SPHERE = uv_sphere(10.0)  # 1224 faces, 20 mm: 100 layers of 0.2 mm
SIDE = sphere_patch()  # 40 faces around the equator
BOTTOM = list(range(1224 - 18, 1224))  # half of the south pole's fan


def with_fin(mesh: Mesh) -> Mesh:
    """A one-triangle, zero-volume fin standing 15 mm on the 20 mm cube's top."""
    v = np.vstack([mesh.vertices, [[0.0, 10, 20], [20, 10, 20], [10, 10, 35]]])
    n = len(mesh.vertices)
    return Mesh(v, np.vstack([mesh.faces, [[n, n + 1, n + 2]]]))


def extruded(gcode: str) -> list[float]:
    """Filament (mm) extruded in each layer of a G-code file (M83: relative E) by moves in
    X/Y (retractions and their undoing left out), by the index of its ``;LAYER:`` marker;
    an empty layer has no marker: 0."""
    per: dict[int, float] = {}
    k = None
    for line in gcode.splitlines():
        if line.startswith(";LAYER:"):
            k = int(line[len(";LAYER:") :])
            per[k] = 0.0
        elif k is not None and line.startswith("G1 X") and "E" in line:
            per[k] += float(re.search(r"E(-?[\d.]+)", line).group(1))
    return [per.get(i, 0.0) for i in range(max(per) + 1)] if per else []


def p3d(tmp_path, name: str, mesh: Mesh) -> str:
    """A P3D script that uses ``mesh`` as it is (hand-built meshes are not repaired)."""
    np.savez(tmp_path / f"{name}.npz", v=mesh.vertices, f=mesh.faces)
    path = tmp_path / f"{name}.p3d"
    path.write_text(
        f"from lipro_core import *\nd = np.load('{name}.npz')\nPL = [Mesh(d['v'], d['f'])]\n"
        "OL = [1]\n"
    )
    return str(path)


def run(capsys, model, out, *extra):
    rc = cli.main(
        ["run", "--tech", "fff", str(model), "-o", str(out), "--set", "workers=1", *extra]
    )
    return rc, *capsys.readouterr()


def warning_lines(err: str) -> list[str]:
    return [line for line in err.splitlines() if line.startswith("lipro: ")]


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    """Per-layer filament of the clean sphere, from an STL."""
    d = tmp_path_factory.mktemp("clean")
    SPHERE.save_stl(d / "clean.stl")
    assert (
        cli.main(["run", "--tech", "fff", str(d / "clean.stl"), "-o", str(d / "c.gcode"), "-q"])
        == 0
    )
    per = extruded((d / "c.gcode").read_text())
    assert len(per) == 100 and min(per) > 0
    return per


DAMAGED = {  # name: (damaged sphere, the repair line, filament within this of the clean one)
    "1 reversed": (reversed_faces(SPHERE, 1), "1 face flipped", 1e-6),
    "5 % reversed": (reversed_faces(SPHERE, 61), "61 faces flipped", 1e-6),
    "30 % reversed": (reversed_faces(SPHERE, 367), "367 faces flipped", 1e-6),
    "side hole": (without(SPHERE, SIDE), "1 hole closed (18 edges)", 0.03),
    "bottom hole": (without(SPHERE, BOTTOM), "1 hole closed (20 edges)", 0.03),
}


@pytest.mark.parametrize("name", list(DAMAGED))
def test_a_damaged_sphere_is_repaired_and_prints_every_layer(tmp_path, capsys, clean, name):
    mesh, repaired, rel = DAMAGED[name]
    stl = tmp_path / "sphere.stl"
    mesh.save_stl(stl)
    rc, _, err = run(capsys, stl, tmp_path / "s.gcode")
    assert rc == 0
    assert warning_lines(err) == [f"lipro: warning: {stl}: repaired: {repaired}"]
    per = extruded((tmp_path / "s.gcode").read_text())
    assert len(per) == 100 and min(per) > 0  # layer 0 too
    assert sum(per) == pytest.approx(sum(clean), rel=max(rel, 0.01))
    if rel < 0.01:  # flipped back: the clean mesh again, layer by layer
        assert per == pytest.approx(clean, rel=rel)


def test_a_fin_adds_no_layers(tmp_path, capsys):
    stl = tmp_path / "fin.stl"
    with_fin(box_mesh((20, 20, 20))).save_stl(stl)
    rc, out, err = run(capsys, stl, tmp_path / "f.gcode")
    assert rc == 0 and "layers: 100\n" in out
    assert warning_lines(err) == [
        f"lipro: warning: {stl}: repaired: 1 zero-volume piece removed (2 faces)"
    ]
    assert len(extruded((tmp_path / "f.gcode").read_text())) == 100


def test_an_unrepaired_gap_is_one_warning_with_its_z_range_or_an_error(tmp_path, capsys):
    script = p3d(tmp_path, "side", without(SPHERE, SIDE))  # a P3D mesh is used as it is
    rc, _, err = run(capsys, script, tmp_path / "s.gcode")
    assert rc == 0
    gap = (
        f"{script}: 42 layers with nothing to print at z 5–13.4 mm (layers 25–66); what lies "
        "above is printed in mid-air (the mesh is open or inside out there, or its section "
        "too small to print)"
    )
    assert warning_lines(err) == [
        "lipro: warning: component 0 is not a closed mesh: open chains of its cut were dropped "
        "(its layers lose area where the mesh is open)",
        f"lipro: warning: {gap}",
        # the sphere above the gap starts in mid-air (lipro_core.overhangs)
        f"lipro: warning: {script}: 1 island starts in mid-air, with nothing under it: layer 67 "
        "z 13.50 at x 110.00 y 110.00 (273.82 mm²); add supports or turn the part",
    ]
    text = (tmp_path / "s.gcode").read_text()
    per = extruded(text)
    assert [k for k, e in enumerate(per) if e <= 0] == list(range(25, 67))
    assert ";LAYER:25\n" not in text and ";LAYER:24\n" in text and ";LAYER:67\n" in text
    rc, _, err = run(capsys, script, tmp_path / "e.gcode", "--set", "on_empty_layers=error")
    assert rc == 2 and not (tmp_path / "e.gcode").exists()
    assert warning_lines(err)[-1] == (
        f"lipro: error: {gap} (on_empty_layers = error) (stopped after 67 of 100 layers)"
    )


def test_an_unrepaired_fin_warns_about_the_empty_layers_at_the_top(tmp_path, capsys):
    script = p3d(tmp_path, "fin", with_fin(box_mesh((20, 20, 20))))
    rc, out, err = run(capsys, script, tmp_path / "f.gcode", "-q")
    assert rc == 0 and out == "" and err == ""  # -q: no warning either
    rc, out, err = run(capsys, script, tmp_path / "f.gcode")
    assert "layers: 175\n" in out
    assert warning_lines(err)[-1] == (
        f"lipro: warning: {script}: the top 75 layers at z 20–35 mm (layers 100–174) have "
        "nothing to print and are not made (the mesh is open or inside out there, or its "
        "section too small to print)"
    )
    rc, out, err = run(capsys, script, tmp_path / "f.gcode", "--set", "on_empty_layers=error")
    assert rc == 0  # nothing is printed in mid-air above them: a warning only


def test_the_real_command_refuses_an_empty_first_layer_and_sends_nothing(tmp_path):
    script = p3d(tmp_path, "bottom", without(SPHERE, BOTTOM))
    out = tmp_path / "b.gcode"
    proc = subprocess.run(
        [sys.executable, "-m", "lipro_core.cli", "run", "--tech", "fff", script, "-o", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2 and proc.stdout == "" and not out.exists()
    assert proc.stderr.splitlines()[-1] == (
        f"lipro: error: {script}: the first layer (z 0–0.2 mm) has nothing to print, so the "
        "part would be started in mid-air; nothing was sent (is the mesh open or inside out "
        "at its bottom?)"
    )
    assert all(line.startswith("lipro: ") for line in proc.stderr.splitlines())


def test_the_real_command_prints_the_repair_once_without_a_source_line(tmp_path):
    script = tmp_path / "uses_stl.p3d"  # a P3D script that loads a damaged STL
    reversed_faces(SPHERE, 61).save_stl(tmp_path / "sphere.stl")
    script.write_text("from lipro_core import *\nPL = [load_stl('sphere.stl')]\nOL = [1]\n")
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "lipro_core.cli",
            "run",
            "--tech",
            "sim",
            str(script),
            "-o",
            str(tmp_path / "r.json"),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == "lipro: warning: sphere.stl: repaired: 61 faces flipped\n"


# ---- LayerWatch on its own ----------------------------------------------------------


def plan(k: int, material: float, section: Section | None = None) -> LayerPlan:
    info = {} if section is None else {"section": section}
    return LayerPlan(index=k, z=0.2 * (k + 1), height=0.2, material=material, info=info)


def watch_all(watch: LayerWatch, materials) -> None:
    for k, m in enumerate(materials):
        watch.add(plan(k, m))
    watch.finish()


def test_layer_watch_lists_every_gap_in_one_warning():
    watch = LayerWatch("part.stl")
    with pytest.warns(EmptyLayerWarning) as rec:
        watch_all(watch, [1, 0, 1, 1, 0, 0, 0, 1, 0])
    assert [str(w.message) for w in rec] == [
        "part.stl: 4 layers with nothing to print at z 0.2–0.4 mm (layer 1), z 0.8–1.4 mm "
        "(layers 4–6); what lies above is printed in mid-air; the top 1 layer at z 1.6–1.8 mm "
        "(layer 8) has nothing to print and is not made (the mesh is open or inside out "
        "there, or its section too small to print)"
    ]


def test_layer_watch_is_silent_for_a_whole_part():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        watch_all(LayerWatch("part.stl"), [1, 2, 3])


def test_layer_watch_refuses_an_empty_first_layer_unless_its_section_is_too_thin():
    with pytest.raises(ModelError, match=r"^p: the first layer \(z 0–0.2 mm\) has nothing"):
        LayerWatch("p").add(plan(0, 0.0))
    sliver = Section(0.1, 0, (ExPolygon(np.array([[0, 0], [5, 0], [5, 0.1], [0, 0.1]])),))
    empty = Section(0.1, 0, ())
    with pytest.raises(ModelError, match="the first layer"):
        LayerWatch("p").add(plan(0, 0.0, empty))
    watch = LayerWatch("p", "error")
    watch.add(plan(0, 0.0, sliver))  # a thin first layer is a gap: warn or error
    with pytest.raises(
        ModelError, match=r"at z 0–0.2 mm \(layer 0\).*\(on_empty_layers = error\)$"
    ):
        watch.add(plan(1, 1.0))


def test_layer_watch_only_warns_for_empty_layers_at_the_top_even_with_error():
    watch = LayerWatch("p", "error")
    for k, m in enumerate([1, 1, 0, 0]):
        watch.add(plan(k, m))
    with pytest.warns(EmptyLayerWarning, match=r"^p: the top 2 layers at z 0.4–0.8 mm"):
        watch.finish()


def test_a_bad_policy_is_refused_by_the_settings(capsys, tmp_path):
    box_mesh((10, 10, 4)).save_stl(tmp_path / "c.stl")
    rc, _, err = run(
        capsys, tmp_path / "c.stl", tmp_path / "c.gcode", "--set", "on_empty_layers=maybe"
    )
    assert rc == 2 and "on_empty_layers" in err and "warn, error" in err


def test_a_layer_is_empty_when_it_makes_nothing_of_the_part():
    ring = np.array([[0.0, 0], [1, 0], [1, 1]])
    skirt, wall = Path("skirt", ring, closed=True), Path("external_perimeter", ring, closed=True)
    travel = Path("travel", ring[:2])
    lp = LayerPlan
    assert is_empty(lp(0, 0.2, 0.2, paths=(skirt, travel), material=3.0))  # a skirt alone
    assert not is_empty(lp(0, 0.2, 0.2, paths=(wall,)))  # a path plugin reports no material
    dark, lit = np.zeros((4, 4), np.uint8), np.zeros((4, 4), np.uint8)
    lit[1, 2] = 255
    assert is_empty(lp(0, 0.2, 0.2, image=dark)) and not is_empty(lp(0, 0.2, 0.2, image=lit))
    lit[1, 2], signed = 1, np.zeros((4, 4), np.int16)  # the faintest grey; an image not uint8
    signed[3, 0] = -1
    assert not is_empty(lp(0, 0.2, 0.2, image=lit)) and not is_empty(lp(0, 0.2, 0.2, image=signed))
    assert is_empty(lp(0, 0.2, 0.2)) and not is_empty(lp(0, 0.2, 0.2, material=0.1))
