"""LIPRO's benchmark (``make bench``): the pipeline per stage, against CuraEngine and PrusaSlicer.

Measures examples/impeller.p3d and the same part as one STL (its union components merged
into one file of overlapping shells; the bore, a difference, cannot be carried by an STL
without a 3D Boolean, so every STL run -- LIPRO's and the peers' -- prints the part without it):
model load, sweeps, all-layer slicing, FFF planning + G-code, DLP raster per layer at
1920x1080 and 2560x1440, SL1 export, and the peak RSS of each run.  Every measured stage runs
in a fresh child process (``wait4`` gives its peak RSS, ``VmHWM`` the child's own); LIPRO and
peer runs alternate, and every figure is the median of several runs.  Scaling: 1x, 4x, 16x
triangles (every triangle split in 4 at its edge midpoints, which keeps the shape exactly)
and 2x, 4x layers, against the triangle-layer crossings.  Results: bench/results.md and
bench/results.json.

    python bench/run.py            # full run, ~3 min on 2 cores (peers included)
    python bench/run.py --quick    # one run of each, under 1 min
    python bench/run.py --no-peers --only fff,slice
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from importlib import metadata
from pathlib import Path

T_START = time.perf_counter()
HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
import peers  # noqa: E402

IMPELLER = ROOT / "examples" / "impeller.p3d"
#: The impeller at diameter 50 mm, height 24 mm: fits the SL1's 68 mm and a 54 mm 1080p display.
SMALL = {"diameter": 50.0, "height": 24.0}
FFF_SET = ["layer_height=0.1", "perimeters=5", "infill_density=30"]
FFF_PROFILE = "ultimaker2go"
RASTER_CASES = {
    "1920x1080": ("generic-dlp", ["antialias=1"]),
    "2560x1440": ("prusa-sl1", ["antialias=1"]),
    "2560x1440 aa4": ("prusa-sl1", ["antialias=4"]),
}
SCALE_WINDOW = (10.0, 14.0)  # z window (mm) whose layers the FFF scaling run plans
GROUPS = ("load", "slice", "fff", "raster", "sl1", "scaling", "bigstl", "interactive", "pi")
#: One core of a Raspberry Pi: every "pi" run is pinned to CPU 0 with one FFF process.
PIN = ["taskset", "-c", "0"]


# --------------------------------------------------------------------------- child side


def vmhwm_mb() -> float:
    """This process's peak resident set size, MiB (Linux /proc)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def subdivide(mesh, times: int):
    """Split every triangle into 4 at its edge midpoints, ``times`` times (shape unchanged)."""
    import numpy as np

    from lipro_core.geometry.mesh import Mesh

    tri = mesh.triangles
    for _ in range(times):
        a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
        ab, bc, ca = (a + b) / 2, (b + c) / 2, (c + a) / 2
        tri = np.concatenate(
            [np.stack(t, axis=1) for t in ((a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca))]
        )
    return Mesh.from_triangles(tri) if times else mesh


def load_model(path: str, params: dict | None = None, subdiv: int = 0):
    """The bench-only loader: lipro_core.model.load, then optional midpoint subdivision."""
    from dataclasses import replace

    from lipro_core import model as models

    m = models.load(path, params or None)
    if subdiv:
        comps = tuple(replace(c, mesh=subdivide(c.mesh, subdiv)) for c in m.components)
        m = replace(m, components=comps)
    return m


def crossings(model, cut_zs) -> int:
    """Sum over layers of the triangles whose z-range contains the layer's cut plane."""
    import numpy as np

    z = np.asarray(cut_zs, dtype=float)
    total = 0
    for c in model.components:
        tz = c.mesh.triangles[:, :, 2]
        lo, hi = np.sort(tz.min(axis=1)), np.sort(tz.max(axis=1))
        total += int((np.searchsorted(lo, z, "right") - np.searchsorted(hi, z, "left")).sum())
    return total


def _tri(model) -> int:
    return int(sum(len(c.mesh.faces) for c in model.components))


def stage_load(spec: dict) -> dict:
    import lipro_core.model  # noqa: F401 - the import is not part of the load

    t0 = time.perf_counter()
    m = load_model(spec["model"], spec.get("params"))
    return {"time_s": time.perf_counter() - t0, "triangles": _tri(m)}


def stage_sweeps(spec: dict) -> dict:
    """Run the P3D script in this process with sweep() and transform() timed."""
    import lipro_core

    spent = {"sweep": 0.0, "transform": 0.0}
    calls = {"sweep": 0, "transform": 0}

    def timed(name, fn):
        def wrapper(*a, **k):
            t = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                spent[name] += time.perf_counter() - t
                calls[name] += 1

        return wrapper

    for name in spent:
        setattr(lipro_core, name, timed(name, getattr(lipro_core, name)))
    path = Path(spec["model"])
    code = compile(path.read_bytes(), str(path), "exec")
    t0 = time.perf_counter()
    exec(code, {"__name__": "__lipro__", "__file__": str(path)})
    return {
        "script_s": time.perf_counter() - t0,
        "sweeps_s": spent["sweep"],
        "sweep_calls": calls["sweep"],
        "transforms_s": spent["transform"],
    }


def stage_slice(spec: dict) -> dict:
    from lipro_core.slicing import Slicer

    m = load_model(spec["model"], spec.get("params"), spec.get("subdiv", 0))
    lh = spec.get("layer_height", 0.1)
    t0, c0 = time.perf_counter(), time.process_time()
    slicer = Slicer(m, lh, spec.get("first_layer_height", 0.2))
    slicer.section(0)
    first = time.perf_counter() - t0
    per = []
    for k in range(1, len(slicer)):
        a = time.perf_counter()
        slicer.section(k)
        per.append(time.perf_counter() - a)
    total, cpu = time.perf_counter() - t0, time.process_time() - c0
    cross = crossings(m, [slicer.cut_z(k) for k in range(len(slicer))])
    return {
        "triangles": _tri(m),
        "layers": len(slicer),
        "crossings": cross,
        "first_s": first,
        "total_s": total,
        "total_cpu_s": cpu,
        "layer_median_s": statistics.median(per),
        "layer_worst_s": max(per),
    }


def stage_fff(spec: dict) -> dict:
    """Load, plan and write the G-code file through the runner's own job and sink."""
    from lipro_core import runner

    t0 = time.perf_counter()
    run = runner.prepare(spec["model"], "fff", spec.get("params"), FFF_PROFILE,
                         spec.get("set", FFF_SET), output=spec["output"])  # fmt: skip
    t1 = time.perf_counter()
    comp, printer = [], []
    first = None
    run.sink.open(run.prologue)
    it = iter(run.job.plan(run.layers))
    while True:
        a = time.perf_counter()
        plan = next(it, None)
        if plan is None:
            break
        run.sink.write(plan)
        b = time.perf_counter()
        if first is None:
            first = b - t1
        comp.append(b - a)
        printer.append(float(plan.time))
    summary = run.sink.close(run.epilogue) or {}
    t2 = time.perf_counter()
    worst = max(range(len(comp)), key=comp.__getitem__)
    ratios = [p / c for p, c in zip(printer, comp, strict=True) if c > 0]
    tight = min(range(len(ratios)), key=ratios.__getitem__)
    return {
        "layers": len(comp),
        "load_s": t1 - t0,
        "plan_gcode_s": t2 - t1,
        "first_layer_s": first,
        "first_layer_from_start_s": t1 - T_START + first,
        "layer_median_s": statistics.median(comp),
        "layer_worst_s": comp[worst],
        "worst_layer": worst,
        "worst_layer_print_s": printer[worst],
        "headroom_worst_layer": printer[worst] / comp[worst],
        "headroom_min": ratios[tight],
        "headroom_min_layer": tight,
        "print_time_s": sum(printer),
        "gcode_lines": summary.get("gcode_lines"),
        "gcode_bytes": Path(spec["output"]).stat().st_size,
    }


def stage_fffwindow(spec: dict) -> dict:
    """FFF planning + G-code for the layers of one z window (scaling: per-layer cost).

    ``workers=1``: with workers a layer planned by one arrives ready, and the time between
    layers is no longer the cost of a layer.
    """
    from lipro_core import plugins, profiles, runner

    tech = plugins.technology("fff")
    lh = spec["layer_height"]
    s = profiles.resolve(tech, FFF_PROFILE, [*FFF_SET[1:], f"layer_height={lh}",
                                              f"first_layer_height={2 * lh}",
                                              "workers=1"])  # fmt: skip
    m = load_model(spec["model"], spec.get("params"), spec.get("subdiv", 0))
    m = runner.place(m, tech.build_volume(s), True)
    z0, z1 = spec["window"]
    layers = range(round((z0 - 2 * lh) / lh) + 1, round((z1 - 2 * lh) / lh) + 1)
    per = []
    it = iter(tech.start(m, s).plan(layers))
    a = time.perf_counter()
    for plan in it:
        "\n".join(plan.gcode)
        b = time.perf_counter()
        per.append(b - a)
        a = b
    return {"layers": len(per), "layer_median_s": statistics.median(per),
            "layer_worst_s": max(per)}  # fmt: skip


def stage_raster(spec: dict) -> dict:
    from lipro_core import plugins, profiles, runner
    from lipro_core.slicing import Slicer

    tech = plugins.technology("dlp")
    profile, overrides = RASTER_CASES[spec["case"]]
    s = profiles.resolve(tech, profile, overrides)
    m = runner.place(load_model(spec["model"], spec.get("params")), tech.build_volume(s), True)
    every = spec.get("every", 4)
    slicer = Slicer(m, s.layer_height, s.first_layer_height)
    sections = list(slicer.sections(range(0, len(slicer), every)))
    try:
        from lipro_dlp.raster import Rasterizer

        raster, what = Rasterizer(s), "raster"
    except ImportError:  # only the contract: plan() = section + raster
        raster, what = None, "plan"
    per = []
    if raster is not None:
        for sec in sections:
            a = time.perf_counter()
            raster(sec)
            per.append(time.perf_counter() - a)
    else:
        layers = range(0, len(slicer), every)
        it = iter(tech.start(m, s).plan(layers))
        for _ in layers:
            a = time.perf_counter()
            next(it)
            per.append(time.perf_counter() - a)
    return {
        "what": what,
        "layers": len(slicer),
        "sampled": len(per),
        "resolution": f"{s.resolution_x}x{s.resolution_y}",
        "antialias": int(s.antialias),
        "layer_median_s": statistics.median(per),
        "layer_worst_s": max(per),
    }


def stage_sl1(spec: dict) -> dict:
    from lipro_core import runner

    t0 = time.perf_counter()
    summary = runner.run(spec["model"], "dlp", spec.get("params"), "prusa-sl1",
                         ["antialias=4", *spec.get("set", [])], output=spec["output"])  # fmt: skip
    return {
        "total_s": time.perf_counter() - t0,
        "layers": summary.get("layers"),
        "bytes": Path(spec["output"]).stat().st_size,
    }


def stage_interactive(spec: dict) -> dict:
    """The workshop's figures (bench_workshop.py): ``{name: value}`` and ``aims`` by name.

    ``spec["args"]``: bench_workshop's arguments (``--all``: the in-process stages, then a
    real server and Chromium; ``--stages --pinned``: the stages on one CPU, workers=1).
    """
    import bench_workshop

    bench_workshop.RUNS = spec.get("runs", 5)
    figures = bench_workshop.main(spec["args"])
    out: dict = {"aims": {}}
    for name, f in figures.items():
        unit = next(iter(f))  # aim() stores the value under its unit first
        out[name] = f[unit]
        out["aims"][name] = [f["aim"], unit]
    return out


STAGES = {f.__name__[6:]: f for f in (stage_load, stage_sweeps, stage_slice, stage_fff,
                                      stage_fffwindow, stage_raster, stage_sl1,
                                      stage_interactive)}  # fmt: skip


def child(name: str, spec: dict) -> None:
    import logging

    logging.disable(logging.WARNING)  # open-mesh warnings etc. are not benchmark output
    result = STAGES[name](spec)
    result["vmhwm_mb"] = vmhwm_mb()
    print(json.dumps(result))


# --------------------------------------------------------------------------- parent side


def machine() -> dict:
    cpu = next((ln.split(":", 1)[1].strip() for ln in Path("/proc/cpuinfo").read_text()
                .splitlines() if ln.startswith("model name")), platform.processor())  # fmt: skip
    mem = next(ln for ln in Path("/proc/meminfo").read_text().splitlines() if "MemTotal" in ln)
    versions = {}
    for pkg in ("numpy", "shapely", "pyclipper", "Pillow", "numpy-stl", "lipro"):
        try:
            versions[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            versions[pkg] = "not installed"
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "ram_gib": round(int(mem.split()[1]) / 2**20, 1),
        "python": platform.python_version(),
        "os": platform.platform(),
        "versions": versions,
        "loadavg_start": os.getloadavg(),
        "date": dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "commit": _commit(),
    }


def _commit() -> str:
    """The checkout's commit (short hash, "+" if it has uncommitted changes), or "unknown"."""
    try:
        git = ["git", "-C", str(ROOT)]
        rev = subprocess.run([*git, "rev-parse", "--short", "HEAD"], capture_output=True,
                             text=True, check=True).stdout.strip()  # fmt: skip
        dirty = subprocess.run([*git, "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True).stdout.strip()  # fmt: skip
        return rev + ("+" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def export_stl(path: Path, params: dict | None, out: Path) -> int:
    """Merge the model's union components into one STL (overlapping shells); return triangles."""
    import numpy as np

    from lipro_core.geometry.mesh import Mesh
    from lipro_core.model import load

    meshes = [c.mesh for c in load(path, params or None).components if c.op == 1]
    offsets = np.cumsum([0] + [len(m.vertices) for m in meshes])
    faces = [m.faces + o for m, o in zip(meshes, offsets[:-1], strict=True)]
    merged = Mesh(np.vstack([m.vertices for m in meshes]), np.vstack(faces))
    merged.save_stl(out)
    return len(merged.faces)


class Bench:
    """Collects runs: ``rec[key] = {"kind", "runs": [...], "errors": [...]}``."""

    def __init__(self, work: Path, verbose: bool = True):
        self.work = work
        self.rec: dict[str, dict] = {}
        self.verbose = verbose
        self.facts: dict[str, dict] = {}  # what a group made (e.g. the large STLs' sizes)

    def _store(self, key: str, kind: str, run: dict | None, error: str | None) -> None:
        r = self.rec.setdefault(key, {"kind": kind, "runs": [], "errors": []})
        if run is not None:
            r["runs"].append(run)
        if error:
            r["errors"].append(error)
        if self.verbose:
            brief = (
                error
                or ", ".join(f"{k}={v:.3g}" for k, v in run.items() if isinstance(v, float))[:150]
            )
            print(f"  {key:28s} {brief}", flush=True)

    def lipro(self, key: str, stage: str, spec: dict, pin: bool = False) -> None:
        """One LIPRO stage in a child process; ``pin``: on CPU 0 only (``taskset -c 0``)."""
        cmd = [*(PIN if pin else ()), sys.executable, str(Path(__file__).resolve()),
               "--stage", stage, "--spec", json.dumps(spec)]  # fmt: skip
        m = peers.measure(cmd, cwd=str(self.work))
        if m.rc != 0:
            lines = [ln for ln in m.stderr.strip().splitlines() if ln.strip()]
            self._store(key, "lipro", None, lines[-1] if lines else f"exit code {m.rc}")
            return
        run = json.loads(m.stdout.strip().splitlines()[-1])
        run["wall_s"], run["cpu_s"] = m.wall, m.cpu
        run["rss_mb"] = max(m.rss_mb, run.get("vmhwm_mb", 0.0))
        run["tree_pss_mb"], run["tree_rss_mb"] = m.tree_pss_mb, m.tree_rss_mb
        self._store(key, "lipro", run, None)

    def peer(self, key: str, cmd: list[str], out: Path, env: dict | None = None) -> None:
        out.unlink(missing_ok=True)
        m = peers.measure(cmd, env=env, cwd=str(self.work))
        if m.rc != 0 or not out.exists():
            text = (m.stderr + m.stdout).strip().splitlines()
            self._store(key, "peer", None, f"exit {m.rc}: {text[-1] if text else ''}")
            return
        run = {"wall_s": m.wall, "cpu_s": m.cpu, "rss_mb": m.rss_mb, "bytes": out.stat().st_size,
               "tree_pss_mb": m.tree_pss_mb, "tree_rss_mb": m.tree_rss_mb}  # fmt: skip
        if out.suffix == ".gcode":
            run["layers"] = peers.gcode_layers(out)
        elif out.suffix == ".sl1":
            run["layers"] = peers.sl1_layers(out)
        self._store(key, "peer", run, None)

    def medians(self) -> dict:
        out = {}
        for key, r in self.rec.items():
            med = {}
            for k in r["runs"][0] if r["runs"] else ():
                vals = [run[k] for run in r["runs"] if isinstance(run.get(k), (int, float))]
                med[k] = statistics.median(vals) if vals else r["runs"][0][k]
            out[key] = {"kind": r["kind"], "n": len(r["runs"]), "median": med,
                        "errors": sorted(set(r["errors"]))}  # fmt: skip
        return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5, help="LIPRO runs per stage (default 5)")
    ap.add_argument("--peer-runs", type=int, default=3, help="runs of each peer (default 3)")
    ap.add_argument("--quick", action="store_true", help="one run of everything")
    ap.add_argument("--no-peers", action="store_true")
    ap.add_argument("--only", default=",".join(GROUPS), help=f"comma list of {GROUPS}")
    ap.add_argument("--out", default=str(HERE), help="folder for results.md/.json")
    ap.add_argument("--stage", help=argparse.SUPPRESS)
    ap.add_argument("--spec", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.stage:
        return child(args.stage, json.loads(args.spec))
    if args.quick:
        args.runs = args.peer_runs = 1
    groups = [g for g in args.only.split(",") if g]
    bad = sorted(set(groups) - set(GROUPS))
    if bad:
        ap.error(f"--only: unknown group(s) {', '.join(bad)}; valid: {', '.join(GROUPS)}")
    with tempfile.TemporaryDirectory(prefix="lipro-bench-") as tmp:
        work = Path(tmp)
        info = machine()
        cura, why_cura = (None, "--no-peers") if args.no_peers else peers.find_cura()
        prusa, why_prusa = (None, "--no-peers") if args.no_peers else peers.find_prusa()
        info["peers"] = {
            "CuraEngine": cura.version if cura else f"not run: {why_cura}",
            "PrusaSlicer": prusa.version if prusa else f"not run: {why_prusa}",
        }
        stl, stl50 = work / "impeller.stl", work / "impeller50.stl"
        info["stl_triangles"] = export_stl(IMPELLER, None, stl)
        info["p3d_triangles"] = _tri(load_model(str(IMPELLER)))
        info["stl50_triangles"] = export_stl(IMPELLER, SMALL, stl50)
        b = Bench(work)
        t0 = time.perf_counter()
        run_groups(b, groups, args, work, stl, stl50, cura, prusa)
        info["bench_wall_s"] = round(time.perf_counter() - t0, 1)
        info["made"] = b.facts
        res = {"machine": info, "settings": settings_text(), "results": b.medians(),
               "runs": b.rec}  # fmt: skip
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(res, indent=1, default=str) + "\n")
    text = markdown(res)
    (out / "results.md").write_text(text)
    if out == HERE and set(groups) == set(GROUPS):
        write_docs(DOCS, text)
        print(f"updated the results in {DOCS}")
    print(f"wrote {out / 'results.md'} and {out / 'results.json'} "
          f"({info['bench_wall_s']:.0f} s)")  # fmt: skip


DOCS = ROOT / "docs" / "benchmarks.md"
#: docs/benchmarks.md's results lie between these two lines; a full run rewrites them.
DOCS_BEGIN = "<!-- results: written by `make bench` (bench/run.py); edits here are lost -->"
DOCS_END = "<!-- end of results -->"


def write_docs(path: Path, results_md: str) -> None:
    """Put results.md, its headings one level down and without its title, into ``path``."""
    body = results_md.split("\n", 1)[1].strip()
    body = "\n".join("#" + ln if ln.startswith("## ") else ln for ln in body.splitlines())
    doc = path.read_text()
    head, rest = doc.split(DOCS_BEGIN, 1)
    tail = rest.split(DOCS_END, 1)[1]
    path.write_text(f"{head}{DOCS_BEGIN}\n\n{body}\n\n{DOCS_END}{tail}")


def settings_text() -> dict:
    import bench_bigstl  # here, not at the top: a stage's child would import it too

    return {
        "fff": f"profile {FFF_PROFILE} + {' '.join(FFF_SET)} (peers: {peers.FFF})",
        "dlp": f"impeller -D diameter={SMALL['diameter']:g} -D height={SMALL['height']:g}, "
        "0.05 mm layers; SL1: profile prusa-sl1 (2560x1440, antialias 4); "
        "PrusaSlicer: SL1 display, 0.05 mm, no supports, no pad",
        "bigstl": f"profile ultimaker2go + {' '.join(bench_bigstl.SETTINGS)}",
    }


# --------------------------------------------------------------------------- report


def _f(v, scale: float = 1.0, digits: int = 2) -> str:
    return "–" if not isinstance(v, (int, float)) else f"{v * scale:.{digits}f}"


def _ratio(a, b) -> str:
    ok = all(isinstance(v, (int, float)) for v in (a, b)) and b
    return f"{a / b:.2f}" if ok else "–"


def aims(r: dict) -> list[str]:
    """Every aim the issues state (3, 5, 6 and 20), against this run's medians ``r``."""

    def med(key: str) -> dict:
        return r.get(key, {}).get("median", {})

    def ratio(a: str, b: str, q: str) -> float | None:
        x, y = med(a).get(q), med(b).get(q)
        return x / y if x and y else None

    def scaled(label: str) -> float | None:
        a, b = _per_crossing(med(f"scale {label}")), _per_crossing(med("scale x1"))
        return a / b if a and b else None

    sp, fp = med("slice p3d"), med("fff p3d")
    full = fp.get("load_s", 0) + fp["plan_gcode_s"] if fp else None
    ia, pi = med("interactive"), med("pi interactive")
    big = [k for k in r if k.startswith("big ") and not k.endswith("CuraEngine")]
    # (label, this run, aim, scale for printing, unit); every aim is "at most" but the last
    rows = [
        ("slicing per layer, median (issue 3)", sp.get("layer_median_s"), 5e-3, 1e3, "ms"),
        ("first Section after the load (issue 3)", sp.get("first_s"), 50e-3, 1e3, "ms"),
        ("FFF: load + all G-code (issue 5)", full, 3.0, 1, "s"),
        ("FFF: first layer's G-code from the start (issue 5)",
         fp.get("first_layer_from_start_s"), 0.3, 1, "s"),
        ("FFF: peak memory, PSS of the process tree (issue 5)",
         fp.get("tree_pss_mb", fp.get("rss_mb")), 120, 1, "MiB"),
        *((f"DLP raster per layer, {c} (issue 6)", med(f"raster {c}").get("layer_median_s"),
           15e-3, 1e3, "ms") for c in RASTER_CASES),
        *((f"SL1 export, {m}: wall / PrusaSlicer's (issue 20)",
           ratio(f"sl1 {m}", "sl1 PrusaSlicer", "wall_s"), 0.5, 1, "×") for m in ("p3d", "stl")),
        *((f"G-code, {m}: {q} time / CuraEngine's (issue 20)",
           ratio(f"fff {m}", "fff CuraEngine", key), aim, 1, "×")
          for m in ("p3d", "stl")
          for q, key, aim in (("wall", "wall_s", 0.33), ("CPU", "cpu_s", 0.6))),
        *((f"{key[4:]} to G-code: {label} / CuraEngine's (issue 20)",
           ratio(key, f"{key} CuraEngine", q), aim, 1, "×")
          for key in big for label, q, aim in (("wall", "wall_s", 1.0),
                                               ("peak PSS", "tree_pss_mb", 1.5))),
        *((f"{who}{name} (issues 17, 20)", x.get(name), *x["aims"][name][:1], 1,
           x["aims"][name][1]) for who, x in (("", ia), ("one core: ", pi))
          for name in x.get("aims", {}) if x["aims"][name][0]),
        *((f"slicing time per crossing, {label} / 1× (issue 20: time ∝ crossings)",
           scaled(label), 1.1, 1, "×") for label in ("tri x16", "layers x4")),
    ]  # fmt: skip
    out = ["", "## Aims from the issues", "", "| aim | this run | aim | met |", "|---|---|---|---|"]
    for label, got, aim, k, unit in rows:
        met = "–" if got is None else ("yes" if got <= aim else "no")
        out.append(f"| {label} | {_f(got, k, 2)} {unit} | ≤ {aim * k:g} {unit} | {met} |")
    head = med("pi fff p3d").get("headroom_min")
    met = "–" if head is None else ("yes" if head >= 100 else "no")
    out.append(f"| one core: the tightest layer's print time / its planning (issue 20) | "
               f"{_f(head, 1, 0)} × | ≥ 100 × | {met} |")  # fmt: skip
    return out


def _per_crossing(x: dict) -> float | None:
    """CPU seconds of slicing per triangle-layer crossing of a scaling run, or None."""
    t = x.get("total_cpu_s", x.get("total_s"))
    return t / x["crossings"] if t and x.get("crossings") else None


def markdown(res: dict) -> str:
    """results.md: machine, per-stage table, peers with ratios, raster, scaling, Pi budget."""
    m, r = res["machine"], res["results"]

    def med(key: str) -> dict:
        return r.get(key, {}).get("median", {})

    def n(key: str) -> str:
        return str(r.get(key, {}).get("n", 0))

    v = m["versions"]
    out = [
        "# LIPRO benchmark results",
        "",
        f"Generated by `python bench/run.py` at commit {m.get('commit', 'unknown')} on "
        f"{m['date']} in {m['bench_wall_s']:.0f} s. "
        "Every figure is the median of n runs, each in a fresh process; LIPRO and peer runs "
        "alternate. The machine was shared with other work (load average "
        f"{m['loadavg_start'][0]:.1f} at the start), so compare the ratios and CPU times "
        "rather than absolute wall times.",
        "",
        "| machine | |",
        "|---|---|",
        f"| CPU | {m['cpu']}, {m['cores']} cores |",
        f"| RAM | {m['ram_gib']} GiB |",
        f"| OS | {m['os']} |",
        f"| Python | {m['python']} |",
        f"| numpy / shapely / pyclipper / Pillow | {v['numpy']} / {v['shapely']} / "
        f"{v['pyclipper']} / {v['Pillow']} |",
        f"| CuraEngine | {m['peers']['CuraEngine']} |",
        f"| PrusaSlicer | {m['peers']['PrusaSlicer']} |",
        "",
        f"Model: examples/impeller.p3d ({m['p3d_triangles']} triangles, "
        f"14 components: hub, 12 blades, minus the bore) and impeller.stl, its union "
        f"components merged into one STL ({m['stl_triangles']} triangles, overlapping shells, "
        "no bore: a difference needs a 3D Boolean to live in an STL). LIPRO slices the "
        "overlapping shells with the non-zero rule; CuraEngine gets `meshfix_union_all=true`, "
        "PrusaSlicer unions the shells of one object itself.",
        "",
        f"FFF settings: {res['settings']['fff']}.",
        "",
        f"DLP/SLA: {res['settings']['dlp']}.",
        "",
        "## LIPRO per stage",
        "",
        "| stage | impeller.p3d | impeller.stl |",
        "|---|---|---|",
    ]
    lp, ls = med("load p3d"), med("load stl")
    sw = med("sweeps p3d")
    sp, ss = med("slice p3d"), med("slice stl")
    fp, fs = med("fff p3d"), med("fff stl")
    rows = [
        ("model load, s", lp.get("time_s"), ls.get("time_s"), 1, 3),
        ("sweeps (3 sweep calls), ms", sw.get("sweeps_s"), None, 1e3, 1),
        ("whole P3D script, ms", sw.get("script_s"), None, 1e3, 1),
        ("all-layer slicing, s", sp.get("total_s"), ss.get("total_s"), 1, 2),
        ("first Section (index + layer 0), ms", sp.get("first_s"), ss.get("first_s"), 1e3, 1),
        (
            "slicing per layer, median, ms",
            sp.get("layer_median_s"),
            ss.get("layer_median_s"),
            1e3,
            2,
        ),
        ("slicing per layer, worst, ms", sp.get("layer_worst_s"), ss.get("layer_worst_s"), 1e3, 1),
        (
            "FFF planning + G-code, all layers, s",
            fp.get("plan_gcode_s"),
            fs.get("plan_gcode_s"),
            1,
            2,
        ),
        (
            "first layer's G-code after the load, ms",
            fp.get("first_layer_s"),
            fs.get("first_layer_s"),
            1e3,
            0,
        ),
        (
            "first layer's G-code from process start, ms",
            fp.get("first_layer_from_start_s"),
            fs.get("first_layer_from_start_s"),
            1e3,
            0,
        ),
        (
            "FFF wait per layer in the caller, median, ms",
            fp.get("layer_median_s"),
            fs.get("layer_median_s"),
            1e3,
            1,
        ),
        (
            "FFF wait per layer in the caller, worst, ms",
            fp.get("layer_worst_s"),
            fs.get("layer_worst_s"),
            1e3,
            0,
        ),
        ("FFF whole process (load + plan + write), s", fp.get("wall_s"), fs.get("wall_s"), 1, 2),
    ]
    for label, a, b, k, d in rows:
        out.append(f"| {label} | {_f(a, k, d)} | {_f(b, k, d)} |")
    out.append(f"| layers / G-code lines | {fp.get('layers', '–')} / {fp.get('gcode_lines', '–')}"
               f" | {fs.get('layers', '–')} / {fs.get('gcode_lines', '–')} |")  # fmt: skip
    out += ["", "FFF runs with the profile's `workers` (default 2: this process and one worker "
            "process). A wait per layer is the time the caller spends getting one layer and "
            "writing it: a layer a worker planned arrives ready, while a wait in which the "
            "caller plans a task itself covers several layers. The cost of one layer is the "
            "scaling table's FFF column (workers=1)."]  # fmt: skip
    out += ["", "Peak memory (MiB) of each run: the largest process (`wait4`), and the sums of "
            "PSS (physical memory, shared pages split) and RSS (shared pages counted in every "
            "process) over the process tree, sampled every 20 ms:", "",
            "| run | n | largest process RSS | tree PSS | tree RSS |",
            "|---|---|---|---|---|"]  # fmt: skip
    for key in r:
        x = med(key)
        if r[key]["kind"] == "lipro" and "rss_mb" in x:
            mem = [_f(x.get(q), 1, 0) for q in ("rss_mb", "tree_pss_mb", "tree_rss_mb")]
            out.append(f"| {key} | {n(key)} | " + " | ".join(mem) + " |")
    out += ["", "## Against the peers (the same STL at the same settings)", ""]
    out += ["| run | n | wall, s | CPU, s | peak RSS of the tree, MiB | layers | LIPRO/peer wall | "
            "LIPRO/peer CPU | LIPRO/peer RSS |", "|---" * 9 + "|"]  # fmt: skip
    for lipro_key, peer_keys in (("fff stl", ("fff CuraEngine", "fff PrusaSlicer")),
                                 ("sl1 stl", ("sl1 PrusaSlicer",))):  # fmt: skip
        a = med(lipro_key)
        for key in (lipro_key, lipro_key.replace("stl", "p3d"), *peer_keys):
            x = med(key)
            if not x:
                continue
            qs = ("wall_s", "cpu_s", "tree_rss_mb")
            mine = r[key]["kind"] == "lipro"
            ratios = ["", "", ""] if mine else [_ratio(a.get(q), x.get(q)) for q in qs]
            out.append(f"| {key} | {n(key)} | {_f(x.get('wall_s'))} | {_f(x.get('cpu_s'))} | "
                       f"{_f(x.get('tree_rss_mb'), 1, 0)} | {x.get('layers', '–')} | "
                       + " | ".join(ratios) + " |")  # fmt: skip
    out += ["", "Wall and CPU are of the whole process (start-up, STL load, slicing, output "
            "file). The peers use threads, so their CPU time can exceed their wall time; LIPRO "
            "uses processes (the `workers` setting), whose RSS sum counts each shared library "
            "once per process (an upper bound; its PSS is in the table above). "
            "Ratios below 1 mean LIPRO is faster or smaller.", ""]  # fmt: skip
    out += ["## DLP raster per layer and SL1 export", "",
            "| case | layers (sampled) | per layer median, ms | worst, ms | peak RSS, MiB |",
            "|---|---|---|---|---|"]  # fmt: skip
    for case in RASTER_CASES:
        x = med(f"raster {case}")
        if x:
            out.append(f"| {case} ({x.get('what')}) | {x.get('layers')} ({x.get('sampled')}) | "
                       f"{_f(x.get('layer_median_s'), 1e3)} | {_f(x.get('layer_worst_s'), 1e3)}"
                       f" | {_f(x.get('rss_mb'), 1, 0)} |")  # fmt: skip
    for key in ("sl1 p3d", "sl1 stl"):
        x = med(key)
        if x:
            out.append(f"| SL1 export {key[4:]}, whole process: {_f(x.get('wall_s'))} s "
                       f"(in-process {_f(x.get('total_s'))} s) | {x.get('layers')} | | | "
                       f"{_f(x.get('rss_mb'), 1, 0)} |")  # fmt: skip
    big = [k for k in r if k.startswith("big ") and not k.endswith("CuraEngine")]
    if big:
        out += ["", "## Large STLs to G-code", "",
                f"{res['settings'].get('bigstl', '')}; CuraEngine at the same settings. Whole "
                "processes, medians of alternating runs; memory is the peak of the process "
                "tree's summed PSS (LIPRO plans in two processes, CuraEngine in one with "
                "threads).", "",
                "| STL | faces | MB | run | n | wall, s | CPU, s | peak PSS, MiB | "
                "LIPRO/CuraEngine wall | CPU | PSS |", "|---" * 11 + "|"]  # fmt: skip
        for key in big:
            made = m.get("made", {}).get(key, {})
            a = med(key)
            for run_key in (key, f"{key} CuraEngine"):
                x = med(run_key)
                if not x:
                    continue
                qs = ("wall_s", "cpu_s", "tree_pss_mb")
                ratios = (
                    ["", "", ""] if run_key == key else [_ratio(a.get(q), x.get(q)) for q in qs]
                )
                who = "LIPRO" if run_key == key else "CuraEngine"
                cols = [key[4:], made.get("faces", "–"), _f(made.get("mb"), 1, 1), who,
                        n(run_key), _f(x.get("wall_s")), _f(x.get("cpu_s")),
                        _f(x.get("tree_pss_mb"), 1, 0), *ratios]  # fmt: skip
                out.append("| " + " | ".join(map(str, cols)) + " |")
    ia, pi = med("interactive"), med("pi interactive")
    if ia or pi:
        out += ["", "## Interactive previews (the workshop)", "",
                "`bench/bench_workshop.py --all` in a child process: its in-process stages "
                "(a mask change of the impeller in the script's kept child, one layer's FFF "
                "plan), then a real `lipro serve` and, when installed, Chromium (mask change "
                "to the 3D preview ready, slider to the layer drawn, page load, assets). Each "
                "figure is the median of the script's own runs, then the median of n such "
                "processes. One core: `--stages --pinned` under `taskset -c 0`, workers=1.",
                "", "| figure | 2 cores | one core | aim |", "|---|---|---|---|"]  # fmt: skip
        aims_of = {**pi.get("aims", {}), **ia.get("aims", {})}
        for name, (limit, unit) in aims_of.items():
            bound = f"≤ {limit:g} {unit}" if limit else ""
            out.append(f"| {name} | {_f(ia.get(name), 1, 1)} | {_f(pi.get(name), 1, 1)} | "
                       f"{bound} |")  # fmt: skip
    pf, ps = med("pi fff p3d"), med("pi sl1 p3d")
    if pf or ps:
        f2, s2 = med("fff p3d"), med("sl1 p3d")
        out += ["", "## One core (a Raspberry Pi's budget)", "",
                "The same jobs pinned to CPU 0 (`taskset -c 0`), FFF with `workers=1`; beside "
                "them the 2-core runs of this report.", "",
                "| job | one core: wall, s | CPU, s | 2 cores: wall, s | one core / 2 cores |",
                "|---|---|---|---|---|"]  # fmt: skip
        for label, x, y in (("FFF impeller.p3d, whole process", pf, f2),
                            ("SL1 impeller.p3d, whole process", ps, s2)):  # fmt: skip
            if x:
                out.append(
                    f"| {label} | {_f(x.get('wall_s'))} | {_f(x.get('cpu_s'))} | "
                    f"{_f(y.get('wall_s'))} | {_ratio(x.get('wall_s'), y.get('wall_s'))} |"
                )
        if pf:
            out += ["", f"One core, FFF: the tightest layer (layer {pf.get('headroom_min_layer')})"
                    f" prints {_f(pf.get('headroom_min'), 1, 0)}× longer than it takes to plan; "
                    f"the longest wait, layer {pf.get('worst_layer')}, is "
                    f"{_f(pf.get('layer_worst_s'), 1e3, 0)} ms for "
                    f"{_f(pf.get('worst_layer_print_s'), 1, 1)} s of printing."]  # fmt: skip
    out += ["", "## Scaling (all-layer slicing of impeller.p3d)", "",
            "Triangles are multiplied by splitting each into 4 at its edge midpoints (the shape "
            "is unchanged); layers by thinner layers. A crossing is one triangle whose z-range "
            "holds one layer's cut plane; the slicer's z-index means only those are touched. "
            "Slicing times are CPU seconds of the slicing alone (robust on a shared machine). "
            f"FFF per layer: median over the layers between z = {SCALE_WINDOW[0]:g} and "
            f"{SCALE_WINDOW[1]:g} mm (planning + G-code text).",
            "", "| variant | triangles | layers | crossings | slicing, CPU s | µs per crossing | "
            "time × | triangles × | crossings × | FFF per layer, ms |",
            "|---" * 10 + "|"]  # fmt: skip
    base = med("scale x1")
    for label in ("x1", "tri x4", "tri x16", "layers x2", "layers x4"):
        x = med(f"scale {label}")
        if not x:
            continue
        t, t1 = x.get("total_cpu_s", x["total_s"]), base.get("total_cpu_s", base.get("total_s"))
        per = _per_crossing(x) * 1e6 if _per_crossing(x) else None
        out.append(f"| {label} | {x['triangles']} | {x['layers']} | {x['crossings']} | "
                   f"{_f(t)} | {_f(per)} | {_ratio(t, t1)}"
                   f" | {_ratio(x['triangles'], base.get('triangles'))} | "
                   f"{_ratio(x['crossings'], base.get('crossings'))} | "
                   f"{_f(med(f'scale fff {label}').get('layer_median_s'), 1e3, 1)} |")  # fmt: skip
    out += aims(r)
    out += ["", "## Raspberry Pi budget (FFF, impeller.p3d)", ""]
    fff_runs = sorted(
        res["runs"].get("fff p3d", {}).get("runs", []), key=lambda x: x["headroom_min"]
    )
    if fff_runs:
        fp = fff_runs[len(fff_runs) // 2]  # the run with the median headroom, all its figures
        out.append(f"From the run with the median headroom of {len(fff_runs)}:")
        out.append("")
        out += [
            f"The longest wait for a layer is for layer {fp['worst_layer']}: "
            f"{_f(fp['layer_worst_s'], 1e3, 0)} ms here, while the printer needs "
            f"{_f(fp['worst_layer_print_s'], 1, 1)} s to print it (LayerPlan.time, the G-code "
            f"time estimate): headroom {_f(fp['headroom_worst_layer'], 1, 0)}×. The tightest "
            f"layer (least print time per wait) is layer {fp['headroom_min_layer']} "
            f"with headroom {_f(fp['headroom_min'], 1, 0)}×. Whole job: "
            f"{_f(fp['plan_gcode_s'], 1, 1)} s (wall) of planning for "
            f"{_f(fp['print_time_s'] / 3600, 1, 1)} h of printing. A Raspberry Pi keeps up "
            "while it is less than the headroom times slower than this machine (not measured "
            "here).",
        ]
    else:
        out.append("Not measured (the FFF stage did not run).")
    failed = [(k, e) for k, x in r.items() for e in x["errors"]]
    failed += [(k, v) for k, v in m["peers"].items() if v.startswith("not run")]
    out += ["", "## What did not run", ""]
    out += [f"- {k}: {e}" for k, e in failed] or ["Everything ran."]
    return "\n".join(out) + "\n"


def _write_sphere(name: str, path: Path) -> int:
    """bench_bigstl's sphere ``name`` as an STL at ``path``, written by a child process (a
    forked child's ``wait4`` peak RSS counts the parent's memory, so the parent stays small);
    its face count."""
    code = (f"import bench_bigstl as b; from pathlib import Path; "
            f"print(b.write_stl(b.SPHERES[{name!r}](), Path({str(path)!r})))")  # fmt: skip
    done = subprocess.run([sys.executable, "-c", code], cwd=HERE, check=True,
                          capture_output=True, text=True)  # fmt: skip
    return int(done.stdout.split()[-1])


def run_groups(b: Bench, groups, args, work: Path, stl: Path, stl50: Path, cura, prusa) -> None:
    p3d = str(IMPELLER)
    models = {"p3d": (p3d, None), "stl": (str(stl), None)}
    if "load" in groups:
        print("load + sweeps", flush=True)
        for _ in range(args.runs):
            for name, (path, params) in models.items():
                b.lipro(f"load {name}", "load", {"model": path, "params": params})
            b.lipro("sweeps p3d", "sweeps", {"model": p3d})
    if "slice" in groups:
        print("slicing, 0.1 mm", flush=True)
        for _ in range(args.runs):
            for name, (path, params) in models.items():
                b.lipro(f"slice {name}", "slice", {"model": path, "params": params})
    if "fff" in groups:
        print("FFF G-code (LIPRO, CuraEngine, PrusaSlicer alternating)", flush=True)
        for r in range(max(args.runs, args.peer_runs)):
            if r < args.runs:
                for name, (path, params) in models.items():
                    spec = {"model": path, "params": params, "output": str(work / "l.gcode")}
                    b.lipro(f"fff {name}", "fff", spec)
            if r < args.peer_runs and cura:
                out = work / "cura.gcode"
                b.peer("fff CuraEngine", peers.cura_fff(cura, stl, out), out, peers.cura_env(cura))
            if r < args.peer_runs and prusa:
                out = work / "prusa.gcode"
                b.peer("fff PrusaSlicer", peers.prusa_fff(prusa, stl, out), out)
    if "raster" in groups:
        print("DLP raster per layer", flush=True)
        for _ in range(args.runs):
            for case in RASTER_CASES:
                b.lipro(f"raster {case}", "raster", {"model": p3d, "params": SMALL, "case": case})
    if "sl1" in groups:
        print("SL1 export (LIPRO, PrusaSlicer alternating)", flush=True)
        for r in range(max(min(args.runs, 3), args.peer_runs)):
            if r < min(args.runs, 3):
                for name, path, params in (("p3d", p3d, SMALL), ("stl", str(stl50), None)):
                    spec = {"model": path, "params": params, "output": str(work / "l.sl1")}
                    b.lipro(f"sl1 {name}", "sl1", spec)
            if r < args.peer_runs and prusa:
                out = work / "prusa.sl1"
                b.peer("sl1 PrusaSlicer", peers.prusa_sla(prusa, stl50, out), out)
    if "bigstl" in groups:
        print("large STLs to G-code (LIPRO, CuraEngine alternating)", flush=True)
        import bench_bigstl

        for name in bench_bigstl.SPHERES:
            path = work / "big.stl"
            faces = _write_sphere(name, path)
            key = f"big {name} sphere, {faces / 1e6:.2f} M faces"
            b.facts[key] = {"faces": faces, "mb": path.stat().st_size / 1e6}
            spec = {
                "model": str(path),
                "set": bench_bigstl.SETTINGS,
                "output": str(work / "big.gcode"),
            }
            for r in range(max(min(args.runs, 3), args.peer_runs)):
                if r < min(args.runs, 3):
                    b.lipro(key, "fff", spec)
                if r < args.peer_runs and cura:
                    out = work / "cura.gcode"
                    cmd = peers.cura_fff(cura, path, out, 0.2)
                    b.peer(f"{key} CuraEngine", cmd, out, peers.cura_env(cura))
            path.unlink()
    if "interactive" in groups:
        print("interactive previews (the workshop's stages, in-process)", flush=True)
        for _ in range(min(args.runs, 3)):
            b.lipro("interactive", "interactive", {"args": ["--all"]})
    if "pi" in groups:
        print("one core: taskset -c 0, workers=1", flush=True)
        for _ in range(min(args.runs, 3)):
            b.lipro("pi fff p3d", "fff", {"model": p3d, "set": [*FFF_SET, "workers=1"],
                                          "output": str(work / "l.gcode")}, pin=True)  # fmt: skip
            b.lipro("pi sl1 p3d", "sl1", {"model": p3d, "params": SMALL,
                                          "output": str(work / "l.sl1")}, pin=True)  # fmt: skip
            b.lipro("pi interactive", "interactive", {"args": ["--stages", "--pinned"]}, pin=True)
    if "scaling" in groups:
        print("scaling: triangles x1/x4/x16, layers x2/x4", flush=True)
        cases = [("x1", 0, 0.1), ("tri x4", 1, 0.1), ("tri x16", 2, 0.1),
                 ("layers x2", 0, 0.05), ("layers x4", 0, 0.025)]  # fmt: skip
        for _ in range(min(args.runs, 3)):
            for label, sub, lh in cases:
                spec = {"model": p3d, "subdiv": sub, "layer_height": lh,
                        "first_layer_height": 2 * lh}  # fmt: skip
                b.lipro(f"scale {label}", "slice", spec)
                spec["window"] = SCALE_WINDOW
                b.lipro(f"scale fff {label}", "fffwindow", spec)


if __name__ == "__main__":
    main()
