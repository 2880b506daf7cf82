"""Benchmark the Slicer on a ~17k-triangle model at 0.1 mm layers and on the impeller.

Model 1 (numpy only): a finely tessellated tube, minus a vertical bore inside
its wall, union a twisted square post in the middle, 0.1 mm layers. Model 2:
examples/impeller.p3d at 50 mm diameter and 24 mm height (14 components, 22k
triangles), 0.05 mm layers as bench_dlp.py slices it. Models 3 and 4: a 40 mm UV
sphere of 32k triangles, clean (its winding is trusted: the fast cut), and with 30 %
of its faces reversed and no repair (cut orientation-free, lipro_core.geometry.shells.loose_shells),
0.1 mm layers. Prints, per model,
medians of several runs of: index build + first Section ("time to first
layer"), all Sections, and the median per layer.

    python bench/bench_slicing.py [--runs 5] [--model tube|impeller|sphere|flipped|all] [--cpu]
                                  [--png docs/slicing_section.png]

``--png`` also draws the tube's middle-layer Section (docs/slicing.md).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import meshes  # noqa: E402

from lipro_core.slicing import Slicer  # noqa: E402

IMPELLER = Path(__file__).resolve().parents[1] / "examples" / "impeller.p3d"


def square(side: float, per_side: int) -> np.ndarray:
    t = np.linspace(-side / 2, side / 2, per_side, endpoint=False)
    s = np.full(per_side, side / 2)
    return np.vstack([np.c_[t, -s], np.c_[s, t], np.c_[-t, s], np.c_[-s, -t]])


def model() -> SimpleNamespace:
    tube = meshes.tube(20.0, 15.0, 20.0, n=96, levels=31)
    bore = meshes.cylinder(2.0, 22.0, n=64, center=(17.5, 0.0), z0=-1.0)
    post = meshes.twisted(square(8.0, 16), 20.0, 180.0, 40)
    comps = [SimpleNamespace(mesh=m, op=op) for m, op in ((tube, 1), (bore, -1), (post, 1))]
    return SimpleNamespace(components=comps)


def sphere(flipped: bool) -> SimpleNamespace:
    ball = meshes.uv_sphere(20.0, segments=180, rings=90, center=(0.0, 0.0, 20.0))
    if flipped:
        ball = meshes.reversed_faces(ball, int(0.3 * len(ball.faces)))
    return SimpleNamespace(components=[SimpleNamespace(mesh=ball, op=1)])


def impeller():
    from lipro_core import model as models

    return models.load(IMPELLER, {"diameter": 50.0, "height": 24.0})


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--layer-height", type=float, help="default 0.1 (tube), 0.05 (impeller)")
    ap.add_argument(
        "--model", choices=("tube", "impeller", "sphere", "flipped", "all"), default="all"
    )
    ap.add_argument("--png", help="draw the tube's middle-layer Section to this PNG file")
    ap.add_argument(
        "--cpu", action="store_true", help="time CPU (process_time), steadier on a loaded machine"
    )
    args = ap.parse_args()
    clock = time.process_time if args.cpu else time.perf_counter
    models = {
        "tube": model,
        "impeller": impeller,
        "sphere": lambda: sphere(False),
        "flipped": lambda: sphere(True),
    }
    for name in models if args.model == "all" else (args.model,):
        m = models[name]()
        lh = args.layer_height or (0.05 if name == "impeller" else 0.1)
        slicer = bench(name, m, lh, args.runs, clock)
        if args.png and name == "tube":
            draw(slicer.section(len(slicer) // 2), args.png)
            print(f"wrote {args.png}")


def bench(name: str, m, layer_height: float, runs: int, clock=time.perf_counter) -> Slicer:
    """Time one model with ``clock``; print the medians; return the last Slicer."""
    n_tri = sum(len(c.mesh.faces) for c in m.components)
    first, total, per_layer = [], [], []
    for _ in range(runs):
        t0 = clock()
        slicer = Slicer(m, layer_height)
        slicer.section(0)
        t1 = clock()
        times = []
        for k in range(1, len(slicer)):
            a = clock()
            slicer.section(k)
            times.append(clock() - a)
        t2 = clock()
        first.append(t1 - t0)
        total.append(t2 - t0)
        per_layer.append(statistics.median(times))
    print(
        f"{name}: {len(m.components)} components, {n_tri} triangles, {len(slicer)} layers "
        f"of {layer_height} mm"
    )
    print(f"  first Section (index + layer 0): median {statistics.median(first) * 1e3:.1f} ms")
    print(f"  all Sections: median {statistics.median(total) * 1e3:.0f} ms")
    print(f"  per layer: median {statistics.median(per_layer) * 1e3:.2f} ms")
    return slicer


def draw(section, path: str, size: int = 480) -> None:
    """Fill the Section's parts (parents before islands); holes white, outlines dark."""
    from PIL import Image, ImageDraw

    (x0, y0), (x1, y1) = section.bounds
    k = 0.9 * size / max(x1 - x0, y1 - y0)

    def px(ring):
        p = (ring - [(x0 + x1) / 2, (y0 + y1) / 2]) * [k, -k] + size / 2  # y up
        return [tuple(q) for q in p]

    img = Image.new("RGB", (size, size), "white")
    d = ImageDraw.Draw(img)
    for e in section.expolygons:
        d.polygon(px(e.contour), fill=(70, 130, 200), outline=(20, 40, 90))
        for h in e.holes:
            d.polygon(px(h), fill="white", outline=(200, 60, 40))
    d.text(
        (8, 8), f"layer {section.index}, z = {section.z:.2f} mm, {section.area:.1f} mm2", "black"
    )
    img.save(path)


if __name__ == "__main__":
    main()
