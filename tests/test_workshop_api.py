"""The web workshop's routes (lipro_web.workshop) on the real server app (lipro_web.app):
the page and its assets, and the data the page shows, checked against the core's own figures."""

from __future__ import annotations

import io
import json
import re
import shutil
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest
from lipro_web import meshpack, workshop
from lipro_web.app import create_app
from lipro_web.config import load_printers
from lipro_web.server import Server
from starlette.testclient import TestClient

from lipro_core import plugins, profiles, solid
from lipro_core.model import load
from lipro_core.slicing import Slicer

REPO = Path(__file__).resolve().parent.parent
EXAMPLES = REPO / "examples"
KEY = "test-key-123"
HOOKS = {
    "file-list", "editor", "save", "script-error", "preset-save", "preview-3d", "layer-slider",
    "layer-view", "printer-select", "print-start", "print-pause", "print-resume",
    "print-cancel", "emergency-stop", "progress",
}  # fmt: skip


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    base = tmp_path_factory.mktemp("workshop")
    root = base / "root"
    root.mkdir()
    for name in ("impeller.p3d", "cube.p3d"):
        shutil.copy(EXAMPLES / name, root / name)
    (root / "bad.p3d").write_text("from lipro_core import *\nsize = 3\nPL = [oops]\nOL = [1]\n")
    (root / "notes.txt").write_text("hello")
    (base / "data").mkdir()
    return Server(root, base / "data", load_printers(None), KEY)


@pytest.fixture(scope="module")
def client(server):
    with TestClient(create_app(server), headers={"X-Api-Key": KEY}) as c:
        yield c


def pack(response):
    assert response.status_code == 200, response.text
    assert response.headers["content-type"] == "application/octet-stream"
    return meshpack.read_mesh_pack(response.content)


# --------------------------------------------------------------------------- the page


def test_the_page_is_public_and_carries_exactly_the_issue_hooks(server):
    with TestClient(create_app(server)) as anonymous:  # no key
        page = anonymous.get("/")
        assert page.status_code == 200
        assert page.headers["content-type"].startswith("text/html")
        assert set(re.findall(r'data-testid="([^"]+)"', page.text)) == HOOKS
        assert '<script type="module" src="/static/app.js">' in page.text
        js = anonymous.get("/static/app.js")
        assert js.status_code == 200 and len(js.content) > 100_000
        assert "param-" in js.text  # the mask's param-NAME hooks are made by the script
        assert anonymous.get("/api/v1/preview/params/cube.p3d").status_code == 401


def test_no_run_time_cdn_and_the_licences_are_kept():
    static = workshop.STATIC
    for f in static.iterdir():
        text = f.read_text(errors="replace")
        assert not re.search(r"https?://(cdn|unpkg|jsdelivr|fonts\.googleapis)", text), f.name
    licences = (static / "LICENSES.txt").read_text()
    lock = json.loads((REPO / "plugins/web/frontend/package-lock.json").read_text())
    for name in ("three", "codemirror", "@codemirror/view", "@codemirror/lang-python"):
        version = lock["packages"][f"node_modules/{name}"]["version"]
        assert f"== {name} {version} (MIT) ==" in licences


def test_the_built_page_is_the_sources_copy():
    src = REPO / "plugins/web/frontend/src"
    for name in ("index.html", "app.css"):
        assert (workshop.STATIC / name).read_bytes() == (src / name).read_bytes(), name


def test_the_layer_colours_are_lipro_views():
    from lipro_sim.preview import COLOURS

    js = (REPO / "plugins/web/frontend/src/layers.js").read_text()
    block = re.search(r"export const COLOURS = \{(.*?)\};", js, re.S).group(1)
    found = {
        k: tuple(map(int, v.split(","))) for k, v in re.findall(r"(\w+): \[([\d, ]+)\]", block)
    }
    assert found == COLOURS


# --------------------------------------------------------------------------- data routes


def test_params_are_the_scripts_declarations(client):
    got = client.get("/api/v1/preview/params/impeller.p3d").json()
    assert [p["name"] for p in got] == [
        "diameter", "height", "bore", "blades", "base", "thickness", "twist",
    ]  # fmt: skip
    blades = got[3]
    assert blades["type"] == "int" and blades["default"] == 12
    assert (blades["minimum"], blades["maximum"]) == (2, 36)
    assert blades["help"] == "D: number of blades"


def test_a_script_error_is_one_line_with_the_relative_path_and_line(client):
    r = client.get("/api/v1/preview/params/bad.p3d")
    assert r.status_code == 422
    assert r.json() == {"error": "bad.p3d, line 3: NameError: name 'oops' is not defined"}
    r = client.get("/api/v1/preview/mesh/bad.p3d")
    assert r.json() == {"error": "bad.p3d, line 3: NameError: name 'oops' is not defined"}


def test_the_solid_is_placed_on_the_printers_bed(client):
    header, meshes = pack(client.get("/api/v1/preview/mesh/impeller.p3d?printer=sim-fff"))
    expected = solid.solid(load(EXAMPLES / "impeller.p3d"))
    assert header["triangles"] == len(expected.faces) == len(meshes[0][1])
    assert header["volume"] == pytest.approx(expected.volume)
    assert header["build_volume"] == [[0, 0, 0], [220, 220, 250]]  # generic-marlin
    v = meshes[0][0]
    assert v.min(axis=0) == pytest.approx([72, 72, 0], abs=1e-4)  # centred: 110 -+ 38
    assert v.max(axis=0) == pytest.approx([148, 148, 40], abs=1e-4)
    assert header["layers"] == 200
    six, _ = pack(client.get("/api/v1/preview/mesh/impeller.p3d?printer=sim-fff&D=blades=6"))
    assert six["triangles"] < header["triangles"]
    assert six["triangles"] == len(
        solid.solid(load(EXAMPLES / "impeller.p3d", {"blades": 6})).faces
    )


def test_components_come_with_their_operations(client):
    header, meshes = pack(client.get("/api/v1/preview/mesh/impeller.p3d?view=components"))
    model = load(EXAMPLES / "impeller.p3d")
    assert [m["op"] for m in header["meshes"]] == model.ops == [1] * 13 + [-1]
    assert [len(f) for _, f in meshes] == [len(m.faces) for m in model.meshes]
    assert header["volume"] is None
    lo = np.min([v.min(axis=0) for v, _ in meshes[:-1]], axis=0)  # no printer: centred on 0
    assert lo[2] == pytest.approx(0, abs=1e-5)


def test_an_fff_layer_is_the_slicers_section_with_tool_paths(client):
    got = client.get("/api/v1/preview/layer/impeller.p3d?printer=sim-fff&k=100").json()
    assert (got["index"], got["count"], got["technology"]) == (100, 200, "fff")
    assert got["z"] == pytest.approx(20.2)
    tech = plugins.technology("fff")
    settings = profiles.resolve(tech, "generic-marlin")
    from lipro_core.runner import place

    model = place(load(EXAMPLES / "impeller.p3d"), tech.build_volume(settings))
    section = Slicer(model, settings.layer_height, settings.first_layer_height).section(100)
    assert got["section"]["area"] == pytest.approx(section.area, abs=1e-3)
    assert len(got["section"]["rings"]) == len(section.rings())
    assert {"external_perimeter", "perimeter", "infill"} <= set(got["paths"])
    assert got["section"]["rings"][0][:2] == got["section"]["rings"][0][-2:]  # closed
    alone = client.get("/api/v1/preview/layer/impeller.p3d?printer=sim-fff&k=100&paths=0").json()
    assert alone["section"] == got["section"] and alone["paths"] is None
    assert alone["z"] == got["z"]


def test_a_dlp_layer_is_its_bitmap(client):
    from PIL import Image

    q = "tech=dlp&set=pixel_size=0.1&k=100"
    got = client.get(f"/api/v1/preview/layer/impeller.p3d?{q}").json()
    assert got["image"] == {"width": 1920, "height": 1080}
    r = client.get(f"/api/v1/preview/bitmap/impeller.p3d?{q}")
    assert r.headers["content-type"] == "image/png"
    img = np.asarray(Image.open(io.BytesIO(r.content)))
    assert img.shape == (1080, 1920)
    tech = plugins.technology("dlp")
    settings = profiles.resolve(tech, None, ["pixel_size=0.1"])
    from lipro_core.runner import place

    model = place(load(EXAMPLES / "impeller.p3d"), tech.build_volume(settings))
    area = Slicer(model, settings.layer_height, settings.first_layer_height).section(100).area
    assert np.count_nonzero(img > 127) * 0.01 == pytest.approx(area, rel=0.02)


def test_layer_errors_name_the_valid_range(client):
    r = client.get("/api/v1/preview/layer/cube.p3d?printer=sim-fff&k=100")
    assert r.status_code == 404
    assert r.json() == {"error": "layer 100: the model has 100 layers (0 to 99)"}
    r = client.get("/api/v1/preview/layer/cube.p3d?k=3")
    assert r.status_code == 422 and "printer" in r.json()["error"]
    r = client.get("/api/v1/preview/mesh/cube.p3d?printer=nope")
    assert r.json() == {"error": "printer 'nope' does not exist; printers: sim-fff, sim-dlp"}


def test_paths_outside_the_root_are_refused(client):
    r = client.get("/api/v1/preview/params/..%2F..%2Fetc%2Fpasswd")
    assert r.status_code == 400
    assert r.json() == {"error": "'../../etc/passwd': not a path inside the server's files"}
    assert client.get("/api/v1/preview/params/missing.p3d").json() == {
        "error": "missing.p3d: no such file"
    }


def test_export_stl_and_3mf_are_the_solid(client, tmp_path):
    from lipro_core import cli

    r = client.get("/api/v1/files/cube.p3d/export.stl?D=size=30")
    assert r.status_code == 200
    assert r.headers["content-disposition"] == 'attachment; filename="cube.stl"'
    out = tmp_path / "cube.stl"
    assert cli.main(["export", str(EXAMPLES / "cube.p3d"), "-D", "size=30", "-o", str(out)]) == 0
    assert r.content[80:] == out.read_bytes()[80:]  # after the header (numpy-stl dates it)
    r = client.get("/api/v1/files/impeller.p3d/export.3mf")
    with zipfile.ZipFile(io.BytesIO(r.content)) as z:
        root = ET.fromstring(z.read("3D/3dmodel.model"))
    assert root.get("unit") == "millimeter"
    ns = "{http://schemas.microsoft.com/3dmanufacturing/core/2015/02}"
    assert len(root.findall(f".//{ns}triangle")) == 18648
    bad = client.get("/api/v1/files/cube.p3d/export.obj")
    assert bad.status_code == 422 and "use a file name ending in .stl or .3mf" in bad.text


def test_estimate_is_the_runs_summary(client, tmp_path):
    from lipro_core import runner

    got = client.get("/api/v1/preview/estimate/cube.p3d?printer=sim-fff").json()
    ran = runner.run(
        EXAMPLES / "cube.p3d", "fff", profile="generic-marlin", output=str(tmp_path / "c.gcode")
    )
    assert got["layers"] == ran["layers"] == 100
    assert set(got) == {"layers", "estimated_time_s", "material_ml", "filament_m", "mass_g"}
    assert {k: ran[k] for k in got} == got


def test_thumbnail_is_a_small_png_and_only_for_models(client):
    from PIL import Image

    r = client.get("/api/v1/preview/thumbnail/cube.p3d")
    assert Image.open(io.BytesIO(r.content)).size == (160, 120)
    assert client.get("/api/v1/preview/thumbnail/notes.txt").status_code == 404


def test_presets_are_saved_in_openscad_customizer_format(client, server):
    r = client.put(
        "/api/v1/preview/presets/impeller.p3d",
        json={"name": "six", "values": {"blades": 6, "twist": -30.5}},
    )
    assert r.status_code == 200
    on_disk = json.loads((server.root / "impeller.p3d.json").read_text())
    assert on_disk == {
        "fileFormatVersion": "1",
        "parameterSets": {"six": {"blades": "6", "twist": "-30.5"}},
    }
    assert client.get("/api/v1/preview/presets/impeller.p3d").json() == on_disk
    r = client.delete("/api/v1/preview/presets/impeller.p3d?name=six")
    assert r.json()["parameterSets"] == {}
    assert client.delete("/api/v1/preview/presets/impeller.p3d?name=six").status_code == 404


def test_new_from_example_copies_its_data_files(client, server):
    names = [e["name"] for e in client.get("/api/v1/preview/examples").json()]
    assert names == sorted(p.name for p in EXAMPLES.glob("*.p3d"))
    r = client.post("/api/v1/preview/examples/bishop.p3d")
    assert r.status_code == 201 and r.json()["path"] == "bishop.p3d"
    assert (server.root / "bishop_profile.csv").read_bytes() == (
        EXAMPLES / "bishop_profile.csv"
    ).read_bytes()
    again = client.post("/api/v1/preview/examples/bishop.p3d")
    assert again.status_code == 409
    assert again.json() == {"error": "bishop.p3d exists already; rename or delete it first"}


def test_schema_lists_every_setting_with_the_profiles_value(client):
    got = client.get("/api/v1/preview/schema/fff?profile=generic-marlin").json()
    tech = plugins.technology("fff")
    schema = profiles.schema_for(tech)
    assert [s["name"] for s in got] == list(schema)
    by = {s["name"]: s for s in got}
    assert by["layer_height"]["value"] == profiles.resolve(tech, "generic-marlin").layer_height
    assert by["infill_density"]["unit"] == schema["infill_density"].unit
