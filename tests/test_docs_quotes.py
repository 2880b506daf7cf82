"""The run summary quoted in README.md and docs/cli.md is what the command prints now
(issue 18 item 12): when the G-code changes, this test says which figures to update."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
LIPRO = str(Path(sys.executable).with_name("lipro"))
COMMAND = "$ lipro run --tech fff examples/cube.p3d"


def quoted(doc: Path) -> list[str]:
    """The lines after the quoted command, up to the end of the block."""
    lines = doc.read_text(encoding="utf-8").splitlines()
    start = next(i for i, line in enumerate(lines) if line.strip() == COMMAND)
    indent = lines[start][: len(lines[start]) - len(lines[start].lstrip())]
    block = []
    for line in lines[start + 1 :]:
        if not line.startswith(indent) or not line.strip() or line.strip() == "```":
            break
        block.append(line[len(indent) :])
    return block


@pytest.fixture(scope="module")
def printed(tmp_path_factory) -> list[str]:
    here = tmp_path_factory.mktemp("quote")
    done = subprocess.run(
        [LIPRO, "run", "--tech", "fff", str(ROOT / "examples" / "cube.p3d")],
        cwd=here,
        capture_output=True,
        text=True,
        check=True,
    )
    return done.stdout.splitlines()


@pytest.mark.parametrize("doc", ["README.md", "docs/cli.md"])
def test_the_quoted_cube_summary_is_current(printed, doc):
    assert re.match(r"technology: fff$", printed[0])
    assert quoted(ROOT / doc) == printed, (
        f"{doc} quotes `{COMMAND[2:]}` with another summary; paste what the command prints now"
    )
