"""Large STLs to G-code: LIPRO against CuraEngine (issue 20's large-STL aim), and the load.

Two spheres of radius 40 mm standing on the bed, written once as binary STLs into a
temporary folder:

- ``uv``: a UV sphere of 1,250,000 faces (1000 segments x 626 rings; 62.5 MB);
- ``ico``: an icosphere of 1,310,720 faces (an icosahedron split in four 8 times; 65.5 MB).

Each is measured, as child processes (``peers.measure``: wall, CPU, and peak memory:
``wait4``'s largest single process and the sampled peak of the whole process tree's PSS,
which counts the FFF worker process too), ``RUNS`` times alternating (default 3), medians:

- ``load``: ``lipro_core.geometry.mesh.load_stl`` alone (read and repair);
- ``lipro``: ``lipro run --tech fff --profile ultimaker2go --set layer_height=0.2
  --set perimeters=5 --set infill_density=30 sphere.stl -o out.gcode``;
- ``other``: the same with the ``lipro`` of ``LIPRO_OTHER`` (another checkout's venv, e.g.
  main's: before/after in one session), when set;
- ``cura``: CuraEngine with the same settings (``peers.cura_fff`` at 0.2 mm layers), when
  installed (``apt-get install cura-engine`` and bench/install_peers.sh).

Aim: LIPRO at most CuraEngine's wall time and at most 1.5 x its peak memory (tree PSS).
Run: ``.venv/bin/python bench/bench_bigstl.py [uv|ico ...]`` (default both);
``LIPRO_OTHER=/work/main/.venv/bin/lipro`` adds main's figures.
"""

from __future__ import annotations

import os
import statistics
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "tests"))

import peers  # noqa: E402
from meshes import icosphere, uv_sphere  # noqa: E402

from lipro_core.geometry.mesh import Mesh  # noqa: E402

RUNS = int(os.environ.get("RUNS", "3"))
RADIUS = 40.0
CENTER = (0.0, 0.0, RADIUS)
SPHERES = {
    "uv": lambda: uv_sphere(RADIUS, 1000, 626, center=CENTER),
    "ico": lambda: icosphere(RADIUS, 8, center=CENTER),
}
LIPRO = str(Path(sys.executable).parent / "lipro")
SETTINGS = ["layer_height=0.2", "perimeters=5", "infill_density=30"]


def write_stl(mesh: Mesh, path: Path) -> int:
    """``mesh`` as a binary STL; its face count."""
    rec = np.zeros(len(mesh.faces), dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
    rec["v"] = mesh.triangles
    with open(path, "wb") as fh:
        fh.write(b"bench_bigstl".ljust(80, b" "))
        fh.write(np.uint32(len(rec)).tobytes())
        fh.write(rec.tobytes())
    return len(rec)


def commands(stl: Path, tmp: Path, cura) -> tuple[dict[str, list[str]], dict[str, dict]]:
    """The commands measured on ``stl`` and the environment of those that need one."""

    def run(lipro: str) -> list[str]:
        return [lipro, "-q", "run", "--tech", "fff", "--profile", "ultimaker2go",
                *(x for s in SETTINGS for x in ("--set", s)), str(stl), "-o",
                str(tmp / "out.gcode")]  # fmt: skip

    cmds = {
        "load": [sys.executable, "-c",
                 f"from lipro_core.geometry.mesh import load_stl; load_stl({str(stl)!r})"],
        "lipro": run(LIPRO),
    }  # fmt: skip
    if os.environ.get("LIPRO_OTHER"):
        cmds["other"] = run(os.environ["LIPRO_OTHER"])
    env = {}
    if cura:
        cmds["cura"] = peers.cura_fff(cura, stl, tmp / "cura.gcode", 0.2)
        env["cura"] = peers.cura_env(cura)
    return cmds, env


def bench(name: str, cura, why: str) -> None:
    with tempfile.TemporaryDirectory() as folder:
        tmp = Path(folder)
        stl = tmp / f"{name}.stl"
        faces = write_stl(SPHERES[name](), stl)
        cmds, env = commands(stl, tmp, cura)
        got: dict[str, list[peers.Measured]] = {k: [] for k in cmds}
        for _ in range(RUNS):
            for key, cmd in cmds.items():
                m = peers.measure(cmd, env=env.get(key), cwd=folder)
                if m.rc:
                    raise SystemExit(f"{name} {key} failed ({m.rc}): {m.stderr[-500:]}")
                got[key].append(m)
        size = stl.stat().st_size / 1e6
        print(f"{name}: {faces:,}-face sphere, {size:.1f} MB STL, median of {RUNS}:")
        med = {}
        for key, runs in got.items():
            med[key] = r = {
                k: statistics.median(getattr(m, k) for m in runs)
                for k in ("wall", "cpu", "rss_mb", "tree_pss_mb")
            }
            print(f"  {key:5s} wall {r['wall']:6.2f} s  CPU {r['cpu']:6.2f} s  peak RSS "
                  f"{r['rss_mb']:5.0f} MiB (largest process)  tree PSS "
                  f"{r['tree_pss_mb']:5.0f} MiB")  # fmt: skip
        if "other" in med:
            a, b = med["lipro"], med["other"]
            print(f"  lipro/other: wall {a['wall'] / b['wall']:.2f}, tree PSS "
                  f"{a['tree_pss_mb'] / b['tree_pss_mb']:.2f}")  # fmt: skip
        if cura:
            a, b = med["lipro"], med["cura"]
            pss, rss = a["tree_pss_mb"] / b["tree_pss_mb"], a["rss_mb"] / b["rss_mb"]
            print(f"  LIPRO/CuraEngine: wall {a['wall'] / b['wall']:.2f} (aim <= 1), CPU "
                  f"{a['cpu'] / b['cpu']:.2f}, peak memory {pss:.2f} tree PSS, {rss:.2f} "
                  "largest RSS (aim <= 1.5)")  # fmt: skip
        else:
            print(f"  (no CuraEngine: {why})")


def main(argv: list[str]) -> None:
    names = argv or list(SPHERES)
    unknown = [n for n in names if n not in SPHERES]
    if unknown:
        raise SystemExit(f"unknown sphere {unknown[0]!r}; use {' or '.join(SPHERES)}")
    cura, why = peers.find_cura()
    for name in names:
        bench(name, cura, why)


if __name__ == "__main__":
    main(sys.argv[1:])
