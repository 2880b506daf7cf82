"""The web workshop's speed, against a real `lipro serve` on 127.0.0.1 (medians of RUNS runs).

- mask change -> updated 3D preview of the impeller: the HTTP request alone (script in the
  sandbox + Boolean + mesh pack) and, with Chromium, in the page (data-state "rendering" to
  "ready": request, transfer, parsing, three.js upload and a frame; the 300 ms debounce
  before it is a choice, not a cost, and is left out); aim <= 0.5 s;
- a layer preview (FFF): over HTTP, a far layer of a model nobody asked for yet (the Section,
  then its tool paths) and a layer the server planned ahead; in the page, from the slider's
  input event to the Section and to the tool paths drawn, jumping 21 layers at once after
  the last layer was drawn (the server still planning around it) and after a pause (planned
  ahead); aim <= 100 ms;
- page load (navigation to the files listed); aim <= 1 s;
- the page's assets, gzip-compressed as the server sends them; aim <= 2 MB.

In-process stage figures (``--stages``: no server; run it on a checkout before and after a
change; wall and CPU time):

- mask change -> first-layer Section of the impeller: the script (in its kept child where
  ``model.load`` has ``reuse``), placing it and starting the Job, the z-index, the first cut;
  aim <= 100 ms (issue 20);
- mask change (the twist) -> solid: the script, the 3D Boolean and the mesh pack (issue 17);
- one layer's FFF plan for preview: a layer far from the last one asked for (its skin
  neighbours not cut yet), the next layer up (the slider moved by one), and every layer
  once in order (median and worst); aim <= 30 ms median, <= 100 ms worst (issue 20).

Each aim is printed with "met" or "not met"; ``main(argv)`` returns the figures as a dict
``{name: {"ms": median, "aim": ms, "met": bool, ...}}`` (what bench/run.py can collect).

Run: python bench/bench_workshop.py            (RUNS=n to change the 7 runs; Chromium optional)
     python bench/bench_workshop.py --stages   (--all: both; --json FILE: the dict as JSON)
     python bench/bench_workshop.py --pinned   (everything on CPU 0, like `taskset -c 0`, and
                                                workers=1: a single Pi core's budget)
"""

from __future__ import annotations

import gzip
import http.client
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.request
from collections.abc import Sequence
from pathlib import Path

from lipro_core.lifeline import end_child

RUNS = int(os.environ.get("RUNS", "7"))
#: seconds the bench leaves the server to plan the layers around the last one asked for
WALK = float(os.environ.get("WALK", "6"))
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


#: the figures of this run, by name (filled by ``aim``; ``main`` returns it)
FIGURES: dict[str, dict] = {}


def aim(name: str, value: float, limit: float, unit: str = "ms", **more) -> bool:
    """Record a figure against its aim; True when met."""
    met = value <= limit
    FIGURES[name] = {unit: round(value, 2), "aim": limit, "met": met, **more}
    return met


def verdict(met: bool) -> str:
    return "met" if met else "not met"


def line(label: str, values: list[float], limit: float, unit: str = "ms") -> None:
    m = statistics.median(values)
    met = aim(label, m, limit, unit, n=len(values), worst=round(max(values), 2))
    print(
        f"{label:58s} median {m:7.1f} {unit} (aim <= {limit:g} {unit}: {verdict(met)}; "
        f"worst {max(values):.0f}; n={len(values)})"
    )


def http_figures(url: str, key: str, extra: str = "") -> None:
    mesh = url + "/api/v1/preview/mesh/impeller.p3d?printer=sim-fff&D=blades={}" + extra
    get(mesh.format(12), key)  # warm: imports, the first sandbox start
    blades = [5, 6, 7, 8, 9, 10, 11, 13, 14, 15, 16, 17, 18][:RUNS]
    line(
        "mask change -> mesh pack (HTTP: script + Boolean + pack)",
        [timed_ms(lambda b=b: get(mesh.format(b), key)) for b in blades],
        500,
    )
    # a model at a query nobody asked for yet (another travel speed: the same paths), so
    # nothing is planned ahead: its Section (the query's load + the cut), then its tool paths
    layer = url + "/api/v1/preview/layer/impeller.p3d?printer=sim-fff&k={}" + extra
    get(layer.format(0), key)  # warm: the model for this query, the slicer
    sections, cold = [], []
    for i in range(RUNS):
        fresh = layer.format(20 + 23 * i) + f"&set=travel_speed={150 + i}"
        sections.append(timed_ms(lambda u=fresh: get(u + "&paths=0", key)))
        cold.append(timed_ms(lambda u=fresh: get(u, key)))  # before the walk starts (50 ms)
    line("layer, a new query's Section alone (HTTP, its load + cut)", sections, 100)
    line("layer, FFF tool paths of a far layer, not planned (HTTP)", cold, 100)
    near = layer.format(100)
    get(near, key)
    time.sleep(WALK)  # the server plans the 64 layers around it meanwhile
    ks = [100 + d for d in (8, -8, 16, -16, 24, -24, 31, -31)][:RUNS]
    line(
        "layer, FFF tool paths planned ahead (HTTP)",
        [timed_ms(lambda k=k: get(layer.format(k), key)) for k in ks],
        100,
    )
    # as the browser asks: one kept-alive connection (an answer's body must not wait for
    # the client's delayed ACK, 40 ms, as it did without TCP_NODELAY)
    conn = http.client.HTTPConnection(url.split("//", 1)[1], timeout=60)
    path = layer.format(100).split(url, 1)[1]

    def again() -> None:
        conn.request("GET", path, headers={"X-Api-Key": key})
        conn.getresponse().read()

    again()
    line("layer, planned before, kept-alive connection (HTTP)", [timed_ms(again) for _ in ks], 100)
    conn.close()


def asset_figures() -> None:
    total = 0
    for name in ("index.html", "app.js", "app.css"):
        data = (STATIC / name).read_bytes()
        packed = len(gzip.compress(data, 6))
        total += packed
        print(f"  asset {name:10s} {len(data) / 1024:8.1f} KiB, gzip {packed / 1024:7.1f} KiB")
    mib = total / 1024 / 1024
    met = aim("assets, gzip-compressed (as served)", mib, 2, "MiB")
    print(
        f"{'assets, gzip-compressed (as served)':58s} {mib:.2f} MiB (aim <= 2 MiB: {verdict(met)})"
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
        # in the page: the slider's input event -> the layer drawn (its data-layer set) and
        # its tool paths drawn (the legend filled); all included, as the user sees it
        page.evaluate(
            """() => {
              const s = document.querySelector('[data-testid=layer-slider]');
              const v = document.querySelector('[data-testid=layer-view]');
              const legend = document.getElementById('layer-legend');
              window.__layer = [];
              const mark = (what) => window.__layer.push([what, performance.now()]);
              s.addEventListener('input', () => mark('input'), true);
              new MutationObserver(() => mark('layer ' + v.dataset.layer))
                .observe(v, { attributes: true, attributeFilter: ['data-layer'] });
              const filled = () => legend.childElementCount && mark('paths ' + v.dataset.layer);
              new MutationObserver(filled).observe(legend, { childList: true });
            }"""
        )
        # 21 layers up at once after each one is drawn: the server's walk around the last
        # layer (which goes from it outward) has not reached it; then 21 down after a pause
        # of WALK s each: the layers around the last one are planned ahead by then
        up = [70 + 21 * i for i in range(min(RUNS, 7))]  # (the impeller has 200 layers)
        down = [up[-1] - 21 * (i + 1) for i in range(len(up))]
        for ks, pause, label in ((up, 0, "at once"), (down, WALK, "after a pause")):
            sections, paths = [], []
            for k in ks:
                page.wait_for_timeout(pause * 1000)
                page.evaluate("window.__layer = []")
                page.locator("[data-testid=layer-slider]").fill(str(k))
                page.wait_for_function(
                    f"() => window.__layer.some(([what]) => what === 'paths {k}')"
                )
                marks = page.evaluate("window.__layer")
                t0 = next(t for what, t in marks if what == "input")
                sections.append(next(t for what, t in marks if what == f"layer {k}") - t0)
                paths.append(next(t for what, t in marks if what == f"paths {k}") - t0)
            line(f"slider -> Section drawn, in the page ({label})", sections, 100)
            line(f"slider -> tool paths drawn, in the page ({label})", paths, 100)
        browser.close()


IMPELLER = Path(__file__).resolve().parent.parent / "examples" / "impeller.p3d"


def stage_line(
    label: str, walls: list[float], cpus: list[float], limit: float = 0, title: str = ""
) -> None:
    m, c = statistics.median(walls), statistics.fmean(cpus)
    end = ""
    if limit:
        met = aim(f"{title}: {label}", m, limit, cpu_ms=round(c, 2), n=len(walls))
        end = f"; aim <= {limit:g} ms: {verdict(met)}"
    print(f"  {label:44s} median {m:7.1f} ms wall, mean {c:6.1f} ms CPU{end}")


def _kept_ticks() -> int:
    """CPU clock ticks used so far by the script children kept for this process."""
    try:
        from lipro_core import rerun
    except ImportError:
        return 0
    total = 0
    for _, pid in rerun.kept():
        try:
            fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
            total += int(fields[11]) + int(fields[12])  # utime, stime
        except (OSError, IndexError, ValueError):
            continue
    return total


class Clock:
    """Wall and CPU time of the stages of a run: this process, the children it waited for
    and the kept script children (those in clock ticks: means over runs, not medians)."""

    def __init__(self) -> None:
        self.rows: dict[str, tuple[list[float], list[float]]] = {}
        self._t = self._c = 0.0

    @staticmethod
    def cpu() -> float:
        import resource

        me, kids = (
            resource.getrusage(resource.RUSAGE_SELF),
            resource.getrusage(resource.RUSAGE_CHILDREN),
        )
        ticks = _kept_ticks() / os.sysconf("SC_CLK_TCK")
        return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime + ticks

    def start(self) -> None:
        self._t, self._c = time.perf_counter(), self.cpu()

    def lap(self, name: str) -> None:
        t, c = time.perf_counter(), self.cpu()
        walls, cpus = self.rows.setdefault(name, ([], []))
        walls.append((t - self._t) * 1000)
        cpus.append((c - self._c) * 1000)
        self._t, self._c = t, c


def _loader():
    import inspect

    from lipro_core import model as model_mod

    reuse = "reuse" in inspect.signature(model_mod.load).parameters
    kwargs = {"reuse": True} if reuse else {}
    return (lambda values: model_mod.load(IMPELLER, values, **kwargs)), reuse


def stage_figures(extra: Sequence[str] = ()) -> None:
    import numpy as np
    from lipro_web.meshpack import mesh_pack

    from lipro_core import plugins, profiles, runner, solid
    from lipro_core.placement import place

    load, reuse = _loader()
    tech = plugins.technology("fff")
    settings = profiles.resolve(tech, None, list(extra))
    volume = np.asarray(tech.build_volume(settings), float)
    blades = [5, 6, 7, 8, 9, 10, 11, 13, 14, 15, 16, 17, 18, 19, 20][: max(RUNS, 3)]
    how = "the script's kept child" if reuse else "a new child per run"
    print(f"stages, in this process ({how}; {len(blades)} runs; load {os.getloadavg()[0]:.1f})")
    load({"blades": 12})  # warm: imports, the first child
    first, shown = Clock(), Clock()
    for b in blades:
        first.start()
        loaded = load({"blades": b})
        first.lap("script")
        runner.check_components(loaded, settings)
        job = tech.start(place(loaded, volume, True), settings)
        first.lap("place + Job")
        slicer = job.slicer
        first.lap("z-index (Slicer)")
        slicer.section(0)
        first.lap("first cut (Section 0)")
        shown.start()
        model = solid.centred(load({"blades": b, "twist": -20.0 + b}))
        shown.lap("script")
        s = solid.solid(model)
        shown.lap("3D Boolean")
        mesh_pack([(s, 1)], {"bounds": np.asarray(model.bounds).tolist()})
        shown.lap("mesh pack")
    for title, clock, limit in (
        ("mask change -> first-layer Section", first, 100),
        ("mask change -> solid (no HTTP, no page)", shown, 0),
    ):
        print(f" {title}")
        for name, (walls, cpus) in clock.rows.items():
            stage_line(name, walls, cpus)
        total = [sum(x) for x in zip(*(w for w, _ in clock.rows.values()), strict=True)]
        cpu = [sum(x) for x in zip(*(c for _, c in clock.rows.values()), strict=True)]
        stage_line("total", total, cpu, limit, title)
    layer_figures(tech, settings, volume, load)


def layer_figures(tech, settings, volume, load) -> None:
    from lipro_core import runner
    from lipro_core.placement import place

    loaded = load({})
    runner.check_components(loaded, settings)
    model = place(loaded, volume, True)
    job = tech.start(model, settings)
    n = job.layer_count
    job.layer(0)
    clock = Clock()
    for k in [20 + 23 * i for i in range(max(RUNS, 3))]:
        k %= n - 1
        clock.start()
        job.layer(k)
        clock.lap("a far layer (its neighbours not cut yet)")
        job.layer(k + 1)
        clock.lap("the next layer up (slider moved by one)")
    title = "one layer's FFF plan"
    print(f" {title} for preview (Job.layer(k), workers={settings['workers']})")
    for name, (walls, cpus) in clock.rows.items():
        stage_line(name, walls, cpus, 30, title)
    job = tech.start(model, settings)
    every = Clock()
    for k in range(n):
        every.start()
        job.layer(k)
        every.lap("every layer in order")
    walls, cpus = every.rows["every layer in order"]
    stage_line("every layer in order", walls, cpus, 30, title)
    worst = max(range(n), key=walls.__getitem__)
    heavy = max(range(n), key=cpus.__getitem__)
    met = aim(f"{title}: worst layer", walls[worst], 100, layer=worst, layers=n)
    print(f"  {'worst layer':44s} {walls[worst]:7.1f} ms wall (layer {worst} of {n}; aim <= 100 "
          f"ms: {verdict(met)}); most CPU {cpus[heavy]:.1f} ms (layer {heavy})")  # fmt: skip


def main(argv: list[str] | None = None) -> dict[str, dict]:
    """Run the figures ``argv`` asks for and return them by name (see the module docstring)."""
    import argparse

    ap = argparse.ArgumentParser(description="the web workshop's speed (issues 17 and 20)")
    ap.add_argument("--stages", action="store_true", help="in-process stage figures only")
    ap.add_argument("--all", action="store_true", help="the stages, then server and page")
    ap.add_argument("--pinned", action="store_true", help="CPU 0 only and workers=1")
    ap.add_argument("--json", metavar="FILE", help="write the figures as JSON")
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    FIGURES.clear()
    if args.pinned:  # as `taskset -c 0`: this process and all it starts (server, Chromium)
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    extra = ["workers=1"] if args.pinned else []
    print(f"load {os.getloadavg()[0]:.1f}; {'pinned to one CPU, workers=1' if args.pinned else ''}")
    if args.stages or args.all:
        stage_figures(extra)
    if not args.stages:
        with tempfile.TemporaryDirectory() as tmp:
            proc, url, key = start_server(Path(tmp))
            try:
                print(f"lipro serve at {url}, {RUNS} runs each")
                http_figures(url, key, "".join(f"&set={x}" for x in extra))
                browser_figures(url, key)
                asset_figures()
            finally:
                end_child(proc, timeout=10)
    met = sum(f["met"] for f in FIGURES.values())
    print(f"aims met: {met} of {len(FIGURES)}")
    out = {name: dict(f) for name, f in FIGURES.items()}
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
    return out


if __name__ == "__main__":
    main()
