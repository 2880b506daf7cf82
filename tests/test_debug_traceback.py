"""``lipro --debug`` shows the failing script's own traceback, its file and line first
(issue 18 item 8; docs/p3d-models.md)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

LIPRO = str(Path(sys.executable).with_name("lipro"))

SCRIPT = """from lipro_core import *


def wall(n):
    return 10 / n


PL = [wall(0)]
OL = [1]
"""


def run(tmp_path, text, *extra):
    script = tmp_path / "bad.p3d"
    script.write_text(text)
    done = subprocess.run(
        [LIPRO, *extra, "run", "--tech", "fff", str(script), "-o", str(tmp_path / "b.gcode")],
        capture_output=True,
        text=True,
    )
    return script, done


def test_debug_prints_the_scripts_frames_first(tmp_path):
    script, done = run(tmp_path, SCRIPT, "--debug")
    assert done.returncode == 2
    files = re.findall(r'^  File "([^"]+)", line (\d+), in (\S+)$', done.stderr, re.M)
    assert files == [(str(script), "8", "<module>"), (str(script), "5", "wall")]
    lines = done.stderr.splitlines()
    assert lines[-2] == "ZeroDivisionError: division by zero"
    assert lines[-1] == f"lipro: error: {script}, line 5: ZeroDivisionError: division by zero"


def test_without_debug_one_line(tmp_path):
    script, done = run(tmp_path, SCRIPT)
    assert done.stderr == f"lipro: error: {script}, line 5: ZeroDivisionError: division by zero\n"


def test_debug_shows_where_a_syntax_error_is(tmp_path):
    script, done = run(tmp_path, "PL = [\nOL = [1]\n", "--debug")
    assert done.returncode == 2
    assert f'  File "{script}", line 1\n' in done.stderr
    assert "SyntaxError: '[' was never closed" in done.stderr
