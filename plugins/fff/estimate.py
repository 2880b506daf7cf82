"""Print-time estimate: a trapezoidal speed profile per move, vectorised.

Each move accelerates at ``accel`` from its entry speed to its feed rate and
decelerates to its exit speed. Inside a polyline the junction speed is the
feed rate times the cosine of the turn (0 at right angles and sharper); a
path starts and ends at rest. A move too short to reach its feed rate peaks
early (triangle profile).
"""

from __future__ import annotations

import numpy as np


def junction_speeds(vectors: np.ndarray, speed: float) -> tuple[np.ndarray, np.ndarray]:
    """Entry and exit speeds of each segment of one polyline (``vectors`` (n, 2))."""
    n = len(vectors)
    v_in = np.zeros(n)
    v_out = np.zeros(n)
    if n > 1:
        a, b = vectors[:-1], vectors[1:]
        den = np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1)
        cos = np.einsum("ij,ij->i", a, b) / np.where(den > 0, den, 1.0)
        vj = speed * np.clip(cos, 0.0, 1.0)
        v_out[:-1] = vj
        v_in[1:] = vj
    return v_in, v_out


def trapezoid_time(
    length: np.ndarray, speed: np.ndarray, v_in: np.ndarray, v_out: np.ndarray, accel: float
) -> float:
    """Total seconds for moves of ``length`` mm at feed ``speed`` mm/s between the given speeds."""
    length = np.asarray(length, dtype=np.float64)
    if not length.size:
        return 0.0
    v = np.asarray(speed, dtype=np.float64) * np.ones_like(length)
    v0 = np.minimum(v_in, v)
    v1 = np.minimum(v_out, v)
    d_acc = (v * v - v0 * v0) / (2 * accel)
    d_dec = (v * v - v1 * v1) / (2 * accel)
    cruise = length - d_acc - d_dec
    full = (v - v0) / accel + (v - v1) / accel + np.maximum(cruise, 0) / v
    peak = np.sqrt(np.maximum((2 * accel * length + v0 * v0 + v1 * v1) / 2, 0))
    tri = np.where(
        peak >= np.maximum(v0, v1),
        (2 * peak - v0 - v1) / accel,
        2 * length / np.maximum(v0 + v1, 1e-9),
    )
    return float(np.where(cruise >= 0, full, tri).sum())
