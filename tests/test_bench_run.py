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
