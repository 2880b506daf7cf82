"""Placing a model in the build volume: mirrored, scaled and rotated as the ``mirror``,
``scale`` and ``rotate`` settings say (``orient``), then lowest point on z = 0, centred in
x/y, or refused (``place``)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from lipro_core.errors import ModelError, SettingsError


def _size_text(v: Sequence[float]) -> str:
    return " x ".join(f"{x:g}" for x in np.round(np.asarray(v, dtype=float), 3)) + " mm"


def place(model: Any, volume: np.ndarray, center: bool = True) -> Any:
    """The model moved so its lowest point is on z = 0 and, if ``center``, its XY
    bounding box is centred in the build volume's; refused when it does not fit."""
    if not getattr(model, "components", ()):
        raise ModelError(f"{model.source or 'the model'}: the model has no components to make")
    bounds = np.asarray(model.bounds, dtype=float)
    vol = np.asarray(volume, dtype=float)
    size, room = bounds[1] - bounds[0], vol[1] - vol[0]
    if np.any(size > room + 1e-9):
        raise ModelError(
            f"{model.source or 'the part'}: the part is {_size_text(size)} but the build volume is "
            f"{_size_text(room)}; scale the part down (--set scale=0.5) or choose a bigger printer "
            "profile"
        )
    shift = np.array([0.0, 0.0, -bounds[0, 2]])
    if center:
        shift[:2] = (vol[0, :2] + vol[1, :2]) / 2 - (bounds[0, :2] + bounds[1, :2]) / 2
    placed = bounds + shift
    lo, hi = placed[0] < vol[0] - 1e-9, placed[1] > vol[1] + 1e-9
    if np.any(lo | hi):
        axis = "xyz"[int(np.argmax(lo | hi))]
        i = "xyz".index(axis)
        raise ModelError(
            f"{model.source or 'the part'}: the part spans {axis} "
            f"{placed[0, i]:g}..{placed[1, i]:g} mm, outside the build volume's {axis} "
            f"{vol[0, i]:g}..{vol[1, i]:g} mm"
            + ("" if center else " (remove --set center=false to centre it)")
        )
    if not np.any(shift):
        return model
    return model.translated(*shift)


def _three(values: Sequence[float], name: str, one: str) -> np.ndarray:
    """``[v]`` -> per-axis values (``one``: how a single value applies), ``[x, y, z]`` as is."""
    v = [float(x) for x in values]
    if len(v) == 3:
        return np.array(v)
    if len(v) == 1:
        return np.array([v[0]] * 3) if one == "all" else np.array([0.0, 0.0, v[0]])
    raise SettingsError(
        f"setting {name!r}: expected one value or three (x,y,z), got {len(v)}: "
        + ",".join(f"{x:g}" for x in v)
    )


def orientation(settings: Mapping[str, Any]) -> np.ndarray:
    """The 3 × 3 matrix of the ``scale``, ``rotate`` (x, then y, then z) and ``mirror``
    settings: mirror first, then scale, then rotate."""
    matrix = np.eye(3)
    axis = str(settings.get("mirror", "none"))
    if axis in ("x", "y", "z"):
        matrix[("xyz".index(axis),) * 2] = -1.0
    matrix = np.diag(_three(settings.get("scale", [1.0]), "scale", "all")) @ matrix
    for i, degrees in enumerate(_three(settings.get("rotate", [0.0]), "rotate", "z")):
        if degrees:
            c, s = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
            j, k = [a for a in range(3) if a != i]
            turn = np.eye(3)
            turn[j, j], turn[j, k], turn[k, j], turn[k, k] = c, -s, s, c
            matrix = turn @ matrix
    return matrix


def orient(model: Any, settings: Mapping[str, Any]) -> Any:
    """The model with ``orientation(settings)`` applied to every vertex (faces turned over
    when it mirrors, so normals stay outward); the model itself when it is the identity."""
    matrix = orientation(settings)
    if np.allclose(matrix, np.eye(3)):
        return model
    comps = tuple(replace(c, mesh=c.mesh.moved(matrix)) for c in model.components)
    return type(model)(comps, model.params, model.source)


def describe(settings: Mapping[str, Any]) -> str:
    """``scale 2, rotate x 90°, mirror x`` for the run summary; "" when nothing is changed."""
    parts = []
    scale = [float(x) for x in settings.get("scale", [1.0])]
    if any(x != 1.0 for x in scale):
        parts.append("scale " + ",".join(f"{x:g}" for x in scale))
    rotate = [float(x) for x in settings.get("rotate", [0.0])]
    if any(rotate):
        named = zip("xyz", rotate, strict=True) if len(rotate) == 3 else [("z", rotate[0])]
        parts.append("rotate " + " ".join(f"{a} {d:g}°" for a, d in named if d))
    if settings.get("mirror", "none") != "none":
        parts.append(f"mirror {settings['mirror']}")
    return ", ".join(parts)
