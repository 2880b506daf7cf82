"""The API's refusals through a real uvicorn: the key on every route, unsafe paths, oversized
uploads, malformed requests and jobs that do not validate; the printer is sent nothing."""

import json
import os
import stat

import pytest
from lipro_web.app import api_routes
from lipro_web.config import Printer, load_key
from web_support import Live, pty_printer
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

from lipro_core.model import load

pytestmark = pytest.mark.skipif(not hasattr(os, "openpty"), reason="needs a pseudo-terminal")

LIMIT = 4000


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    pty = pty_printer()
    tmp = tmp_path_factory.mktemp("api")
    live = Live(tmp, {"p1": Printer("p1", "fff", "generic-marlin", pty.path, {})}, max_upload=LIMIT)
    (live.root / "bug.p3d").write_text("from lipro_core import *\nPL = [sweep(nothing)]\n")
    yield live, pty
    live.close()
    pty.stop()
    assert pty.printer.log == []  # not a line of any refused job reached the printer


def _concrete(path: str) -> str:
    for name, value in {"{name}": "p1", "{path:path}": "cube.p3d", "{id:int}": "1"}.items():
        path = path.replace(name, value)
    return path.replace("{action}", "pause")


def test_every_api_route_needs_the_key(live):
    live, _ = live
    routes = [(m, _concrete(r.path)) for r in api_routes() for m in getattr(r, "methods", ())]
    assert len(routes) >= 30  # v1 and the OctoPrint subset, GET and HEAD counted apart
    for method, path in routes:
        for key in (None, "wrong-key"):
            r = live.request(method, path, b"{}", key=key)
            assert r.status == 401, (method, path, key)
            if method != "HEAD":
                assert r.json == {"error": "missing or wrong API key: send X-Api-Key: KEY"}
    ok = live.get("/api/v1/printers", key=None, headers={"Authorization": "Bearer test-key-123"})
    assert ok.status == 200 and [p["name"] for p in ok.json] == ["p1"]


def test_the_events_websocket_needs_the_key(live):
    live, _ = live
    ws_url = live.url.replace("http", "ws") + "/api/v1/events"
    with pytest.raises(InvalidStatus) as e:
        connect(ws_url + "?key=wrong", open_timeout=5)
    assert e.value.response.status_code == 403
    with connect(ws_url + "?key=test-key-123", open_timeout=5) as ws:
        hello = json.loads(ws.recv(timeout=5))
    assert hello["event"] == "hello" and [p["name"] for p in hello["printers"]] == ["p1"]


def test_key_file_is_private_and_stable(tmp_path):
    key = load_key(tmp_path)
    assert stat.S_IMODE((tmp_path / "api-key").stat().st_mode) == 0o600
    assert load_key(tmp_path) == key and len(key) >= 32
    assert load_key(tmp_path, new=True) != key


@pytest.mark.parametrize(
    "path, why",
    [
        ("..%2Fsecret.txt", "'..' is refused"),
        ("a/..%2F..%2Fsecret.txt", "'..' is refused"),
        ("%2Fetc%2Fpasswd", "absolute paths are refused"),
        ("bad%00name.p3d", "give a path relative"),
        ("outside/secret.txt", "leads out of the files folder"),
    ],
)
def test_unsafe_paths_are_refused(live, path, why):
    live, _ = live
    (live.root.parent / "secret.txt").write_text("secret")
    link = live.root / "outside"
    if not link.exists():
        link.symlink_to(live.root.parent, target_is_directory=True)
    for method, body in (("GET", None), ("PUT", b"x"), ("DELETE", None)):
        r = live.request(method, "/api/v1/files/" + path, body)
        assert r.status == 400 and why in r.json["error"], (method, path, r.body)
    assert (live.root.parent / "secret.txt").read_text() == "secret"


def test_files_round_trip_and_oversized_uploads_get_413(live):
    live, _ = live
    r = live.request("PUT", "/api/v1/files/parts/a.gcode", b"G28\n")
    assert r.status == 201 and r.json["path"] == "parts/a.gcode" and r.json["kind"] == "gcode"
    assert r.json["size"] == 4
    assert live.get("/api/v1/files/parts/a.gcode").body == b"G28\n"
    assert live.request("PUT", "/api/v1/files/parts/a.gcode", b"G28 X\n").status == 200
    moved = live.post("/api/v1/files/parts/a.gcode/move", {"to": "b.gcode"})
    assert moved.status == 200 and moved.json["path"] == "b.gcode"
    assert live.post("/api/v1/files/cube.p3d/move", {"to": "b.gcode"}).status == 409
    listed = {f["path"]: f["kind"] for f in live.get("/api/v1/files").json}
    assert listed["b.gcode"] == "gcode" and listed["cube.p3d"] == "p3d"
    assert "parts/a.gcode" not in listed
    assert live.request("DELETE", "/api/v1/files/b.gcode").status == 204
    assert live.get("/api/v1/files/b.gcode").status == 404

    big = b"x" * (LIMIT + 1)
    r = live.request("PUT", "/api/v1/files/big.stl", big)
    assert r.status == 413 and "0.004 MB" in r.json["error"]
    boundary = "lipro-boundary"
    form = (
        (
            f'--{boundary}\r\nContent-Disposition: form-data; name="file"; filename="big.stl"\r\n'
            f"Content-Type: application/octet-stream\r\n\r\n"
        ).encode()
        + big
        + f"\r\n--{boundary}--\r\n".encode()
    )
    r = live.post(
        "/api/v1/files",
        form,
        headers={"Content-Type": f"multipart/form-data; boundary={boundary}"},
    )
    assert r.status == 413
    assert not (live.root / "big.stl").exists()
    assert not [p for p in live.root.iterdir() if p.name.startswith(".upload-")]


def test_bad_jobs_get_the_right_status_and_one_sentence(live):
    live, pty = live
    cases = [
        (b"{not json", 400, "the request body is not valid JSON"),
        (b"[1, 2]", 400, "must be a JSON object"),
        ({"printer": "p1"}, 400, "the request needs 'file'"),
        ({"file": "cube.p3d", "printer": "nope"}, 404, "no printer 'nope'; printers: p1"),
        ({"file": "gone.p3d", "printer": "p1"}, 404, "no file 'gone.p3d'"),
        ({"file": "../x.p3d", "printer": "p1"}, 400, "'..' is refused"),
        ({"file": "cube.p3d", "printer": "p1", "settings": []}, 400, "'settings' must be"),
        (
            {"file": "cube.p3d", "printer": "p1", "settings": {"infill_density": 500}},
            422,
            "setting 'infill_density' (from the job's settings): 500.0 % is out of range; "
            "valid: 0 to 100 %",
        ),
        (
            {"file": "cube.p3d", "printer": "p1", "settings": {"infil_density": 5}},
            422,
            "did you mean 'infill_density'?",
        ),
        (
            {"file": "cube.p3d", "printer": "p1", "params": {"size": 500}},
            422,
            "500.0 is out of range; parameter 'size' must be a number from 1 to 200",
        ),
        ({"file": "cube.p3d", "printer": "p1", "layers": "9:2"}, 422, "valid is A:B"),
    ]
    for body, status, text in cases:
        r = live.post("/api/v1/jobs", body)
        assert r.status == status and text in r.json["error"], (body, r.body)
        assert "\n" not in r.json["error"]
    with pytest.raises(Exception) as script:
        load(live.root / "bug.p3d")
    r = live.post("/api/v1/jobs", {"file": "bug.p3d", "printer": "p1"})
    assert (r.status, r.json) == (422, {"error": str(script.value)})  # the CLI's sentence
    assert live.get("/api/v1/jobs").json == []  # none of them became a job
    assert live.get("/api/v1/jobs/99").status == 404
    assert live.get("/api/v1/nothing").status == 404
    assert pty.printer.log == []


@pytest.mark.parametrize(
    "text, message",
    [
        ('[printers.a]\ntechnology = "fff"\nport = "sim"\ncolour = 1\n',
         "printer 'a': unknown key 'colour'; valid: port, profile, settings, technology"),
        ('[printers.a]\ntechnology = "fff"\n', "printer 'a': missing port = \"...\""),
        ('[printers.a]\ntechnology = "fff"\nport = "sim"\n[printers.a.settings]\n'
         "infill_density = 300\n", "300.0 % is out of range; valid: 0 to 100 %"),
        ("title = 1\n", "no [printers.NAME] table"),
    ],
)  # fmt: skip
def test_printers_file_errors_name_the_printer_and_key(tmp_path, text, message):
    from lipro_web.config import load_printers

    from lipro_core.errors import SettingsError

    path = tmp_path / "printers.toml"
    path.write_text(text)
    with pytest.raises(SettingsError) as e:
        load_printers(path)
    assert message in str(e.value) and f"--printers {path}" in str(e.value)
    assert "\n" not in str(e.value)


def test_default_printers_are_the_two_virtual_ones():
    from lipro_web.config import load_printers

    printers = load_printers(None)
    assert {n: (p.technology, p.profile, p.port) for n, p in printers.items()} == {
        "sim-fff": ("fff", "generic-marlin", "sim"),
        "sim-dlp": ("dlp", "generic-dlp", "sim"),
    }
