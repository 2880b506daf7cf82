"""Plugin loading: entry points, origins, the example third-party plugin, isolation of the core."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from importlib import metadata
from pathlib import Path

import pytest

from lipro_core import cli, plugins
from lipro_core.errors import LiproError
from lipro_core.testing import HookSet, TechnologyContract, box_mesh, installed

ROOT = Path(__file__).resolve().parents[1]
HELLO = ROOT / "examples" / "plugins" / "lipro-hello"


def test_importing_lipro_core_imports_no_plugin():
    code = (
        "import sys, lipro_core, lipro_core.plugins, lipro_core.runner, lipro_core.cli; "
        "print(sorted(m for m in sys.modules if m.split('.')[0] in "
        "('lipro_fff', 'lipro_dlp', 'lipro_sim', 'lipro_hello', 'pygame')))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_the_bundled_technologies_come_from_the_lipro_entry_points():
    eps = {ep.name: ep.value for ep in metadata.entry_points(group="lipro")}
    assert {k: eps[k] for k in ("fff", "dlp", "sim")} == {
        "fff": "lipro_fff",
        "dlp": "lipro_dlp",
        "sim": "lipro_sim",
    }
    regs = {r.technology.name: r.origin for r in plugins.registrations()}
    for name in ("fff", "dlp", "sim"):
        assert regs[name].plugin == name and regs[name].entry_point
        assert (regs[name].distribution, regs[name].version) == ("lipro", metadata.version("lipro"))


def test_the_core_sinks_are_registered_as_a_default_plugin():
    sinks = plugins.sinks()
    assert sinks["gcode"].suffixes == (".gcode", ".gco", ".g")
    assert plugins.sink_origins()["gcode"].plugin == "lipro_core.sinks"
    assert "printer" in sinks  # lipro_core.printer.sink, imported lazily


def test_two_plugins_with_one_technology_name_are_an_error():

    from lipro_core.hookspecs import hookimpl
    from lipro_core.testing.box import BoxTechnology, box_plugin

    twin = HookSet(lipro_technologies=hookimpl(lambda: [BoxTechnology()]))
    with (
        installed(box_plugin, "box-a"),
        installed(twin, "box-b"),
        pytest.raises(LiproError, match="two plugins register the technology 'box'"),
    ):
        plugins.technologies()


def test_a_failing_hook_is_recorded_and_skipped():

    from lipro_core.hookspecs import hookimpl

    def boom():
        raise RuntimeError("no licence")

    with installed(HookSet(lipro_technologies=hookimpl(boom)), "moody"):
        assert "fff" in plugins.technologies()
        assert plugins.problems()["moody"] == "lipro_technologies failed (RuntimeError: no licence)"


# -- the example third-party plugin -------------------------------------------------


def test_the_example_declares_its_entry_point():
    meta = tomllib.loads((HELLO / "pyproject.toml").read_text())
    assert meta["project"]["entry-points"]["lipro"] == {"hello": "lipro_hello"}


@pytest.fixture
def hello(monkeypatch):
    """lipro-hello found as if pip had installed it (its source dir on sys.path)."""
    monkeypatch.syspath_prepend(str(HELLO))
    with installed("lipro_hello", "hello", "lipro-hello", "0.1.0"):
        yield


class TestHelloContract(TechnologyContract):
    technology_name = "hello"

    @pytest.fixture(autouse=True)
    def _installed(self, hello):
        yield


def test_hello_is_listed_and_runs(hello, capsys, tmp_path):
    assert cli.main(["plugins"]) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if x.startswith("hello "))
    assert line.split()[:4] == ["hello", "hello", "0.1.0", "lipro-hello"]

    ring = tmp_path / "ring.stl"
    outer, inner = box_mesh((20, 20, 2)), box_mesh((10, 10, 2), (5, 5, 0))
    # a square tube: the inner box, turned inside out, makes the hole
    from lipro_core.geometry.mesh import Mesh

    tube = Mesh(
        [*outer.vertices, *inner.vertices],
        [*outer.faces, *(inner.faces[:, ::-1] + len(outer.vertices))],
    )
    tube.save_stl(ring)
    out = tmp_path / "ring.txt"
    assert (
        cli.main(["run", "--tech", "hello", str(ring), "-o", str(out), "--set", "decimals=1", "-q"])
        == 0
    )
    lines = out.read_text().splitlines()
    assert lines[0] == f"# outline of {ring}"
    assert [x for x in lines if x.startswith("layer")] == [
        "layer 0 z=0.5",
        "layer 1 z=1.0",
        "layer 2 z=1.5",
        "layer 3 z=2.0",
    ]
    contour, hole = lines[2].split(), lines[3].split()
    assert contour[0] == "contour" and hole[0] == "hole"
    assert sorted(contour[1:]) == ["110.0,110.0", "110.0,90.0", "90.0,110.0", "90.0,90.0"]
    assert sorted(hole[1:]) == ["105.0,105.0", "105.0,95.0", "95.0,105.0", "95.0,95.0"]


def test_when_installed_lipro_plugins_shows_hello():
    try:
        metadata.distribution("lipro-hello")
    except metadata.PackageNotFoundError:
        pytest.skip("lipro-hello is not installed (.ci/run installs it)")
    lipro = Path(sys.executable).with_name("lipro")
    out = subprocess.run([str(lipro), "plugins"], capture_output=True, text=True, check=True)
    assert any(
        x.split()[:4] == ["hello", "hello", "0.1.0", "lipro-hello"] for x in out.stdout.splitlines()
    )
