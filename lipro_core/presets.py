"""Presets: named parameter sets beside a script, in OpenSCAD's Customizer format.

``NAME.p3d`` keeps its presets in ``NAME.p3d.json``::

    {"fileFormatVersion": "1", "parameterSets": {"small": {"diameter": "50", "blades": "6"}}}

Values are strings (or JSON numbers and booleans, which OpenSCAD also writes); they are parsed
like ``-D name=value``. ``lipro run --preset small`` uses the set named ``small`` from the file
beside the script, ``--preset-file FILE`` another file.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from lipro_core.model import ParamError


def preset_file(script: str | os.PathLike) -> Path:
    """The presets file of a script: ``NAME.p3d`` -> ``NAME.p3d.json`` beside it."""
    p = Path(script)
    return p.with_name(p.name + ".json")


def read(path: str | os.PathLike) -> dict[str, Any]:
    """A presets file's contents, checked (``fileFormatVersion`` and ``parameterSets``)."""
    p = Path(path)
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ParamError(f"{p}: cannot read the presets file ({exc.strerror or exc})") from None
    except ValueError as exc:
        raise ParamError(f"{p}: not JSON ({exc})") from None
    sets = data.get("parameterSets") if isinstance(data, dict) else None
    if not isinstance(sets, dict) or not all(isinstance(v, dict) for v in sets.values()):
        raise ParamError(
            f'{p}: expected {{"fileFormatVersion": "1", "parameterSets": {{"NAME": '
            f'{{"param": "value"}}}}}} (OpenSCAD Customizer format)'
        )
    for name, values in sets.items():
        for key, value in values.items():
            if not isinstance(value, (str, int, float, bool)):
                raise ParamError(
                    f"{p}: preset {name!r}: {key} has the value {value!r}; use a string, "
                    f"number or boolean"
                )
    return {"fileFormatVersion": str(data.get("fileFormatVersion", "1")), "parameterSets": sets}


def values(
    script: str | os.PathLike, name: str, path: str | os.PathLike | None = None
) -> dict[str, str]:
    """The parameter set ``name`` as ``-D`` strings, from ``path`` or the script's own file."""
    p = Path(path) if path is not None else preset_file(script)
    if path is None and not p.exists():
        raise ParamError(
            f"--preset {name}: {p} does not exist; save presets there or give --preset-file FILE"
        )
    sets = read(p)["parameterSets"]
    if name not in sets:
        names = ", ".join(sorted(sets)) or "none"
        raise ParamError(f"--preset {name}: {p} has no preset {name!r}; its presets: {names}")
    return {k: _text(v) for k, v in sets[name].items()}


def _text(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)
