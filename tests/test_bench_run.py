"""The benchmark harness's own helpers: midpoint subdivision, crossings, peer command lines."""

from __future__ import annotations

import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
import peers  # noqa: E402
import run  # noqa: E402

from lipro_core.geometry import polygon, sweep  # noqa: E402


@pytest.fixture(scope="module")
def cube():
    return sweep(polygon(10, 4), polygon(10, 4), [[0, 0, 0], [0, 0, 10 * np.sqrt(2)]])


@pytest.mark.parametrize("times", [1, 2])
def test_subdivide_keeps_the_shape_and_multiplies_faces_by_four(cube, times):
    fine = run.subdivide(cube, times)
    assert len(fine.faces) == len(cube.faces) * 4**times
    assert fine.is_closed
    # from_triangles merges vertices rounded to 1e-9 mm
    assert fine.volume == pytest.approx(cube.volume, rel=1e-9)
    np.testing.assert_allclose(fine.bounds, cube.bounds, atol=1e-9)


def test_crossings_counts_triangles_whose_z_range_holds_the_plane(cube):
    model = SimpleNamespace(components=[SimpleNamespace(mesh=cube)])
    tz = cube.triangles[:, :, 2]
    side = int(((tz.min(axis=1) < 1) & (tz.max(axis=1) > 1)).sum())
    assert side > 0
    # two planes inside the side walls, one above the part
    assert run.crossings(model, [1.0, 5.0, 100.0]) == 2 * side


def test_cura_command_gives_the_derived_settings_explicitly(tmp_path):
    peer = peers.Peer("CuraEngine", "4.13.0", "CuraEngine", tmp_path)
    cmd = peers.cura_fff(peer, Path("part.stl"), Path("part.gcode"))
    settings = dict(cmd[i + 1].split("=", 1) for i, a in enumerate(cmd) if a == "-s")
    assert settings["layer_height"] == "0.1"
    assert settings["wall_line_count"] == "5"
    assert settings["infill_sparse_density"] == "30"
    assert settings["infill_line_distance"] == "1.5"  # 0.45 mm lines at 30 %
    assert cmd[-4:] == ["-l", "part.stl", "-o", "part.gcode"]


def test_prusa_commands(tmp_path):
    peer = peers.Peer("PrusaSlicer", "2.5.0", "prusa-slicer")
    fff = peers.prusa_fff(peer, Path("p.stl"), Path("p.gcode"))
    assert fff[fff.index("--fill-density") + 1] == "30%"
    assert fff[fff.index("--perimeters") + 1] == "5"
    sla = peers.prusa_sla(peer, Path("p.stl"), Path("p.sl1"))
    assert sla[sla.index("--layer-height") + 1] == "0.05"
    assert "--no-supports-enable" in sla and "--no-pad-enable" in sla


def test_measure_reads_exit_code_and_peak_rss(tmp_path):
    touch = "b = bytearray(64 * 2**20); b[::4096] = b'x' * len(b[::4096])"
    m = peers.measure([sys.executable, "-c", touch], cwd=str(tmp_path))
    assert m.rc == 0
    assert m.rss_mb >= 64
    assert peers.measure([sys.executable, "-c", "raise SystemExit(3)"], cwd=str(tmp_path)).rc == 3


def test_write_docs_replaces_only_the_results_between_the_marks(tmp_path):
    doc = tmp_path / "benchmarks.md"
    doc.write_text(f"# B\n\nprose\n\n{run.DOCS_BEGIN}\n\nold figures\n\n{run.DOCS_END}\n\nafter\n")
    run.write_docs(doc, "# LIPRO benchmark results\n\nGenerated.\n\n## Aims\n\n| a |\n")
    assert doc.read_text() == (
        f"# B\n\nprose\n\n{run.DOCS_BEGIN}\n\nGenerated.\n\n### Aims\n\n| a |\n\n"
        f"{run.DOCS_END}\n\nafter\n"
    )


def _medians(**runs):
    return {k.replace("_", " "): {"kind": "lipro", "n": 3, "median": v} for k, v in runs.items()}


def test_aims_compare_ratios_to_the_peers_and_the_one_core_headroom():
    r = _medians(
        sl1_p3d={"wall_s": 3.0},
        sl1_PrusaSlicer={"wall_s": 7.0},
        fff_p3d={"wall_s": 1.0, "cpu_s": 3.0, "load_s": 0.1, "plan_gcode_s": 0.8},
        fff_CuraEngine={"wall_s": 3.5, "cpu_s": 6.0},
        pi_fff_p3d={"headroom_min": 90.0},
    )
    r["big uv sphere"] = {"kind": "lipro", "n": 3, "median": {"wall_s": 4.0, "tree_pss_mb": 400}}
    r["big uv sphere CuraEngine"] = {"kind": "peer", "n": 3,
                                     "median": {"wall_s": 5.0, "tree_pss_mb": 200}}  # fmt: skip
    r["interactive"] = {
        "kind": "lipro",
        "n": 3,
        "median": {"a far layer": 42.0, "aims": {"a far layer": [30, "ms"]}},
    }
    r["pi interactive"] = {
        "kind": "lipro",
        "n": 3,
        "median": {"a far layer": 29.0, "aims": {"a far layer": [30, "ms"]}},
    }
    cells = [ln.strip("| ").split(" | ") for ln in run.aims(r) if ln.startswith("| ")]
    rows = {c[0]: tuple(c[1:]) for c in cells}
    assert rows["SL1 export, p3d: wall / PrusaSlicer's (issue 20)"] == ("0.43 ×", "≤ 0.5 ×", "yes")
    assert rows["SL1 export, stl: wall / PrusaSlicer's (issue 20)"][2] == "–"
    assert rows["G-code, p3d: wall time / CuraEngine's (issue 20)"] == ("0.29 ×", "≤ 0.33 ×", "yes")
    assert rows["G-code, p3d: CPU time / CuraEngine's (issue 20)"] == ("0.50 ×", "≤ 0.6 ×", "yes")
    assert rows["uv sphere to G-code: wall / CuraEngine's (issue 20)"][2] == "yes"
    peak = "uv sphere to G-code: peak PSS / CuraEngine's (issue 20)"
    assert rows[peak] == ("2.00 ×", "≤ 1.5 ×", "no")
    assert rows["a far layer (issues 17, 20)"] == ("42.00 ms", "≤ 30 ms", "no")
    assert rows["one core: a far layer (issues 17, 20)"] == ("29.00 ms", "≤ 30 ms", "yes")
    tight = "one core: the tightest layer's print time / its planning (issue 20)"
    assert rows[tight] == ("90 ×", "≥ 100 ×", "no")
