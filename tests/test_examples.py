"""The example P3D scripts (examples/*.p3d): they load, are closed, have their documented
sizes, slice to non-empty layers, and run through `lipro run` with FFF and DLP.

Every example runs to the end with both technologies (issue 8), at their default profiles'
layer heights; the runs over ~3 s are marked slow (they still run in CI).
"""

from __future__ import annotations

import math
import re
import zipfile
from pathlib import Path

import numpy as np
import pytest

from lipro_core import cli
from lipro_core.geometry import load as load_profile
from lipro_core.model import load
from lipro_core.slicing import Slicer

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"

#: The paper's parts (Table 2, mm), checked within 15 %.
PAPER = {"impeller": (76, 76, 40), "worm_gear": (87, 87, 23.5)}
TEAPOT = (105, 76, 60)  # body x, y; body rim height + lid above the rim
#: The classics, as their headers and docs/examples.md give them (mm).
CLASSICS = {
    "cube": (20, 20, 20),
    "bishop": (28, 28, 60),
    "donuts": (53, 38, 38),
    "multi_profile": (91.05, 45.78, 12),
    "teapot_lid": (57, 57, 21),
    "lattice_hub": (30, 30, 14),
    "clamp_block": (40, 20, 15),
}
NAMES = sorted(p.stem for p in EXAMPLES.glob("*.p3d"))


def size(model) -> np.ndarray:
    return model.bounds[1] - model.bounds[0]


@pytest.fixture(scope="module")
def models():
    return {name: load(EXAMPLES / f"{name}.p3d") for name in NAMES}


def test_every_example_is_listed():
    assert set(NAMES) == set(PAPER) | set(CLASSICS) | {"teapot"}


@pytest.mark.parametrize("name", NAMES)
def test_loads_with_a_union_first(name):
    # how long it takes is bench/bench_model_load.py's (aim: under a second), not a test's
    model = load(EXAMPLES / f"{name}.p3d")
    assert len(model.components) >= 1 and model.components[0].op == 1


@pytest.mark.parametrize("name", NAMES)
def test_every_component_is_closed(models, name):
    for i, c in enumerate(models[name].components):
        assert c.mesh.is_closed, f"{name}: component {i} is open"
        assert c.mesh.volume > 0


def link_cycles(mesh) -> np.ndarray:
    """How many cycles the link of each vertex has (1 everywhere: a 2-manifold vertex).

    Around vertex v each face (v, a, b) contributes the link edge a -> b; in a closed,
    consistently wound mesh these edges form cycles, one per fan of faces at v."""
    f = mesh.faces
    corner = np.concatenate([f, f[:, [1, 2, 0]], f[:, [2, 0, 1]]])  # (v, a, b) per corner
    nxt = {(v, a): b for v, a, b in corner.tolist()}
    cycles = np.zeros(len(mesh.vertices), dtype=int)
    seen = set()
    for v, a in nxt:
        if (v, a) in seen:
            continue
        cycles[v] += 1
        while (v, a) not in seen:
            seen.add((v, a))
            a = nxt[(v, a)]
    return cycles


@pytest.mark.parametrize("name", NAMES)
def test_every_component_welded_by_position_is_a_closed_2_manifold(models, name):
    """No ring of coincident vertices (revolve's poles), no zero-area face, every edge in
    two faces wound opposite ways, and every vertex one fan of faces."""
    for i, c in enumerate(models[name].components):
        welded = c.mesh.merged(9)
        assert len(welded.vertices) == len(c.mesh.vertices), f"{name} {i}: coincident vertices"
        assert len(welded.faces) == len(c.mesh.faces), f"{name} {i}: collapsed faces"
        t = welded.triangles
        area2 = np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)
        assert area2.min() > 1e-12, f"{name} {i}: a zero-area face"
        assert welded.is_closed, f"{name} {i}: open"
        assert (link_cycles(welded) == 1).all(), f"{name} {i}: a pinched vertex"


@pytest.mark.parametrize("name", sorted(PAPER))
def test_paper_parts_match_table_2(models, name):
    assert size(models[name]) == pytest.approx(PAPER[name], rel=0.15)


@pytest.mark.parametrize("name", sorted(CLASSICS))
def test_classics_have_their_documented_size(models, name):
    assert size(models[name]) == pytest.approx(CLASSICS[name], abs=0.01)


def test_impeller_and_gear_are_exactly_their_nominal_size(models):
    assert size(models["impeller"]) == pytest.approx((76, 76, 40), abs=1e-6)
    assert size(models["worm_gear"]) == pytest.approx((87, 87, 23.5), abs=1e-6)
    assert models["impeller"].bounds[0, 2] == pytest.approx(0, abs=1e-9)


def test_teapot_with_its_lid_matches_table_2(models):
    body, lid = models["teapot"], models["teapot_lid"]
    rim = body.params["height"].value
    assembled = (*size(body)[:2], rim + lid.bounds[1, 2])  # the lid's z = 0 sits on the rim
    assert assembled == pytest.approx(TEAPOT, rel=0.15)
    assert assembled[2] == pytest.approx(60, abs=1e-9)
    assert body.bounds[1, 2] < 60  # the spout's tip is the body's highest point


def radii(mesh, keep) -> np.ndarray:
    v = mesh.vertices[keep(mesh.vertices[:, 2])]
    return np.hypot(v[:, 0], v[:, 1])


@pytest.mark.parametrize("opening", [52.0, 44.0])
def test_lid_fits_the_opening(opening):
    body = load(EXAMPLES / "teapot.p3d", {"opening": opening})
    lid = load(EXAMPLES / "teapot_lid.p3d", {"opening": opening})
    rim = body.params["height"].value
    hollow = body.components[3]
    assert hollow.op == -1
    assert radii(hollow.mesh, lambda z: z > rim).max() == pytest.approx(opening / 2, abs=1e-9)
    flange = radii(lid.components[0].mesh, lambda z: z < -0.5).max()
    assert flange == pytest.approx(opening / 2 - lid.params["clearance"].value, abs=1e-9)
    brim = radii(lid.components[0].mesh, lambda z: np.abs(z) < 1e-9).max()
    outer_rim = radii(body.components[0].mesh, lambda z: np.abs(z - rim) < 1e-9).max()
    assert brim == pytest.approx(outer_rim, abs=1e-9) == pytest.approx(28.5)


@pytest.mark.parametrize("blades", [12, 6])
def test_impeller_blade_count(blades):
    model = load(EXAMPLES / "impeller.p3d", [f"blades={blades}"])
    assert model.ops == [1] * (blades + 1) + [-1]
    tips = np.array([m.vertices[:, :2].mean(axis=0) for m in model.meshes[1:-1]])
    angles = np.sort(np.degrees(np.arctan2(tips[:, 1], tips[:, 0])) % 360)
    assert np.diff(angles) == pytest.approx(np.full(blades - 1, 360 / blades))


def test_impeller_mask_changes_the_size():
    model = load(EXAMPLES / "impeller.p3d", {"diameter": 60, "height": 30})
    assert size(model) == pytest.approx((60, 60, 30), abs=1e-6)


def test_bishop_profile_comes_from_its_file(models):
    rz = load_profile(EXAMPLES / "bishop_profile.csv")
    assert rz.shape == (31, 2) and rz.max(axis=0) == pytest.approx((14, 60.4))
    tall = load(EXAMPLES / "bishop.p3d", {"height": 90, "slit": False})
    assert size(tall) == pytest.approx((28, 28, 90), abs=0.01)
    assert len(tall.components) == 1 and len(models["bishop"].components) == 2


@pytest.mark.parametrize("name", NAMES)
def test_every_layer_has_a_section(models, name):
    model = models[name]
    model = model.translated(0, 0, -model.bounds[0, 2])
    slicer = Slicer(model, 0.1)
    assert len(slicer) == round(size(model)[2] / 0.1)
    empty = [s.index for s in slicer if s.is_empty or s.area <= 0]
    assert empty == []


TUTORIAL = Path(__file__).resolve().parent.parent / "docs" / "tutorial.md"
#: Bounding-box sizes of the tutorial's scripts, in order (step 4 has two) (mm).
STEPS = [
    (20, 20, 10 * 2**0.5),
    (20, 20, 30),
    (23.28, 23.28, 30),
    (32, 32, 34),
    (32, 32, 34),
    (32, 32, 34),
    (38.05, 38.05, 20),
    (38.05, 38.05, 20),
]


def test_tutorial_snippets_run(tmp_path):
    blocks = re.findall(r"```python\n(.*?)```", TUTORIAL.read_text(), re.S)
    assert len(blocks) == len(STEPS)
    for i, (code, expected) in enumerate(zip(blocks, STEPS, strict=True)):
        path = tmp_path / f"step{i + 1}.p3d"
        path.write_text(code)
        model = load(path)
        assert all(c.mesh.is_closed for c in model.components), f"step {i + 1}"
        assert size(model) == pytest.approx(expected, abs=0.01), f"step {i + 1}"


def run(args: list[str]) -> int:
    return cli.main(["run", "-q", *args])


def gcode_layers(path: Path) -> int:
    """The ``;LAYER:`` markers of a file (checked to be increasing layer indices)."""
    marks = [int(ln[7:]) for ln in path.read_text().splitlines() if ln.startswith(";LAYER:")]
    assert marks == sorted(set(marks))
    return len(marks)


def sl1_layers(path: Path) -> int:
    with zipfile.ZipFile(path) as z:
        return sum(1 for n in z.namelist() if n.endswith(".png") and n[-9:-4].isdigit())


#: DLP with 0.1 mm pixels (192 x 108 mm) so the paper's parts fit the projector's field:
#: generic-dlp's 1920 x 1080 px at 0.05 mm are 96 x 54 mm (docs/examples.md).
DLP = ["--tech", "dlp", "--set", "pixel_size=0.1"]
#: Layer heights of the default profiles (generic-marlin, generic-dlp), mm.
LAYER_HEIGHT = {"fff": 0.2, "dlp": 0.05}
#: Examples whose full runs take over ~3 s on the 2-core development machine.
SLOW = {"impeller", "lattice_hub", "teapot", "worm_gear", "clamp_block"}
FULL = [pytest.param(n, marks=pytest.mark.slow) if n in SLOW else n for n in NAMES]


def expected_layers(model, layer_height: float) -> int:
    """Model height / layer height, counting the layers whose mid-height (the cut) lies
    inside the part: a last part-layer thinner than half a layer is not printed."""
    return math.ceil(size(model)[2] / layer_height - 0.5 - 1e-9)


@pytest.mark.parametrize("name", FULL)
def test_fff_runs_to_the_end(models, tmp_path, name):
    out = tmp_path / f"{name}.gcode"
    assert run([str(EXAMPLES / f"{name}.p3d"), "--tech", "fff", "-o", str(out)]) == 0
    # every layer prints (no marker would be written for an empty one): multi_profile's
    # layer 0 (two slivers 0.2 and 0.36 mm wide) and teapot's last (a 0.3 x 2.4 mm lens) too
    assert gcode_layers(out) == expected_layers(models[name], LAYER_HEIGHT["fff"])


@pytest.mark.parametrize("name", FULL)
def test_dlp_runs_to_the_end(models, tmp_path, name):
    out = tmp_path / f"{name}.sl1"
    assert run([str(EXAMPLES / f"{name}.p3d"), *DLP, "-o", str(out)]) == 0
    assert sl1_layers(out) == expected_layers(models[name], LAYER_HEIGHT["dlp"])


def test_expected_layers_follow_the_mid_height_rule(models):
    assert expected_layers(models["cube"], 0.2) == 100  # 20 mm
    assert expected_layers(models["worm_gear"], 0.2) == 117  # 117.5: the half layer is cut
    assert expected_layers(models["worm_gear"], 0.05) == 470
