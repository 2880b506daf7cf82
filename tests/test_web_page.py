"""End to end: the workshop page in a real headless Chromium (Debian's chromium, driven by
Playwright for Python) against a real `lipro serve` on 127.0.0.1.

The steps share one server and one browser and run in file order; each leaves a screenshot in
out/web-tests/. Skipped only when /usr/bin/chromium is missing (`make chromium` installs it;
.ci/run does so when it is absent).
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

from lipro_core.lifeline import end_child

CHROMIUM = os.environ.get("LIPRO_CHROMIUM", "/usr/bin/chromium")
if not Path(CHROMIUM).exists():
    pytest.skip(f"{CHROMIUM} is missing (install it: make chromium)", allow_module_level=True)
sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed")

REPO = Path(__file__).resolve().parent.parent
SHOTS = REPO / "out" / "web-tests"
BAD = "from lipro_core import *\nsize = param('size', 10.0)\nPL = [cube(size)]\nOL = [1]\n"
BAD_MESSAGE = "cube.p3d, line 3: NameError: name 'cube' is not defined"


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    """A real `lipro serve` (uvicorn) on a free port; yields (url, key)."""
    base = tmp_path_factory.mktemp("serve")
    log = (base / "serve.log").open("w")
    proc = subprocess.Popen(
        [sys.executable, "-m", "lipro_core.cli", "serve", "--port", "0", "--root",
         str(base / "root"), "--data", str(base / "data")],
        stdout=log, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    try:
        found, deadline = None, time.monotonic() + 30
        while found is None and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.1)
            text = (base / "serve.log").read_text()
            found = re.search(r"(http://127\.0\.0\.1:\d+)/\S*\s+API key: (\S+)", text)
        assert found, (base / "serve.log").read_text()
        url = found.group(1)
        while time.monotonic() < deadline:  # the line may come before uvicorn listens
            try:
                urllib.request.urlopen(url + "/", timeout=2).close()
                break
            except OSError:
                time.sleep(0.1)
        yield url, found.group(2)
    finally:
        end_child(proc, timeout=10)
        log.close()


def api(server, path, method="GET", body=None):
    url, key = server
    req = urllib.request.Request(url + path, method=method, headers={"X-Api-Key": key})
    if body is not None:
        req.data = body if isinstance(body, bytes) else json.dumps(body).encode()
    with urllib.request.urlopen(req, timeout=30) as r:
        data = r.read()
    return json.loads(data) if data[:1] in (b"[", b"{") else data


@pytest.fixture(scope="module")
def browser():
    SHOTS.mkdir(parents=True, exist_ok=True)
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(
            executable_path=CHROMIUM,
            args=["--no-sandbox", "--disable-background-networking", "--disable-gpu"],
        )
        yield b
        b.close()


@pytest.fixture(scope="module")
def page(browser, server):
    context = browser.new_context(viewport={"width": 1400, "height": 1000})
    pg = context.new_page()
    pg.set_default_timeout(60_000)  # a loaded 2-core machine: the waits, not the figures
    yield pg
    context.close()


def shot(pg, name, full=False):
    pg.screenshot(path=str(SHOTS / f"{name}.png"), full_page=full)


def preview(pg):
    el = pg.locator("[data-testid=preview-3d]")
    return el.get_attribute("data-state"), int(el.get_attribute("data-triangles"))


def wait_ready(pg, below=None):
    """Wait for the 3D preview to be ready (with fewer than ``below`` triangles)."""
    pg.wait_for_function(
        """(below) => { const c = document.querySelector('[data-testid=preview-3d]');
            return c.dataset.state === 'ready' && Number(c.dataset.triangles) > 0
              && (below === null || Number(c.dataset.triangles) < below); }""",
        arg=below,
    )


def open_file(pg, path):
    pg.locator(f'[data-testid=file-list] li[data-path="{path}"] .name').click()


# --------------------------------------------------------------------------- the steps


def test_open_with_the_key_in_the_address_stores_it_and_removes_it(page, server):
    url, key = server
    page.goto(f"{url}/?key={key}")
    page.wait_for_selector('[data-testid=file-list] li[data-path="impeller.p3d"]')
    assert page.url == f"{url}/"
    assert page.evaluate("localStorage.getItem('lipro-key')") == key
    assert not page.locator("#key-dialog").is_visible()


def test_the_mask_turns_the_impeller_from_12_to_6_blades(page):
    from lipro_core import solid
    from lipro_core.model import load

    open_file(page, "impeller.p3d")
    wait_ready(page)
    twelve = len(solid.solid(load(REPO / "examples/impeller.p3d")).faces)
    assert preview(page) == ("ready", twelve)
    blades = page.locator("[data-testid=param-blades]")
    assert blades.input_value() == "12"
    blades.fill("6")
    page.wait_for_function(
        "() => document.querySelector('[data-testid=preview-3d]').dataset.state === 'rendering'"
    )
    wait_ready(page, below=twelve)
    six = len(solid.solid(load(REPO / "examples/impeller.p3d", {"blades": 6})).faces)
    assert preview(page) == ("ready", six)
    assert page.locator("#bbox").inner_text().startswith("76.0 × 76.0 × 40.0 mm")
    # the value is kept for the file across a reload
    page.reload()
    page.wait_for_selector("[data-testid=param-blades]")
    assert page.locator("[data-testid=param-blades]").input_value() == "6"
    wait_ready(page)
    assert preview(page) == ("ready", six)


def test_a_newer_change_supersedes_a_stale_render(page):
    blades = page.locator("[data-testid=param-blades]")
    for n in ("9", "8", "7", "4"):  # faster than the renders: only the last may be shown
        blades.fill(n)
        page.wait_for_timeout(120)
    from lipro_core import solid
    from lipro_core.model import load

    four = len(solid.solid(load(REPO / "examples/impeller.p3d", {"blades": 4})).faces)
    page.wait_for_function(
        "(n) => { const c = document.querySelector('[data-testid=preview-3d]');"
        " return c.dataset.state === 'ready' && Number(c.dataset.triangles) === n; }",
        arg=four,
    )
    page.wait_for_timeout(1500)  # any stale response would have landed by now
    assert preview(page) == ("ready", four)
    blades.fill("6")
    wait_ready(page, below=four + 1)
    page.wait_for_timeout(400)
    wait_ready(page)


def test_the_layer_slider_shows_layer_100(page):
    slider = page.locator("[data-testid=layer-slider]")
    assert slider.get_attribute("max") == "199"  # 40 mm at generic-marlin's 0.2 mm
    slider.fill("100")
    page.wait_for_selector('[data-testid=layer-view][data-layer="100"]')
    assert page.locator("#layer-label").inner_text() == "101 of 200 · z = 20.2 mm"
    page.wait_for_function(  # the Section comes first, then the layer with its tool paths
        "() => /external perimeter/.test(document.getElementById('layer-legend').textContent)"
    )
    assert "infill" in page.locator("#layer-legend").inner_text()
    shot(page, "01-impeller-six-blades-layer-100")


def test_the_components_toggle_shows_every_component(page):
    from lipro_core.model import load

    model = load(REPO / "examples/impeller.p3d", {"blades": 6})
    page.locator("#show-components").check()
    page.wait_for_function(
        "(n) => { const c = document.querySelector('[data-testid=preview-3d]');"
        " return c.dataset.state === 'ready' && Number(c.dataset.triangles) === n; }",
        arg=sum(len(m.faces) for m in model.meshes),
    )
    shot(page, "01b-components")
    page.locator("#show-components").uncheck()
    wait_ready(page)


def test_print_on_sim_fff_pause_change_infill_resume_done(page, server):
    open_file(page, "cube.p3d")
    wait_ready(page)
    assert page.locator("[data-testid=printer-select]").input_value() == "sim-fff"
    page.locator("#settings-box summary").click()
    page.locator("#setting-layer_height").fill("0.3")
    page.locator("#setting-layer_height").dispatch_event("change")
    page.locator("#print-estimate").click()
    page.wait_for_function(
        "() => /^Estimate: 67 layers · about/.test(document.getElementById('estimate').innerText)"
    )
    page.locator("[data-testid=print-start]").click()
    progress = page.locator("[data-testid=progress]")
    page.wait_for_selector("[data-testid=progress][data-state=running]")
    page.locator("[data-testid=print-pause]").click()
    page.wait_for_selector("[data-testid=progress][data-state=paused]")
    paused_at = int(progress.get_attribute("data-layer"))
    shot(page, "02-print-paused", full=True)
    page.locator("#setting-infill_density").fill("50")
    page.locator("#setting-infill_density").dispatch_event("change")
    page.locator("[data-testid=print-resume]").click()
    page.wait_for_selector("[data-testid=progress][data-state=done]", timeout=90_000)
    assert progress.get_attribute("data-layer") == "67"
    assert "layer 67 of 67 · 100 %" in page.locator("#progress-text").inner_text()
    job = api(server, "/api/v1/jobs?printer=sim-fff")[0]
    assert job["state"] == "done"
    assert job["settings"] == {"layer_height": 0.3, "infill_density": 50}
    assert job["changes"][0]["layer"] == paused_at
    assert job["changes"][0]["settings"] == {"infill_density": 50}
    page.wait_for_selector("#history li .state-done")
    shot(page, "03-print-done", full=True)


def test_the_emergency_stop_acts_on_one_click(page, server):
    page.locator("[data-testid=print-start]").click()
    page.wait_for_selector("[data-testid=progress][data-state=running]")
    page.locator("[data-testid=emergency-stop]").click()  # no question asked
    page.wait_for_selector("[data-testid=progress][data-state=failed]")
    job = api(server, "/api/v1/jobs?printer=sim-fff")[0]
    assert (job["state"], job["error"]) == ("failed", "stopped by an emergency stop (M112)")
    assert "Emergency stop sent to sim-fff (M112)" in page.locator("#print-error").inner_text()


def test_a_script_error_shows_the_message_and_marks_the_line(page):
    page.locator("#editor .cm-content").click()
    page.keyboard.press("Control+a")
    page.keyboard.insert_text(BAD)
    assert page.locator("#dirty").inner_text() == "unsaved"
    # unsaved edits survive a reload
    page.reload()
    page.wait_for_selector("#editor .cm-content")
    page.wait_for_function("() => document.getElementById('dirty').textContent === 'unsaved'")
    assert "cube(size)" in page.locator("#editor .cm-content").inner_text()
    page.locator("#editor .cm-content").click()
    page.keyboard.press("Control+s")
    error = page.locator("[data-testid=script-error]")
    error.wait_for(state="visible")
    assert error.inner_text() == BAD_MESSAGE
    marked = page.locator("#editor .cm-error-line")
    assert marked.count() == 1 and marked.inner_text() == "PL = [cube(size)]"
    assert page.locator("[data-testid=preview-3d]").get_attribute("data-state") == "error"
    assert page.locator("#dirty").inner_text() == ""
    shot(page, "04-script-error")


def test_a_dlp_printer_shows_the_layer_bitmap(page):
    open_file(page, "cube.p3d")  # restore a valid cube first: the last step broke it
    page.locator("#editor .cm-content").click()
    page.keyboard.press("Control+a")
    page.keyboard.insert_text((REPO / "examples/cube.p3d").read_text())
    page.keyboard.press("Control+s")
    wait_ready(page)
    page.locator("[data-testid=printer-select]").select_option("sim-dlp")
    wait_ready(page)
    page.locator("[data-testid=layer-slider]").fill("10")
    page.wait_for_selector('[data-testid=layer-view][data-layer="10"]')
    page.wait_for_function(  # the bitmap is drawn: the canvas centre is lit (white)
        """() => { const c = document.querySelector('[data-testid=layer-view]');
                   const d = c.getContext('2d')
                     .getImageData(c.width / 2, c.height / 2, 1, 1).data;
                   return d[0] > 240 && d[1] > 240 && d[2] > 240 && d[3] === 255; }"""
    )
    assert page.locator("#layer-label").inner_text().startswith("11 of ")
    shot(page, "04b-dlp-layer")
    page.locator("[data-testid=printer-select]").select_option("sim-fff")


MASKED = """from lipro_core import *
size = param("size", 20.0, min=1, max=100, step=0.5, unit="mm", group="Body", help="edge")
hollow = param("hollow", False, group="Options", help="cut a hole")
style = param("style", "round", choices=["round", "square"], group="Options")
square = polygon(size / sqrt(2), 4, start_angle=45)
PL = [sweep(square, square, [[0, 0, 0], [0, 0, 10]])]
OL = [1]
"""


def test_the_mask_shows_groups_units_steps_and_presets(page, server):
    url, key = server
    api(server, "/api/v1/files/masked.p3d", "PUT", MASKED.encode())
    page.goto(f"{url}/?key={key}")  # (not reload(): run alone, the page has not been there)
    open_file(page, "masked.p3d")
    # its own mask and solid: the page reopens the last file on load, and that one's
    # answers may come after this one's (they are dropped, and the wait is for this file)
    page.wait_for_function(
        "() => document.getElementById('current-file').textContent === 'masked.p3d'"
        " && document.querySelector('#mask [data-testid=param-size]') !== null"
    )
    wait_ready(page)
    page.wait_for_function("() => document.getElementById('bbox').textContent"
                           ".startsWith('20.0 × 20.0 × 10.0 mm')")  # fmt: skip
    legends = page.locator("#mask legend").all_inner_texts()
    assert legends == ["Body", "Options"]
    size = page.locator("[data-testid=param-size]")
    assert (size.get_attribute("step"), size.get_attribute("min")) == ("0.5", "1")
    assert page.locator("#mask .unit").all_inner_texts() == [" mm"]
    assert page.locator("label[for=param-size]").inner_text() == "edge"
    assert page.locator("[data-testid=param-style]").evaluate("e => e.tagName") == "SELECT"
    page.locator("[data-testid=param-hollow]").check()
    size.fill("30")
    page.wait_for_function(
        "() => document.getElementById('bbox').textContent.startsWith('30.0 × 30.0 × 10.0 mm')"
    )  # the render of this change
    page.once("dialog", lambda d: d.accept("big"))
    page.locator("[data-testid=preset-save]").click()
    page.wait_for_function("() => document.getElementById('preset-select').value === 'big'")
    saved = api(server, "/api/v1/files/masked.p3d.json")  # (api() reads JSON)
    assert saved == {
        "fileFormatVersion": "1",
        "parameterSets": {"big": {"size": "30", "hollow": "true", "style": "round"}},
    }
    page.locator("#mask-reset").click()
    page.wait_for_function(
        "() => document.querySelector('[data-testid=param-size]').value === '20'"
    )
    page.locator("#preset-select").select_option("big")
    page.wait_for_function(
        "() => document.querySelector('[data-testid=param-size]').value === '30'"
    )
    assert page.locator("[data-testid=param-hollow]").is_checked()


def test_the_key_is_asked_once_and_kept(browser, server):
    url, key = server
    context = browser.new_context(viewport={"width": 1200, "height": 900})
    pg = context.new_page()
    pg.goto(url + "/")
    pg.wait_for_selector("#key-dialog[open]")
    pg.locator("#key-input").fill(key)
    pg.locator("#key-ok").click()
    pg.wait_for_selector('[data-testid=file-list] li[data-path="impeller.p3d"]')
    pg.reload()
    pg.wait_for_selector('[data-testid=file-list] li[data-path="impeller.p3d"]')
    assert not pg.locator("#key-dialog").is_visible()
    context.close()


def row(pg, path):
    return pg.locator(f'[data-testid=file-list] li[data-path="{path}"]')


def test_files_upload_rename_delete_and_new_from_example(page, server, tmp_path):
    from lipro_core import solid
    from lipro_core.model import load

    stl = tmp_path / "part.stl"
    solid.solid(solid.centred(load(REPO / "examples/cube.p3d"))).save_stl(stl)
    page.locator("#upload").set_input_files(str(stl))
    page.wait_for_function(  # listed, with its thumbnail
        """() => { const i = document.querySelector('li[data-path="part.stl"] img');
                   return i && i.src.startsWith('blob:'); }"""
    )
    page.once("dialog", lambda d: d.accept("renamed.stl"))
    row(page, "part.stl").get_by_role("button", name="rename").click()
    row(page, "renamed.stl").wait_for()
    assert row(page, "part.stl").count() == 0
    page.evaluate(  # drag and drop: a file dropped on the list is uploaded
        """() => { const dt = new DataTransfer();
                   dt.items.add(new File(['G28\\nG1 X10\\n'], 'dropped.gcode'));
                   const list = document.querySelector('[data-testid=file-list]');
                   list.dispatchEvent(new DragEvent('drop', { dataTransfer: dt })); }"""
    )
    row(page, "dropped.gcode").wait_for()
    assert api(server, "/api/v1/files/dropped.gcode") == b"G28\nG1 X10\n"
    asked = []
    page.once("dialog", lambda d: (asked.append(d.message), d.accept()))
    row(page, "bishop.p3d").get_by_role("button", name="delete").click()
    row(page, "bishop.p3d").wait_for(state="detached")
    assert asked == ["Delete bishop.p3d? This cannot be undone."]
    assert "bishop.p3d" not in [f["path"] for f in api(server, "/api/v1/files")]
    page.locator("#example-select").select_option("bishop.p3d")
    page.locator("#example-new").click()
    row(page, "bishop.p3d").wait_for()
    page.wait_for_function(
        "() => document.getElementById('current-file').textContent === 'bishop.p3d'"
    )
    wait_ready(page)
    assert page.locator("[data-testid=param-slit]").is_checked()


def test_the_phone_layout_has_no_horizontal_scroll(browser, server):
    url, key = server
    context = browser.new_context(
        viewport={"width": 390, "height": 844}, device_scale_factor=2, is_mobile=True,
        has_touch=True,
    )  # fmt: skip
    pg = context.new_page()
    pg.goto(f"{url}/?key={key}")
    open_file(pg, "impeller.p3d")
    wait_ready(pg)
    pg.wait_for_timeout(300)
    widths = pg.evaluate(
        "() => [document.documentElement.scrollWidth, document.body.scrollWidth, innerWidth]"
    )
    assert widths == [390, 390, 390]
    stop = pg.locator("[data-testid=emergency-stop]").bounding_box()
    assert stop["x"] >= 0 and stop["x"] + stop["width"] <= 390 and stop["y"] < 100
    start = pg.locator("[data-testid=print-start]")
    start.scroll_into_view_if_needed()
    box = start.bounding_box()
    assert box["x"] >= 0 and box["x"] + box["width"] <= 390
    pg.evaluate("window.scrollTo(0, 0)")
    shot(pg, "05-phone")
    context.close()
