"""Placing a model in the build volume: lowest point on z = 0, centred in x/y, or refused."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from lipro_core.errors import ModelError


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
            f"{_size_text(room)}; scale the part down or choose a bigger printer profile"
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
