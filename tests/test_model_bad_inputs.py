"""The bad-input corpus (tests/bad_inputs/cases.toml): every case gives its one exact error."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import pytest

from lipro_core import model
from lipro_core.errors import ModelError

BAD = Path(__file__).parent / "bad_inputs"
CASES = tomllib.loads((BAD / "cases.toml").read_text())["case"]


def _case_id(case: dict) -> str:
    extra = case.get("params")
    return case["file"] + (f"[{extra}]" if extra else "")


@pytest.mark.parametrize("case", CASES, ids=[_case_id(c) for c in CASES])
def test_bad_input_gives_its_one_error(case):
    path = str(BAD / case["file"])
    error = getattr(model, case.get("error", "ModelError"))
    with pytest.raises(ModelError) as info:
        model.load(
            path,
            case.get("params"),
            timeout=case.get("timeout", 10.0),
            memory_mb=case.get("memory_mb", 512),
        )
    assert type(info.value) is error
    text = str(info.value)
    assert "\n" not in text and "Traceback" not in text
    if "message" in case:
        assert text == case["message"].replace("{path}", path)
    else:
        assert re.fullmatch(case["pattern"].replace("{path}", re.escape(path)), text), text


def test_corpus_is_complete():
    used = {c["file"] for c in CASES}
    on_disk = {p.name for p in BAD.iterdir()} - {"cases.toml", "corpus_mesh.py", "__pycache__"}
    assert on_disk <= used, f"files without a case: {sorted(on_disk - used)}"
    assert "missing.p3d" not in on_disk
    assert len(CASES) >= 40
