"""Benchmark the dlp plugin: per-layer stage times, whole exports.

Model: examples/impeller.p3d scaled to fit every profile (diameter 50 mm, height 24 mm, 480
layers of 0.05 mm). Prints medians over the layers (every 10th) of: slicing, islands, raster
at 1920×1080 (generic-dlp), 2560×1440 (prusa-sl1, binary and 4× anti-aliased) and
11520×5120 (elegoo-saturn-4-ultra, 4× anti-aliased), PNG and .goo encoding; then the SL1
export (prusa-sl1, antialias 4), each run in its own process, alternating: ``workers=2``
(slicing and rasterising in a worker process too), ``workers=1``, and ``workers=1`` pinned
to one core (``taskset -c 0``, a Raspberry Pi core's budget), with wall and CPU seconds
(this process and its workers) and peak memory. With ``--formats`` instead, the 12K export
in each format (.sl1, .goo, .nanodlp; runs alternate between formats, each in its own
process so its peak memory is its own) and the .goo export's peak memory at 60, 120 and
240 layers.

    python bench/bench_dlp.py [--runs 3] [--no-export]
    python bench/bench_dlp.py --formats [--runs 3]
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from lipro_dlp.goo import encode_image
from lipro_dlp.raster import Rasterizer
from lipro_dlp.sl1 import encode_png

from lipro_core import model as models
from lipro_core import plugins, profiles, runner
from lipro_core.plugin import islands
from lipro_core.slicing import Slicer

IMPELLER = Path(__file__).resolve().parents[1] / "examples" / "impeller.p3d"
PARAMS = {"diameter": 50.0, "height": 24.0}
CASES = [
    ("1920x1080 binary", "generic-dlp", []),
    ("2560x1440 binary", "prusa-sl1", ["antialias=1"]),
    ("2560x1440 aa=4", "prusa-sl1", []),
    ("11520x5120 aa=4", "elegoo-saturn-4-ultra", []),
]
TWELVE_K = "elegoo-saturn-4-ultra"
#: One export in a fresh process: its wall time and peak resident memory.
_CHILD = """
import json, sys, time
from lipro_core import runner
import resource
model, profile, layer, out, *more = sys.argv[1:]
t0 = time.perf_counter()
summary = runner.run(model, "dlp", {"diameter": 50.0, "height": 24.0}, profile,
                     [f"layer_height={layer}", f"first_layer_height={layer}", *more], output=out)
wall = time.perf_counter() - t0
# VmHWM: this process's own peak (ru_maxrss would include the parent's, inherited at fork)
with open("/proc/self/status") as f:
    peak = next(int(line.split()[1]) for line in f if line.startswith("VmHWM")) / 1024
cpu = sum(resource.getrusage(who).ru_utime + resource.getrusage(who).ru_stime
          for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN))
print(json.dumps({"wall": wall, "cpu": cpu, "peak_mb": peak, "layers": summary["layers"]}))
"""


def child_export(
    profile: str, layer: float, out: Path, more: tuple[str, ...] = (), pin: bool = False
) -> dict:
    """Wall and CPU seconds (with its workers'), peak MB and layers of one export run in
    its own Python process (on core 0 only with ``pin``)."""
    args = [sys.executable, "-c", _CHILD, str(IMPELLER), profile, str(layer), str(out), *more]
    args = ["taskset", "-c", "0", *args] if pin else args
    done = subprocess.run(args, capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def formats(runs: int) -> None:
    """The impeller at 12K (120 layers of 0.2 mm) in every resin format; .goo memory vs layers."""
    with tempfile.TemporaryDirectory() as tmp:
        walls: dict[str, list[float]] = {".sl1": [], ".goo": [], ".nanodlp": []}
        peaks: dict[str, float] = {}
        sizes: dict[str, float] = {}
        for _ in range(runs):
            for suffix in walls:  # alternate, so a busy spell hits every format alike
                r = child_export(TWELVE_K, 0.2, Path(tmp) / f"impeller{suffix}")
                walls[suffix].append(r["wall"])
                peaks[suffix] = max(peaks.get(suffix, 0.0), r["peak_mb"])
                sizes[suffix] = (Path(tmp) / f"impeller{suffix}").stat().st_size / 1e6
                layers = r["layers"]
        sl1 = statistics.median(walls[".sl1"])
        for suffix in (".sl1", ".goo", ".nanodlp"):
            wall = statistics.median(walls[suffix])
            print(
                f"12K export {suffix:9s} ({layers} layers, whole process): median {wall:6.2f} s "
                f"of {runs}, {wall / sl1:4.2f}× SL1's; peak {peaks[suffix]:5.0f} MB; "
                f"file {sizes[suffix]:6.1f} MB"
            )
        for layer in (0.4, 0.2, 0.1):
            r = child_export(TWELVE_K, layer, Path(tmp) / "memory.goo")
            print(
                f"12K .goo, {r['layers']:3d} layers: peak {r['peak_mb']:5.0f} MB, "
                f"{r['wall']:6.2f} s"
            )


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
    ap.add_argument("--formats", action="store_true", help="only the 12K export in every format")
    args = ap.parse_args()
    if args.formats:
        formats(args.runs)
        return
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
        pairs = [(slicer.section(k), slicer.section(k - 1)) for k in range(5, len(slicer), 10)]
        i = median_ms(lambda pair, a=raster.pixel_area: islands(*pair, min_area=a), pairs)
        r = median_ms(raster, sections)
        p = median_ms(encode_png, images)
        g = median_ms(encode_image, images)
        print(
            f"{label:18s} {len(slicer)} layers: raster {r:6.2f} ms/layer, png {p:6.2f} ms/layer,"
            f" goo {g:6.2f} ms/layer (slicing {t:6.2f}, islands {i:6.2f} ms/layer)"
        )
    if not args.no_export:
        exports(args.runs)


#: The SL1 export's variants: label, extra settings, pinned to core 0.
EXPORTS = (
    ("workers=2", ("workers=2",), False),
    ("workers=1", ("workers=1",), False),
    ("workers=1, taskset -c 0", ("workers=1",), True),
)


def exports(runs: int) -> None:
    """The prusa-sl1 antialias-4 SL1 export of every ``EXPORTS`` variant, alternating."""
    found: dict[str, list[dict]] = {label: [] for label, _, _ in EXPORTS}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(runs):
            for label, more, pin in EXPORTS:
                if pin and not shutil.which("taskset"):
                    continue
                out = Path(tmp) / "impeller.sl1"
                found[label].append(child_export("prusa-sl1", 0.05, out, more, pin))
    base = None
    for label, done in found.items():
        if not done:
            continue
        wall = statistics.median(r["wall"] for r in done)
        cpu = statistics.median(r["cpu"] for r in done)
        base = base or wall
        print(
            f"SL1 export {label:24s} ({done[0]['layers']} layers, whole process): wall "
            f"{wall:6.2f} s ({wall / base:4.2f}×), CPU {cpu:6.2f} s, peak "
            f"{max(r['peak_mb'] for r in done):4.0f} MB (medians of {len(done)})"
        )


if __name__ == "__main__":
    main()
