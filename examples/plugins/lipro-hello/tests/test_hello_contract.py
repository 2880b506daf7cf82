"""lipro-hello passes LIPRO's technology contract (run once the package is installed)."""

from lipro_core.testing import TechnologyContract


class TestHello(TechnologyContract):
    technology_name = "hello"


def test_a_run_builds_exactly_one_slicer(tmp_path, monkeypatch):
    """The layer count and the plan of ``lipro run --tech hello`` share the Job's Slicer."""
    from lipro_core import cli
    from lipro_core.testing import box_mesh, count_slicers

    built = count_slicers(monkeypatch)
    part, out = tmp_path / "cube.stl", tmp_path / "cube.txt"
    box_mesh((10, 10, 4)).save_stl(part)
    assert cli.main(["-q", "run", "--tech", "hello", str(part), "-o", str(out)]) == 0
    assert len(built) == 1
    assert out.read_text().count("\nlayer ") == 8  # 4 mm in 0.5 mm layers
