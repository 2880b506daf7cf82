"""Bad input through the real ``lipro`` command: one clear error, nothing made, nothing sent.

Every case runs as a subprocess (so the exit status, the stderr lines, the absence of a
traceback and the wall time are real; a hang fails the 30 s timeout) and, when it could
reach a machine, once more in-process with ``--port sim``: the virtual printer must then
have executed nothing and must not be heating. Profiles for these cases are in
tests/bad_profiles/; the model/STL corpus is tests/bad_inputs/ (test_model_bad_inputs.py).
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import pytest
from lipro_sim import ports

from lipro_core import cli
from lipro_core.testing import box_mesh

PROFILES = Path(__file__).parent / "bad_profiles"
TIMEOUT = 30.0  # a hang guard, not a timing assertion

POST = """\
from lipro_core import *

height = param("height", 2.0, min=1, max=50, help="post height in mm")
sides = param("sides", 6, min=3, max=24, help="number of sides")
kind = param("kind", "hex", choices=["hex", "round"])
PL = [sweep(polygon(5, sides), polygon(5, sides), np.array([[0, 0, 0], [0, 0, height]]))]
OL = [1]
"""


@dataclass(frozen=True)
class Case:
    id: str
    args: tuple[str, ...]
    says: tuple[str, ...]  # fragments the error line must contain ({X} placeholders)
    code: int = 2
    port: bool = True  # also run in-process with --port sim and check nothing was sent


def P(name: str) -> str:
    return f"{{PROFILES}}/{name}.toml"


RUN = ("run", "--tech", "fff")
CUBE = (*RUN, "{CUBE}")
POSTRUN = (*RUN, "{POST}")

CASES = [
    # ---- profiles (tests/bad_profiles/)
    Case(
        "profile-syntax",
        (*CUBE, "--profile", P("syntax_error")),
        ("{PROFILES}/syntax_error.toml: not valid TOML", "line 4"),
    ),
    Case(
        "profile-no-technology",
        (*CUBE, "--profile", P("no_technology")),
        ("no_technology.toml: missing 'technology = \"NAME\"'", 'for example "fff"'),
    ),
    Case(
        "profile-empty",
        (*CUBE, "--profile", P("empty")),
        ("empty.toml: missing 'technology = \"NAME\"'",),
    ),
    Case(
        "profile-other-technology",
        (*CUBE, "--profile", P("other_technology")),
        ("other_technology.toml is for technology 'dlp', not 'fff'", "choose a fff profile"),
    ),
    Case(
        "profile-unknown-technology",
        (*CUBE, "--profile", P("unknown_technology")),
        ("is for technology 'laser', not 'fff'",),
    ),
    Case(
        "bundled-profile-other-technology",
        (*CUBE, "--profile", "generic-dlp"),
        ("generic-dlp.toml is for technology 'dlp', not 'fff'",),
    ),
    Case(
        "profile-unknown-key",
        (*CUBE, "--profile", P("unknown_key")),
        ("unknown setting 'nozzle_temp' in profile", "did you mean 'nozzle_temperature'?"),
    ),
    Case(
        "profile-setting-at-top-level",
        (*CUBE, "--profile", P("top_level_setting")),
        ("unknown top-level key 'layer_height'", "settings go in [settings]"),
    ),
    Case(
        "profile-settings-not-a-table",
        (*CUBE, "--profile", P("settings_not_a_table")),
        ("'settings' must be a table",),
    ),
    Case(
        "profile-string-for-float",
        (*CUBE, "--profile", P("wrong_type_string")),
        ("setting 'layer_height' (from profile", "'thin' is a str, expected float (0.01 to 1.0)"),
    ),
    Case(
        "profile-number-for-list",
        (*CUBE, "--profile", P("wrong_type_number_for_list")),
        ("setting 'bed_size'", "220 is a int, expected list"),
    ),
    Case(
        "profile-bool-for-int",
        (*CUBE, "--profile", P("wrong_type_bool")),
        ("setting 'perimeters'", "True is a bool, expected int (0 to 50)"),
    ),
    Case(
        "profile-float-for-int",
        (*CUBE, "--profile", P("wrong_type_float_for_int")),
        ("setting 'perimeters'", "2.5 is a float, expected int (0 to 50)"),
    ),
    Case(
        "profile-negative-bed-size",
        (*CUBE, "--profile", P("negative_bed_size")),
        ("setting 'bed_size' (from profile", "-220 mm is out of range; valid: 1 to 10000 mm"),
    ),
    Case(
        "profile-negative-layer-height",
        (*CUBE, "--profile", P("negative_layer_height")),
        ("negative_layer_height.toml", "-0.2 mm is out of range; valid: 0.01 to 1.0 mm"),
    ),
    Case(
        "profile-nan",
        (*CUBE, "--profile", P("nan_layer_height")),
        ("setting 'layer_height' (from profile", "nan is not a finite number"),
    ),
    Case(
        "profile-nozzle-above-its-maximum",
        (*CUBE, "--profile", P("nozzle_above_maximum")),
        ("setting 'nozzle_temperature': 280.0 °C is above max_nozzle_temperature 260.0 °C",),
    ),
    Case(
        "profile-bed-above-its-maximum",
        (*CUBE, "--profile", P("bed_above_maximum")),
        ("setting 'bed_temperature': 120.0 °C is above max_bed_temperature 110.0 °C",),
    ),
    Case(
        "profile-bed-size-one-number",
        (*CUBE, "--profile", P("bed_size_one_number")),
        ("setting 'bed_size'", "two numbers"),
    ),
    Case(
        "profile-start-gcode-too-hot",
        (*CUBE, "--profile", P("start_gcode_too_hot")),
        ("refused 'M104 S300': 300 °C is above max_nozzle_temperature 260 °C",),
        code=3,
    ),
    Case(
        "profile-start-gcode-too-fast",
        (*CUBE, "--profile", P("start_gcode_too_fast")),
        ("refused 'G1 X10 F99000'", "above max_speed 300 mm/s"),
        code=3,
    ),
    Case(
        "profile-end-gcode-outside-the-volume",
        (*CUBE, "--profile", P("end_gcode_outside_volume")),
        ("refused 'G0 X500 Y10 F3000': X would go to 500 mm", "X 0..220 mm"),
        code=3,
    ),
    Case(
        "profile-not-utf8",
        (*CUBE, "--profile", P("not_utf8")),
        ("not_utf8.toml: cannot be read",),
    ),
    Case(
        "dlp-profile-bad-choice",
        ("run", "--tech", "dlp", "{CUBE}", "--profile", P("dlp_bad_rotate")),
        ("setting 'image_rotate' (from profile", "45 is not allowed; valid: one of 0, 90, 180"),
    ),
    Case(
        "profile-name-unknown",
        (*CUBE, "--profile", "nope"),
        ("unknown profile 'nope'; bundled profiles: ", "generic-dlp, generic-marlin"),
    ),
    Case(
        "profile-path-missing",
        (*CUBE, "--profile", "{TMP}/missing.toml"),
        ("profile {TMP}/missing.toml: no such file",),
    ),
    Case(
        "profile-path-is-a-directory",
        (*CUBE, "--profile", "{PROFILES}/"),
        ("is a directory, expected a .toml file",),
    ),
    # ---- -D parameters
    Case(
        "define-without-equals", (*POSTRUN, "-D", "height"), ("-D 'height': expected name=value",)
    ),
    Case(
        "define-unknown-name",
        (*POSTRUN, "-D", "nope=1"),
        ("has no parameter 'nope'; its parameters are height, sides, kind",),
    ),
    Case(
        "define-wrong-type",
        (*POSTRUN, "-D", "sides=2.5"),
        ("-D sides=2.5: '2.5' is not a valid int", "an int from 3 to 24"),
    ),
    Case(
        "define-out-of-range",
        (*POSTRUN, "-D", "height=100"),
        ("-D height=100: 100.0 is out of range", "a number from 1 to 50"),
    ),
    Case(
        "define-not-a-choice",
        (*POSTRUN, "-D", "kind=square"),
        ("'square' is not allowed", "one of 'hex', 'round'"),
    ),
    Case("define-on-an-stl", (*CUBE, "-D", "height=3"), ("has no parameter 'height'",)),
    # ---- --set
    Case(
        "set-unknown-key",
        (*CUBE, "--set", "nozzle_temp=200"),
        ("unknown setting 'nozzle_temp' in --set", "did you mean 'nozzle_temperature'?"),
    ),
    Case("set-without-equals", (*CUBE, "--set", "layer_height"), ("expected key=value",)),
    Case(
        "set-wrong-type",
        (*CUBE, "--set", "perimeters=many"),
        ("setting 'perimeters': 'many' is not a valid int; expected 0 to 50",),
    ),
    Case(
        "set-out-of-range",
        (*CUBE, "--set", "layer_height=-1"),
        ("setting 'layer_height' (from --set): -1.0 mm is out of range; valid: 0.01 to 1.0",),
    ),
    Case(
        "set-bad-bool",
        (*CUBE, "--set", "center=maybe"),
        (
            "setting 'center': 'maybe' is not a valid bool; "
            "expected yes/no, on/off, true/false or 1/0",
        ),
    ),
    Case(
        "set-speed-above-max-speed",
        (*CUBE, "--set", "print_speed=400"),
        ("setting 'print_speed': 400.0 mm/s is above max_speed 300.0 mm/s",),
    ),
    Case(
        "set-start-gcode-bad-placeholder",
        (*CUBE, "--set", "start_gcode=M104 S{"),
        ("setting 'start_gcode': bad template", "write {{ and }} for literal braces"),
    ),
    # ---- --layers / --resume-from
    Case("layers-not-a-range", (*CUBE, "--layers", "5"), ("argument --layers: expected A:B",)),
    Case(
        "layers-reversed",
        (*CUBE, "--layers", "5:2"),
        ("--layers 5:2: the model has 10 layers; valid is A:B with 0 <= A < B <= 10",),
    ),
    Case(
        "layers-beyond-the-count",
        (*CUBE, "--layers", "0:99"),
        ("--layers 0:99: the model has 10 layers",),
    ),
    Case(
        "layers-negative",
        (*CUBE, "--layers=-1:3"),
        ("argument --layers: layer numbers start at 0",),
    ),
    Case(
        "resume-beyond-the-count",
        (*CUBE, "--resume-from", "10"),
        ("--resume-from 10: the model has 10 layers (0 to 9)",),
    ),
    # ---- model, technology, output
    Case(
        "part-larger-than-the-volume",
        (*RUN, "{BIG}"),
        ("big.stl: the part is 300 x 10 x 2 mm but the build volume is 220 x 220 x 250 mm",),
    ),
    Case(
        "part-larger-than-a-set-volume",
        (*CUBE, "--set", "bed_size=8,8"),
        ("the part is 10 x 10 x 2 mm but the build volume is 8 x 8 x 250 mm",),
    ),
    Case(
        "unknown-technology",
        ("run", "--tech", "laser", "{CUBE}"),
        ("unknown technology 'laser'; installed: dlp, fff, ",),
    ),
    Case("missing-technology", ("run", "{CUBE}"), ("required: --tech",)),
    Case("missing-model", (*RUN, "{TMP}/missing.stl"), ("{TMP}/missing.stl: no such file",)),
    Case(
        "model-is-a-directory",
        (*RUN, "{TMP}"),
        ("is a directory, expected a .p3d script or an .stl file",),
    ),
    Case(
        "unknown-model-extension",
        (*RUN, "{TMP}/part.obj"),
        ("part.obj: unknown model type '.obj'; expected a .p3d script or an .stl file",),
    ),
    Case(
        "unknown-output-suffix",
        (*CUBE, "-o", "{TMP}/part.pdf"),
        ("-o {TMP}/part.pdf: technology 'fff' cannot write that kind of file", ".gcode"),
        port=False,
    ),
    # ---- ports
    Case(
        "port-does-not-exist",
        (*CUBE, "--port", "/dev/ttyNOPE"),
        ("cannot open the printer port '/dev/ttyNOPE': it does not exist",),
        code=3,
        port=False,
    ),
    Case(
        "port-answers-garbage",
        (*CUBE, "--port", "{JUNK}"),
        ("answers but not in Marlin's protocol", "baud rate (setting baudrate)"),
        code=3,
        port=False,
    ),
    Case(
        "sim-port-bad-fault",
        (*CUBE, "--port", "sim:?meltdown=1"),
        ("unknown sim printer fault 'meltdown'; valid: checksum_error",),
        port=False,
    ),
]


def _lipro() -> list[str]:
    exe = Path(sys.executable).with_name("lipro")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "lipro_core.cli"]


class JunkPort:
    """A pseudo-terminal whose far end sends line noise and records what it receives."""

    def __init__(self):
        import tty

        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        self.path = os.ttyname(self.slave)
        self.received = bytearray()
        self._stop = threading.Event()
        self._threads = [threading.Thread(target=f, daemon=True) for f in (self._pump, self._drain)]
        for t in self._threads:
            t.start()

    def _pump(self):
        while not self._stop.wait(0.01):
            try:
                os.write(self.master, b"\x8f\x13~~ #\xff 12,7 ;; \n")
            except OSError:
                return

    def _drain(self):
        import select

        while not self._stop.is_set():
            if select.select([self.master], [], [], 0.05)[0]:
                try:
                    self.received += os.read(self.master, 4096)
                except OSError:
                    return

    def close(self):
        self._stop.set()
        for t in self._threads:
            t.join(1)
        os.close(self.master)
        os.close(self.slave)


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    """The files the cases name: a small cube, a too-big bar, a P3D post, a .obj."""
    tmp = tmp_path_factory.mktemp("robust")
    box_mesh((10, 10, 2)).save_stl(tmp / "cube.stl")
    box_mesh((300, 10, 2)).save_stl(tmp / "big.stl")
    (tmp / "post.p3d").write_text(POST)
    (tmp / "part.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    junk = JunkPort()
    names = {
        "CUBE": tmp / "cube.stl",
        "BIG": tmp / "big.stl",
        "POST": tmp / "post.p3d",
        "TMP": tmp,
        "PROFILES": PROFILES,
        "JUNK": junk.path,
    }
    yield tmp, {k: str(v) for k, v in names.items()}, junk
    junk.close()


def _fill(text: str, names: dict[str, str]) -> str:
    for key, value in names.items():
        text = text.replace("{" + key + "}", value)
    return text


@pytest.fixture(scope="module")
def results(world):
    """Every case as a subprocess, two at a time: id -> (status, stdout, stderr, seconds, cwd)."""
    tmp, names, _ = world

    def one(case: Case):
        cwd = tmp / "cwd" / case.id
        cwd.mkdir(parents=True)
        args = [_fill(a, names) for a in case.args]
        t0 = time.monotonic()
        proc = subprocess.run(
            _lipro() + args, cwd=cwd, capture_output=True, text=True, timeout=TIMEOUT
        )
        return case.id, (proc.returncode, proc.stdout, proc.stderr, time.monotonic() - t0, cwd)

    with ThreadPoolExecutor(max_workers=max(2, os.cpu_count() or 2)) as pool:
        return dict(pool.map(one, CASES))


def test_the_cli_corpus_is_big_enough():
    ids = [c.id for c in CASES]
    assert len(ids) == len(set(ids)) and len(ids) >= 30
    used = {
        Path(a).stem
        for c in CASES
        for a in c.args
        if a.startswith("{PROFILES}/") and a.endswith(".toml")
    }
    assert used == {p.stem for p in PROFILES.glob("*.toml")}


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input_through_the_lipro_command(case, results, world):
    _, names, _ = world
    status, out, err, _, cwd = results[case.id]
    lines = err.splitlines()
    assert "Traceback" not in err + out
    assert status == case.code, err
    assert 1 <= len(lines) <= 3 and lines[-1].startswith("lipro: error: "), err
    for fragment in case.says:
        assert _fill(fragment, names) in lines[-1], lines[-1]
    assert list(cwd.iterdir()) == [], "a failed job must leave no output file"


@pytest.mark.parametrize("case", [c for c in CASES if c.port], ids=[c.id for c in CASES if c.port])
def test_bad_input_sends_nothing_to_a_printer(case, world, capsys):
    _, names, _ = world
    ports._last.clear()
    args = [_fill(a, names) for a in case.args] + ["--port", "sim"]
    status = cli.main(args)
    _, err = capsys.readouterr()
    assert status not in (0, 1) and err.splitlines()[-1].startswith("lipro: error: "), err
    printer = ports.last_printer()
    if printer is not None:
        assert [cmd for _, cmd in printer.log if not cmd.startswith("M110")] == []
        assert printer.state.nozzle_target == printer.state.bed_target == 0.0
        assert not printer.state.homed


def test_a_garbage_port_got_at_most_the_handshake(results, world):
    _, _, junk = world
    assert results["port-answers-garbage"][0] == 3
    sent = bytes(junk.received).replace(b"\r", b"\n").split(b"\n")
    assert [s for s in sent if s.strip() and not s.startswith(b"N0 M110")] == []


def test_help_and_good_input_still_work(world):
    """The control case: the same command and files succeed when nothing is wrong."""
    tmp, names, _ = world
    out = tmp / "good.gcode"
    proc = subprocess.run(
        _lipro() + ["run", "--tech", "fff", names["CUBE"], "-o", str(out), "-q"],
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
    )
    assert (proc.returncode, proc.stderr) == (0, "")
    assert out.read_text().count(";LAYER:") == 10
