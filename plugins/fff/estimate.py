"""Print-time estimate: a trapezoidal speed profile per move, vectorised.

Each move accelerates at ``accel`` from its entry speed to its feed rate and
decelerates to its exit speed. Inside a polyline the junction speed is the
feed rate times the cosine of the turn (0 at right angles and sharper); a
path starts and ends at rest. A move too short to reach its feed rate peaks
early (triangle profile).
"""

from __future__ import annotations

import numpy as np


def junction_speeds(
    vectors: np.ndarray, speed: np.ndarray, joined: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Entry and exit speeds of consecutive moves ``vectors`` (n, 2) at feed rates ``speed``.

    ``joined[i]`` False marks move i as not part of a polyline (it and its
    neighbours stop at rest there); default: one polyline.
    """
    n = len(vectors)
    speed = np.broadcast_to(np.asarray(speed, dtype=np.float64), (n,))
    v_in = np.zeros(n)
    v_out = np.zeros(n)
    if n > 1:
        a, b = vectors[:-1], vectors[1:]
        length = np.hypot(vectors[:, 0], vectors[:, 1])
        den = length[:-1] * length[1:]
        cos = np.einsum("ij,ij->i", a, b) / np.where(den > 0, den, 1.0)
        if joined is not None:
            cos = np.where(joined[:-1] & joined[1:], cos, 0.0)
        vj = np.minimum(speed[:-1], speed[1:]) * np.clip(cos, 0.0, 1.0)
        v_out[:-1] = vj
        v_in[1:] = vj
    return v_in, v_out


def trapezoid_time(
    length: np.ndarray, speed: np.ndarray, v_in: np.ndarray, v_out: np.ndarray, accel: float
) -> float:
    """Total seconds for moves of ``length`` mm at feed ``speed`` mm/s between the given speeds."""
    return float(move_times(length, speed, v_in, v_out, accel).sum())


def move_times(
    length: np.ndarray, speed: np.ndarray, v_in: np.ndarray, v_out: np.ndarray, accel: float
) -> np.ndarray:
    """Seconds of each move of ``length`` mm at feed ``speed`` mm/s between the given speeds."""
    length = np.asarray(length, dtype=np.float64)
    if not length.size:
        return np.zeros(0)
    v = np.asarray(speed, dtype=np.float64) * np.ones_like(length)
    v0 = np.minimum(v_in, v)
    v1 = np.minimum(v_out, v)
    vv, vv0, vv1 = v * v, v0 * v0, v1 * v1
    d_acc = (vv - vv0) / (2 * accel)
    d_dec = (vv - vv1) / (2 * accel)
    cruise = length - d_acc - d_dec
    full = (v - v0) / accel + (v - v1) / accel + np.maximum(cruise, 0) / v
    peak = np.sqrt(np.maximum((2 * accel * length + vv0 + vv1) / 2, 0))
    tri = np.where(
        peak >= np.maximum(v0, v1),
        (2 * peak - v0 - v1) / accel,
        2 * length / np.maximum(v0 + v1, 1e-9),
    )
    return np.where(cruise >= 0, full, tri)
