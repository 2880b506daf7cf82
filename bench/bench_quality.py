"""Print quality against PrusaSlicer on its own bundled shapes (issue 15).

Run: python bench/bench_quality.py [shape ...]
     python bench/bench_quality.py --coverage SHAPE LAYERS   # e.g. torus 2,3,4,5
     python bench/bench_quality.py --types [shape ...]       # filament per ;TYPE:
     python bench/bench_quality.py --travel                  # retractions, travel outside

Each shape of PrusaSlicer's ``shapes`` folder (sphere, torus, cylinder, cone, the M3 screw, a
recycling symbol) is sliced by LIPRO at generic-marlin's settings (0.2 mm, 3 perimeters,
20 %) and, when it is installed, by PrusaSlicer at the same settings (``bench_repair.prusa``).
Per file: layer markers / layers that extrude, filament (mm, retractions left out), the
retraction count and the travel length (mm).

``--types``: filament (mm) per ``;TYPE:`` feature of LIPRO's and PrusaSlicer's file of each
shape (External perimeter, Perimeter, Overhang perimeter, Solid infill, Bridge infill, Top
solid infill, Internal infill, Gap fill), and of their first layers.

``--travel``: on the torus, a printer bed plate with holes (a PrusaSlicer bed model) and a
bundled example (``lipro export`` of donuts.p3d), each file's retractions and the length of
its travel moves outside the layer's section (the mesh's own cut by LIPRO's Slicer; a
peer's file is matched layer by layer, shifted by the difference of the two files'
extrusion centres).
"""

from __future__ import annotations

import re
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402
import shapely  # noqa: E402
from bench_repair import layers, prusa  # noqa: E402
from peers import cura_env, cura_fff, find_cura, find_prusa  # noqa: E402

from lipro_core import cli  # noqa: E402

#: generic-marlin's values of the ``peers.FFF`` keys, for CuraEngine
MARLIN = dict(
    first_layer_height=0.2, perimeters=3, infill_density=20, top_layers=4, bottom_layers=3,
    filament_diameter=1.75, bed=220.0, max_height=250.0, print_speed=50,
)  # fmt: skip

SHAPES = Path("/usr/share/PrusaSlicer/shapes")
NAMES = ("sphere", "torus", "cylinder", "cone", "M3x10_screw", "PLA_recycling_symbol")

_XY = re.compile(r"[XY](-?[\d.]+)")


def travel(gcode: str) -> tuple[int, float]:
    """(retractions, travel mm) of a LIPRO (M83) or PrusaSlicer (M82) file after its first
    layer marker: a retraction is an E move back without X/Y; a travel, a move in X/Y
    without E."""
    started, absolute, e, x, y = False, False, 0.0, None, None
    count, length = 0, 0.0
    for line in gcode.splitlines():
        if line.startswith((";LAYER:", ";LAYER_CHANGE")):
            started = True
        if line.startswith(("M82", "M83")):
            absolute = line.startswith("M82")
            continue
        if line.startswith("G92") and "E" in line:
            e = 0.0
        if not line.startswith(("G0", "G1")):
            continue
        words = dict(re.findall(r"([XYEZF])(-?[\d.]+)", line.split(";")[0]))
        if "E" in words:
            value = float(words["E"])
            step = value - e if absolute else value
            e = value if absolute else e
            if started and step < 0 and "X" not in words and "Y" not in words:
                count += 1
        nx, ny = float(words.get("X", x or 0)), float(words.get("Y", y or 0))
        if started and "E" not in words and x is not None and ("X" in words or "Y" in words):
            length += ((nx - x) ** 2 + (ny - y) ** 2) ** 0.5
        x, y = nx, ny
    return count, length


def by_type(gcode: str) -> tuple[dict[str, float], float]:
    """({;TYPE: name: filament mm}, first layer's filament mm) of a LIPRO (M83) or
    PrusaSlicer (M82) file, from its first ``;LAYER_CHANGE`` on; retractions left out."""
    absolute, e, kind, layer = False, 0.0, "", -1
    out: dict[str, float] = {}
    first = 0.0
    for line in gcode.splitlines():
        if line.startswith(";TYPE:"):
            kind = line[6:].strip()
        elif line.startswith(";LAYER_CHANGE"):
            layer += 1
        elif line.startswith(("M82", "M83")):
            absolute = line.startswith("M82")
        elif line.startswith("G92") and "E" in line:
            e = 0.0
        elif line.startswith("G1") and "E" in line:
            m = re.search(r"E(-?[\d.]+)", line.split(";")[0])
            value = float(m.group(1)) if m else 0.0
            step = value - e if absolute else value
            e = value if absolute else e
            if "X" in line and step > 0 and layer >= 0:
                out[kind] = out.get(kind, 0.0) + step
                first += step if layer == 0 else 0.0
    return out, first


def types(names: list[str]) -> None:
    """Print LIPRO's and PrusaSlicer's filament per feature type for each shape."""
    peer, why = find_prusa()
    if peer is None:
        print(f"(no PrusaSlicer: {why})")
        return
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        for name in names:
            stl = SHAPES / f"{name}.stl"
            cli.main(["-q", "run", "--tech", "fff", str(stl), "-o", str(d / "l.gcode")])
            subprocess.run(prusa(peer.exe, stl, d / "p.gcode"), capture_output=True, check=True)
            (ours, o0), (theirs, t0) = (
                by_type((d / f).read_text()) for f in ("l.gcode", "p.gcode")
            )
            a, b = sum(ours.values()), sum(theirs.values())
            print(f"{name}: LIPRO {a:.1f} mm, PrusaSlicer {b:.1f} mm ({100 * (a / b - 1):+.1f} %)")
            for kind in sorted({*ours, *theirs}):
                x, y = ours.get(kind, 0.0), theirs.get(kind, 0.0)
                print(f"  {kind:<22} {x:8.1f} {y:8.1f} {x - y:+8.1f}")
            print(f"  {'(first layer)':<22} {o0:8.1f} {t0:8.1f} {o0 - t0:+8.1f}", flush=True)


def sections(stl: Path) -> list[shapely.Geometry]:
    """Each layer's section of ``stl`` as LIPRO's Slicer cuts it (placed as ``lipro run``)."""
    from lipro_fff.planner import part_geometry, section_region

    from lipro_core import runner

    slicer = runner.setup(stl, "fff").job.slicer
    return [shapely.MultiPolygon(part_geometry(section_region(slicer.section(k))))
            for k in range(len(slicer))]  # fmt: skip


def outside(path: Path, cuts: list[shapely.Geometry], centre: np.ndarray | None) -> float:
    """mm of the file's travel moves (in X/Y, no extrusion) outside the layer's section,
    its extruding layers matched in order with ``cuts``, from the first extrusion to the
    last (the templates' moves left out); the file is shifted so its extrusions' centre
    is ``centre`` (None: not shifted)."""
    from lipro_sim.gcodefile import read_gcode

    found = [layer for layer in read_gcode(path).layers if layer.material > 0]
    shift = np.zeros(2) if centre is None else centre - extrusion_centre(path)
    total = 0.0
    for k, (layer, cut) in enumerate(zip(found, cuts, strict=False)):
        moves = (layer.volume <= 0) & np.any(layer.start != layer.end, axis=1)
        extruding = np.flatnonzero(layer.volume > 0)
        if k == 0:  # from the start template's last move
            moves[: extruding[0]] = False
        if k == len(found) - 1:  # to the end template's parking
            moves[extruding[-1] :] = False
        if not moves.any():
            continue
        lines = shapely.linestrings(np.stack([layer.start[moves], layer.end[moves]], 1) + shift)
        total += float(
            (shapely.length(lines) - shapely.length(shapely.intersection(lines, cut))).sum()
        )
    return total


def extrusion_centre(path: Path) -> np.ndarray:
    """The centre of the bounding box of a file's extruding moves."""
    from lipro_sim.gcodefile import read_gcode

    pts = np.concatenate([layer.end[layer.volume > 0] for layer in read_gcode(path).layers])
    return (pts.min(axis=0) + pts.max(axis=0)) / 2


#: the models of ``--travel``: PrusaSlicer's torus, a bed plate, and a bundled example
BED = Path("/usr/share/PrusaSlicer/profiles/Creality/ender2pro_bed.stl")
EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "donuts.p3d"


def travels() -> None:
    """Retractions and travel outside the part: LIPRO against PrusaSlicer on three models."""
    peer, why = find_prusa()
    print(f"{'model':<16} {'LIPRO: retracts outside mm':<30} PrusaSlicer: the same")
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        cli.main(["-q", "export", str(EXAMPLE), "--tech", "fff", "-o", str(d / "donuts.stl")])
        for stl in (SHAPES / "torus.stl", BED, d / "donuts.stl"):
            cli.main(["-q", "run", "--tech", "fff", str(stl), "-o", str(d / "l.gcode")])
            cuts = sections(stl)
            ours = d / "l.gcode"
            line = (
                f"{stl.stem:<16} {travel(ours.read_text())[0]:>8} {outside(ours, cuts, None):10.1f}"
            )
            if peer is not None:
                subprocess.run(prusa(peer.exe, stl, d / "p.gcode"), capture_output=True, check=True)
                theirs = d / "p.gcode"
                away = outside(theirs, cuts, extrusion_centre(ours))
                line += f"{'':<12}{travel(theirs.read_text())[0]:>8} {away:10.1f}"
            print(line, flush=True)
    if peer is None:
        print(f"(no PrusaSlicer: {why})")


def row(text: str) -> str:
    marks, ok, fil = layers(text)
    n, t = travel(text)
    return f"{marks:>4}/{ok:<4} {fil:8.0f} {n:>5} {t:8.0f}"


def main(names: list[str]) -> None:
    peer, why = find_prusa()
    cura, why_not = find_cura()
    print(
        f"{'shape':<22} {'LIPRO: layers filament retracts travel':<38} "
        f"{'PrusaSlicer: the same':<38} CuraEngine: the same"
    )
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        for name in names:
            stl = SHAPES / f"{name}.stl"
            cli.main(["-q", "run", "--tech", "fff", str(stl), "-o", str(d / "l.gcode")])
            line = f"{name:<22} {row((d / 'l.gcode').read_text()):<38}"
            if peer is not None:
                proc = subprocess.run(prusa(peer.exe, stl, d / "p.gcode"), capture_output=True)
                line += (
                    f"{row((d / 'p.gcode').read_text()) if proc.returncode == 0 else 'refused':<38}"
                )
            if cura is not None:
                cmd = cura_fff(cura, stl, d / "c.gcode", 0.2, **MARLIN)
                proc = subprocess.run(cmd, capture_output=True, env=cura_env(cura))
                line += row((d / "c.gcode").read_text()) if proc.returncode == 0 else "refused"
            print(line, flush=True)
    if peer is None:
        print(f"(no PrusaSlicer: {why})")
    if cura is None:
        print(f"(no CuraEngine: {why_not})")


def coverage(name: str, layers: str) -> None:
    """The sim's deposition coverage of LIPRO's plan on the given layers of a shape."""
    from lipro_sim.deposition import deposition_metrics

    from lipro_core import runner

    want = {int(k) for k in layers.split(",")}
    job = runner.setup(SHAPES / f"{name}.stl", "fff").job
    for plan in job.plan(range(min(want), max(want) + 1)):
        if plan.index in want:
            m = deposition_metrics(plan.info["section"], plan.paths)
            print(f"{name} layer {plan.index}: coverage {m['coverage']:.3f}")


if __name__ == "__main__":
    if sys.argv[1:2] == ["--coverage"]:
        coverage(sys.argv[2], sys.argv[3])
    elif sys.argv[1:2] == ["--types"]:
        types(sys.argv[2:] or ["sphere", "torus", "cylinder"])
    elif sys.argv[1:2] == ["--travel"]:
        travels()
    else:
        main(sys.argv[1:] or list(NAMES))
