"""Job records: what ``lipro resume FILE`` needs to continue a stopped machine job exactly.

When a job on a machine (``--port``) stops before its last layer, ``lipro run`` writes
``MODEL-STEM.lipro-job.json`` beside the model (or, if that folder is read-only, in the data
folder ``$XDG_DATA_HOME/lipro/jobs``): the model's path and SHA-256, the technology,
``-D`` parameters, profile, ``--set`` overrides, port and the layer to resume at.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

from lipro_core.errors import SettingsError

SUFFIX = ".lipro-job.json"
VERSION = 1


def file_hash(path: str | Path) -> str:
    """The SHA-256 of a file, as hex."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def data_dir() -> Path:
    """Where records go when the model's folder cannot take one."""
    base = os.environ.get("XDG_DATA_HOME") or Path.home() / ".local" / "share"
    return Path(base) / "lipro" / "jobs"


def write(model: str | Path, **job: Any) -> Path:
    """Write the record of a stopped job on ``model``; its path."""
    model = Path(model).resolve()
    record = {"version": VERSION, "model": str(model), "sha256": file_hash(model), **job}
    text = json.dumps(record, indent=2, sort_keys=True) + "\n"
    for folder in (model.parent, data_dir()):
        path = folder / (model.stem + SUFFIX)
        try:
            folder.mkdir(parents=True, exist_ok=True)
            path.write_text(text, encoding="utf-8")
            return path
        except OSError:
            continue
    raise SettingsError(f"could not write the job record of {model} beside it or in {data_dir()}")


def read(path: str | Path, force: bool = False) -> dict:
    """A job record, checked: the model must be unchanged (its SHA-256) unless ``force``."""
    try:
        record = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise SettingsError(f"{path}: not a readable LIPRO job record ({exc})") from None
    needed = ("model", "sha256", "technology", "port", "resume_from")
    if not isinstance(record, dict) or any(k not in record for k in needed):
        raise SettingsError(f"{path}: not a LIPRO job record (it needs {', '.join(needed)})")
    model = Path(record["model"])
    if not model.is_file():
        raise SettingsError(f"{path}: the model {model} is not there any more")
    if not force and file_hash(model) != record["sha256"]:
        raise SettingsError(
            f"{path}: the model {model} has changed since the job stopped, so its layers may "
            "differ; start again with `lipro run`, or resume anyway with --force"
        )
    return record
