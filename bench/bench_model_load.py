"""Time lipro_core.model.load() for a small and a large P3D model, per sandbox start method,
and for every bundled example.

Prints the median of several runs: the child-process overhead (fork vs forkserver vs
spawn), the cost of sending meshes back through the pipe, and each example's load against
the aim of loading in under a second (issue 1).
Run: python bench/bench_model_load.py
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path
from unittest import mock

from lipro_core import model, sandbox

SCRIPT = """
from lipro_core import *
n = param("n", 1, min=1)
t = np.linspace(0, 1, n + 1)
# a grid of n*n*2 triangles per component, two components
xx, yy = np.meshgrid(t, t)
v = np.column_stack([xx.ravel(), yy.ravel(), np.zeros(xx.size)])
i = np.arange(n)
a = (i[:, None] * (n + 1) + i[None, :]).ravel()
f = np.concatenate([np.column_stack([a, a + 1, a + n + 2]),
                    np.column_stack([a, a + n + 2, a + n + 1])])
PL = [Mesh(v, f), Mesh(v + [0, 0, 1], f)]
OL = [1, -1]
"""


def median_ms(fn, runs: int = 7) -> float:
    times = []
    for _ in range(runs):
        t = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t) * 1000)
    return statistics.median(times)


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp, "grid.p3d")
        path.write_text(SCRIPT)
        real = sandbox.run_in_child
        for method in ("fork", "forkserver", "spawn"):

            def run(*a, _m=method, **k):
                return real(*a, **k, method=_m)

            with mock.patch.object(sandbox, "run_in_child", run):
                for n in (1, 300):
                    ms = median_ms(lambda n=n: model.load(path, {"n": n}))
                    tris = 2 * 2 * n * n
                    print(f"{method:10s} {tris:7d} triangles: median {ms:7.1f} ms per load()")
    examples = sorted((Path(__file__).resolve().parent.parent / "examples").glob("*.p3d"))
    for path in examples:
        ms = median_ms(lambda path=path: model.load(path), runs=3)
        print(f"{path.name:24s} median {ms:7.1f} ms per load() (aim < 1000 ms: "
              f"{'met' if ms < 1000 else 'not met'})")  # fmt: skip


if __name__ == "__main__":
    main()
