"""Planar profiles and guide curves. PLACEHOLDER: being implemented (issue 2)."""

from __future__ import annotations

import numpy as np


def polygon(radius: float, n: int, start_angle: float = 0.0) -> np.ndarray:
    """Regular n-gon of circumradius ``radius``, CCW, first vertex at ``start_angle`` degrees."""
    a = np.radians(start_angle) + 2 * np.pi * np.arange(int(n)) / int(n)
    return np.column_stack([radius * np.cos(a), radius * np.sin(a)])


def circle(r: float, n: int = 64) -> np.ndarray:
    return polygon(r, n)


def rectangle(w: float, h: float) -> np.ndarray:
    return np.array([[-w / 2, -h / 2], [w / 2, -h / 2], [w / 2, h / 2], [-w / 2, h / 2]], float)


def load(path, name=None):
    raise NotImplementedError("profiles.load is being implemented (issue 2)")


Load = load
