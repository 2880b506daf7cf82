"""Benchmark the fff technology on an impeller (paper Table 2: 0.1 mm, 5 shells, 30 %).

Uses a numpy-built stand-in of about 14k triangles (a lofted hub, 12 twisted
blades, a central bore), or ``--model PATH`` (a .p3d/.stl, placed on the bed).
Prints medians of several runs: time to the first layer's G-code, the full
G-code, slicing alone, the layers' features alone (``planner.layer_features`` on sections
cut before: the per-layer planning without ordering or G-code), the median per layer,
and the job's estimates.

    python bench/bench_fff.py [--runs 3] [--profile ultimaker2go] [--workers 2]

CPU counts the whole process tree (worker processes included); memory is the peak sum
of PSS (physical memory) and of RSS over the tree, sampled every 20 ms.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
import meshes  # noqa: E402

sys.path.insert(0, str(ROOT / "bench"))
from peers import TreeMemory  # noqa: E402

from lipro_core import plugins, profiles  # noqa: E402
from lipro_core.geometry.mesh import Mesh  # noqa: E402
from lipro_core.model import Component, Model  # noqa: E402


def _moved(mesh: Mesh, dx: float, dy: float) -> Mesh:
    return Mesh(mesh.vertices + [dx, dy, 0.0], mesh.faces)


def stand_in(cx: float = 60.0, cy: float = 60.0) -> Model:
    zs = np.linspace(0.0, 40.0, 21)
    radii = 12.0 + 26.0 * (1 - zs / 40.0) ** 2
    hub = meshes.loft([meshes.ngon(r, 100) for r in radii], zs)
    t = np.linspace(12.0, 37.0, 12)
    blade_ring = np.vstack([np.c_[t, np.full(12, -0.8)], np.c_[t[::-1], np.full(12, 0.8)]])
    blade = meshes.twisted(blade_ring, 30.0, 40.0, 15)
    comps = [Component(_moved(hub, cx, cy))]
    for i in range(12):
        a = np.radians(30.0 * i)
        rot = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
        comps.append(Component(_moved(Mesh(blade.vertices @ rot.T, blade.faces), cx, cy)))
    bore = meshes.cylinder(4.5, 42.0, n=100, center=(cx, cy), z0=-1.0)
    comps.append(Component(bore, op=-1))
    return Model(tuple(comps))


def _tree_cpu() -> float:
    """User + system CPU of this process and its finished children (the workers)."""
    me, kids = (
        resource.getrusage(resource.RUSAGE_SELF),
        resource.getrusage(resource.RUSAGE_CHILDREN),
    )
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def load_model(path: str | None, settings) -> Model:
    if path is None:
        return stand_in()
    from lipro_core import model as model_mod

    m = model_mod.load(path)
    lo, hi = m.bounds
    bx, by = settings["bed_size"]
    return m.translated(bx / 2 - (lo[0] + hi[0]) / 2, by / 2 - (lo[1] + hi[1]) / 2, -lo[2])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--profile", default="ultimaker2go")
    ap.add_argument("--model", default=None, help="a .p3d or .stl instead of the stand-in")
    ap.add_argument("--workers", type=int, default=2, help="the workers setting (0 = auto)")
    args = ap.parse_args()
    fff = plugins.technology("fff")
    s = profiles.resolve(
        fff,
        args.profile,
        ["layer_height=0.1", "perimeters=5", "infill_density=30", f"workers={args.workers}"],
    )
    model = load_model(args.model, s)
    n_tri = sum(len(c.mesh.faces) for c in model.components)
    first, total, per_layer, cpu = [], [], [], []
    tree = TreeMemory(os.getpid())
    tree.start()
    for _ in range(args.runs):
        c0 = _tree_cpu()
        t0 = time.perf_counter()
        times, lines, est, mat = [], 0, 0.0, 0.0
        a = t0
        for k, plan in enumerate(fff.start(model, s).plan()):
            b = time.perf_counter()
            if k == 0:
                first.append(b - t0)
            times.append(b - a)
            a = b
            lines += len(plan.gcode)
            est += plan.time
            mat += plan.material
        total.append(time.perf_counter() - t0)
        cpu.append(_tree_cpu() - c0)
        per_layer.append(statistics.median(times))
    slicing = []
    for _ in range(args.runs):  # the slicer alone, to tell slicing from planning
        from lipro_core.slicing import Slicer

        c0 = time.process_time()
        for _section in Slicer(model, s["layer_height"], s["first_layer_height"]):
            pass
        slicing.append(time.process_time() - c0)
    features = []
    for _ in range(args.runs):  # the layers' features alone: sections cut first, no G-code
        from lipro_fff.planner import layer_features

        slicer = fff.start(model, s).slicer
        slicer.cache_size = len(slicer)
        for k in range(len(slicer)):
            slicer.section(k)
        c0 = time.process_time()
        for _work in layer_features(slicer, s, range(len(slicer)), fff):
            pass
        features.append(time.process_time() - c0)
    tracemalloc.start()
    for _ in fff.start(model, s).plan(range(0, 60)):
        pass
    peak = tracemalloc.get_traced_memory()[1] / 1e6
    tracemalloc.stop()
    fa = np.pi * (s["filament_diameter"] / 2) ** 2
    print(f"model: {n_tri} triangles, {len(times)} layers, {lines} G-code lines")
    print(f"first layer G-code: {statistics.median(first) * 1e3:.0f} ms (median of {args.runs})")
    print(
        f"full G-code:        {statistics.median(total):.2f} s "
        f"(CPU {statistics.median(cpu):.2f} s; wall time suffers on a busy machine)"
    )
    print(
        f"of which slicing:   CPU {statistics.median(slicing):.2f} s; planning + G-code "
        f"CPU {statistics.median(cpu) - statistics.median(slicing):.2f} s"
    )
    print(
        f"layer features:     CPU {statistics.median(features):.2f} s (shells, gap fill, "
        "skins, infill of every layer, in this process, sections cut before)"
    )
    print(f"per layer (median): {statistics.median(per_layer) * 1e3:.1f} ms")
    tree.done.set()
    tree.join()
    me = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(
        f"python heap peak (60 layers, tracemalloc): {peak:.0f} MB; process peak RSS "
        f"{me:.0f} MB; process tree peak: PSS {tree.pss_mb:.0f} MB, RSS {tree.rss_mb:.0f} MB"
    )
    print(
        f"estimate: {est / 60:.0f} min, {mat / fa / 1000:.2f} m of filament, "
        f"{mat / 1000 * s['filament_density']:.1f} g"
    )


if __name__ == "__main__":
    main()
