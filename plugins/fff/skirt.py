"""The skirt: loops around the first layer that prime the nozzle before the part starts.

As PrusaSlicer draws it: ``skirts`` loops around the convex hull of layer 0, the innermost
centre line ``skirt_distance + line_width/2`` out from the hull (so its bead edge is
``skirt_distance`` from the part; 0 makes a brim that touches it), the next ones one bead
spacing further out; printed first, outermost first, on layer 0 only.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import shapely

from lipro_core.errors import SettingsError

#: segments per quarter circle of a loop's rounded corners
QUAD_SEGS = 8


def reach(count: int, distance: float, width: float, spacing: float) -> float:
    """How far the skirt's outer bead edge lies outside the hull (mm; 0 without a skirt)."""
    return distance + width + (count - 1) * spacing if count > 0 else 0.0


def loops(
    parts: Sequence[shapely.Polygon], count: int, distance: float, width: float, spacing: float
) -> list[np.ndarray]:
    """The skirt's closed centre lines (counter-clockwise, outermost first)."""
    if count <= 0 or not parts:
        return []
    hull = shapely.convex_hull(shapely.MultiPolygon(list(parts)))
    out = []
    for i in reversed(range(count)):
        grown = shapely.buffer(hull, distance + width / 2 + i * spacing, quad_segs=QUAD_SEGS)
        ring = shapely.geometry.polygon.orient(grown, 1.0).exterior
        out.append(np.asarray(ring.coords)[:-1])
    return out


def check_fits(bounds: np.ndarray, margin: float, bed: Sequence[float]) -> None:
    """Refuse a skirt that would leave the bed: ``bounds`` are layer 0's [[x0, y0], [x1, y1]]."""
    lo, hi = np.asarray(bounds[0]) - margin, np.asarray(bounds[1]) + margin
    if (lo < 0).any() or (hi > np.asarray(bed)).any():
        raise SettingsError(
            f"the skirt would reach x {lo[0]:.1f}..{hi[0]:.1f} mm, y {lo[1]:.1f}..{hi[1]:.1f} mm, "
            f"outside the {bed[0]:g} x {bed[1]:g} mm bed; set fewer skirts, a smaller "
            "skirt_distance, or skirts=0"
        )
