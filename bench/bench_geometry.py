"""Benchmark the geometry core: sweep, transform, mesh checks, STL round trip.

Run: python bench/bench_geometry.py [runs]   (prints the median of several runs)
The target from issue 2: a 200-vertex profile along a 200-point guide in < 20 ms.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from lipro_core.geometry import circle, load_stl, polygon, sweep, transform


def median_ms(fn, runs: int) -> float:
    fn()  # warm up (imports, caches)
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1000 * float(np.median(times))


def main(runs: int = 15) -> None:
    t = np.linspace(0, 4 * np.pi, 200)
    helix = np.column_stack([30 * np.cos(t), 30 * np.sin(t), 5 * t])  # 200 points
    ring = np.column_stack([polygon(40, 200), np.zeros(200)])
    ring = np.vstack([ring, ring[:1]])
    p200 = circle(5, 200)
    star = np.column_stack(
        [
            np.cos(np.linspace(0, 2 * np.pi, 150, endpoint=False)),
            np.sin(np.linspace(0, 2 * np.pi, 150, endpoint=False)),
        ]
    )
    star *= (4 + np.cos(7 * np.linspace(0, 2 * np.pi, 150, endpoint=False)))[:, None]
    mesh = sweep(p200, p200, helix)
    cases = {
        "sweep 200-gon along 200-point helix": lambda: sweep(p200, p200, helix),
        "sweep 200-gon along closed 200-point ring": lambda: sweep(p200, p200, ring),
        "sweep morph 200 -> 150 star, twist 90, scale list": lambda: sweep(
            p200, star, helix, twist=90, scale=[1, 1.5, 0.8]
        ),
        "transform 40k-vertex mesh": lambda: transform(mesh, 10, 20, 30, 1, 2, 3),
        "Mesh.is_closed 80k faces": lambda: mesh.is_closed,
        "Mesh.volume 80k faces": lambda: mesh.volume,
    }
    print(f"geometry benchmark, median of {runs} runs")
    print(f"  (sweep result: {mesh!r})")
    for name, fn in cases.items():
        print(f"  {name:<52s} {median_ms(fn, runs):8.2f} ms")
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "helix.stl"
        stl = {
            "save_stl binary 80k faces": lambda: mesh.save_stl(path),
            "load_stl binary 80k faces": lambda: load_stl(path),
        }
        for name, fn in stl.items():
            print(f"  {name:<52s} {median_ms(fn, 5):8.2f} ms")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 15)
