"""Benchmark the dlp plugin: per-layer raster time, PNG encoding, and a whole SL1 export.

Model: examples/impeller.p3d scaled to fit both profiles (diameter 50 mm, height 24 mm, 480 layers
of 0.05 mm). Prints medians over the layers (every 10th) and over ``--runs`` exports of:
raster at 1920×1080 (generic-dlp) and 2560×1440 (prusa-sl1, binary and 4× anti-aliased),
PNG encoding, and the SL1 export total (binary and 4× anti-aliased).

    python bench/bench_dlp.py [--runs 3] [--no-export]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from lipro_dlp.raster import Rasterizer
from lipro_dlp.sl1 import encode_png

from lipro_core import model as models
from lipro_core import plugins, profiles, runner
from lipro_core.slicing import Slicer

IMPELLER = Path(__file__).resolve().parents[1] / "examples" / "impeller.p3d"
PARAMS = {"diameter": 50.0, "height": 24.0}
CASES = [
    ("1920x1080 binary", "generic-dlp", []),
    ("2560x1440 binary", "prusa-sl1", ["antialias=1"]),
    ("2560x1440 aa=4", "prusa-sl1", []),
]


def median_ms(fn, items) -> float:
    times = []
    for item in items:
        t0 = time.perf_counter()
        fn(item)
        times.append(time.perf_counter() - t0)
    return 1000 * statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--no-export", action="store_true")
    args = ap.parse_args()
    tech = plugins.technology("dlp")
    model = models.load(IMPELLER, PARAMS)
    for label, profile, overrides in CASES:
        s = profiles.resolve(tech, profile, overrides)
        placed = runner.place(model, tech.build_volume(s), True)
        slicer = Slicer(placed, s.layer_height, s.first_layer_height)
        sections = list(slicer.sections(range(0, len(slicer), 10)))
        raster = Rasterizer(s)
        images = [raster(sec) for sec in sections]
        t = median_ms(slicer.section, range(5, len(slicer), 10))
        r = median_ms(raster, sections)
        p = median_ms(encode_png, images)
        print(
            f"{label:18s} {len(slicer)} layers: raster {r:6.2f} ms/layer, png {p:6.2f} ms/layer"
            f" (slicing, for comparison: {t:6.2f} ms/layer)"
        )
    if args.no_export:
        return
    with tempfile.TemporaryDirectory() as tmp:
        for overrides in (["antialias=1"], []):
            totals = []
            for _ in range(args.runs):
                t0 = time.perf_counter()
                summary = runner.run(
                    IMPELLER,
                    "dlp",
                    PARAMS,
                    "prusa-sl1",
                    overrides,
                    output=Path(tmp) / "impeller.sl1",
                )
                totals.append(time.perf_counter() - t0)
            aa = overrides[0] if overrides else "antialias=4"
            print(
                f"SL1 export (prusa-sl1, {aa}, {summary['layers']} layers; load, slice, "
                f"raster, PNG, zip): median {statistics.median(totals):.2f} s of {args.runs}"
            )


if __name__ == "__main__":
    main()
