"""The web workshop's speed, against a real `lipro serve` on 127.0.0.1 (medians of RUNS runs).

- mask change -> updated 3D preview of the impeller: the HTTP request alone (script in the
  sandbox + Boolean + mesh pack) and, with Chromium, in the page (data-state "rendering" to
  "ready": request, transfer, parsing, three.js upload and a frame; the 300 ms debounce
  before it is a choice, not a cost, and is left out); aim <= 0.5 s;
- a layer preview (FFF, uncached layers; and in the page, slider to drawn); aim <= 100 ms;
- page load (navigation to the files listed); aim <= 1 s;
- the page's assets, gzip-compressed as the server sends them; aim <= 2 MB.

Run: python bench/bench_workshop.py   (RUNS=n to change the 7 runs; Chromium optional)
"""

from __future__ import annotations

import gzip
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

RUNS = int(os.environ.get("RUNS", "7"))
CHROMIUM = "/usr/bin/chromium"
STATIC = Path(__file__).resolve().parent.parent / "plugins" / "web" / "static"


def start_server(base: Path) -> tuple[subprocess.Popen, str, str]:
    log = base / "serve.log"
    proc = subprocess.Popen(
        [sys.executable, "-m", "lipro_core.cli", "serve", "--port", "0", "--root",
         str(base / "root"), "--data", str(base / "data")],
        stdout=log.open("w"), stderr=subprocess.STDOUT,
    )  # fmt: skip
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        found = re.search(r"(http://127\.0\.0\.1:\d+)/\S*\s+API key: (\S+)", log.read_text())
        if found:
            try:
                urllib.request.urlopen(found.group(1) + "/", timeout=2).close()
                return proc, found.group(1), found.group(2)
            except OSError:
                pass
        time.sleep(0.1)
    proc.kill()
    raise SystemExit(f"lipro serve did not start: {log.read_text()}")


def get(url: str, key: str) -> bytes:
    req = urllib.request.Request(url, headers={"X-Api-Key": key})
    with urllib.request.urlopen(req, timeout=60) as r:
        return r.read()


def timed_ms(fn) -> float:
    t = time.perf_counter()
    fn()
    return (time.perf_counter() - t) * 1000


def line(label: str, values: list[float], aim: float, unit: str = "ms") -> None:
    m = statistics.median(values)
    verdict = "ok" if m <= aim else "over the aim"
    print(f"{label:58s} median {m:7.1f} {unit} (aim <= {aim:g} {unit}; {verdict}; n={len(values)})")


def http_figures(url: str, key: str) -> None:
    mesh = url + "/api/v1/preview/mesh/impeller.p3d?printer=sim-fff&D=blades={}"
    get(mesh.format(12), key)  # warm: imports, the first sandbox start
    blades = [5, 6, 7, 8, 9, 10, 11, 13, 14, 15, 16, 17, 18][:RUNS]
    line(
        "mask change -> mesh pack (HTTP: script + Boolean + pack)",
        [timed_ms(lambda b=b: get(mesh.format(b), key)) for b in blades],
        500,
    )
    layer = url + "/api/v1/preview/layer/impeller.p3d?printer=sim-fff&k={}"
    get(layer.format(0), key)  # warm: the model for this query, the slicer
    ks = [20 + 23 * i for i in range(RUNS)]
    line(
        "layer preview, the Section alone (HTTP, JSON, &paths=0)",
        [timed_ms(lambda k=k: get(layer.format(k) + "&paths=0", key)) for k in ks],
        100,
    )
    line(
        "layer preview, FFF tool paths, layer not planned yet (HTTP)",
        [timed_ms(lambda k=k: get(layer.format(k), key)) for k in ks],
        100,
    )
    line(
        "layer preview, FFF tool paths, planned before (HTTP)",
        [timed_ms(lambda k=k: get(layer.format(k), key)) for k in ks],
        100,
    )


def asset_figures() -> None:
    total = 0
    for name in ("index.html", "app.js", "app.css"):
        data = (STATIC / name).read_bytes()
        packed = len(gzip.compress(data, 6))
        total += packed
        print(f"  asset {name:10s} {len(data) / 1024:8.1f} KiB, gzip {packed / 1024:7.1f} KiB")
    print(
        f"{'assets, gzip-compressed (as served)':58s} {total / 1024 / 1024:.2f} MiB (aim <= 2 MiB)"
    )


def browser_figures(url: str, key: str) -> None:
    if not Path(CHROMIUM).exists():
        print(f"(no {CHROMIUM}: the in-page figures are skipped)")
        return
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(
            executable_path=CHROMIUM,
            args=["--no-sandbox", "--disable-background-networking", "--disable-gpu"],
        )
        page = browser.new_page(viewport={"width": 1400, "height": 1000})
        page.goto(f"{url}/?key={key}")
        loads = []
        for _ in range(RUNS):
            t = time.perf_counter()
            page.reload()
            page.wait_for_selector('[data-testid=file-list] li[data-path="impeller.p3d"]')
            loads.append((time.perf_counter() - t) * 1000)
        line("page load: navigation -> files listed", loads, 1000)
        page.locator('[data-testid=file-list] li[data-path="impeller.p3d"] .name').click()
        page.wait_for_selector("[data-testid=preview-3d][data-state=ready]")
        page.wait_for_selector("[data-testid=layer-view][data-layer]")
        page.evaluate(
            """() => {
              const c = document.querySelector('[data-testid=preview-3d]');
              window.__marks = [];
              new MutationObserver(() => window.__marks.push([c.dataset.state, performance.now()]))
                .observe(c, { attributes: true, attributeFilter: ['data-state'] });
            }"""
        )
        renders = []
        for b in [5, 7, 9, 11, 13, 15, 17, 19, 21][:RUNS]:
            page.evaluate("window.__marks = []")
            page.locator("[data-testid=param-blades]").fill(str(b))
            page.wait_for_function(  # a render started by this change, and its end
                """() => { const m = window.__marks, i = m.findIndex(x => x[0] === 'rendering');
                           return i >= 0 && m.slice(i).some(x => x[0] === 'ready'); }""",
                timeout=30_000,
            )
            marks = page.evaluate("window.__marks")
            i = next(i for i, (state, _) in enumerate(marks) if state == "rendering")
            end = next(t for state, t in marks[i:] if state == "ready")
            renders.append(end - marks[i][1])
            page.wait_for_timeout(1500)  # the layer this change asked for, before the next one
        line("mask change -> 3D preview ready, in the page (no debounce)", renders, 500)
        page.wait_for_timeout(3000)  # let the layers the mask changes asked for finish
        sections, paths = [], []
        legend = "() => document.getElementById('layer-legend').textContent"
        for k in [15 + 21 * i for i in range(RUNS)]:
            page.evaluate("document.getElementById('layer-legend').textContent = ''")
            t = time.perf_counter()
            page.locator("[data-testid=layer-slider]").fill(str(k))
            page.wait_for_selector(f'[data-testid=layer-view][data-layer="{k}"]')
            sections.append((time.perf_counter() - t) * 1000 - 40)  # minus the 40 ms debounce
            page.wait_for_function(f"() => ({legend})() !== ''")
            paths.append((time.perf_counter() - t) * 1000 - 40)
        line("layer slider -> Section drawn, in the page", sections, 100)
        line("layer slider -> tool paths drawn, in the page", paths, 100)
        browser.close()


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        proc, url, key = start_server(Path(tmp))
        try:
            print(f"lipro serve at {url}, {RUNS} runs each")
            http_figures(url, key)
            browser_figures(url, key)
            asset_figures()
        finally:
            proc.terminate()
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()


if __name__ == "__main__":
    main()
