"""Shells: the paper's curve offsets (step 5a), with pyclipper.

Loop i's centre line lies ``width/2 + i·spacing`` inside the boundary of the
layer's region, holes included. A part too thin for a loop gets none, never a
self-crossing or doubled-back path: each offset is an opening (shrink a quarter
spacing further, grow it back) that cuts off necks narrower than half a spacing,
and a ring whose mean width (2·area / length) is under half a spacing is dropped.
"""

from __future__ import annotations

import numpy as np
from lipro_fff.clip import Region, offset, ring_arrays, to_mm


def loop_depth(index: int, width: float, spacing: float) -> float:
    """Distance in mm from the boundary to the centre line of loop ``index`` (0 = outermost)."""
    return width / 2 + index * spacing


def _rings(region: Region, min_width: float) -> list[np.ndarray]:
    rings = [to_mm(r) for r in region]
    if not rings:
        return []
    pts, nxt, start = ring_arrays(rings)
    q = pts[nxt]
    area = 0.5 * np.add.reduceat(pts[:, 0] * q[:, 1] - pts[:, 1] * q[:, 0], start)
    length = np.add.reduceat(np.hypot(*(q - pts).T), start)
    keep = (area < 0) | (2 * area >= min_width * length)  # holes always, outers unless slivers
    return [r for r, k in zip(rings, keep.tolist(), strict=True) if k]


def perimeters(
    region: Region, count: int, width: float, spacing: float, reach: float = 0.0
) -> tuple[list[list[np.ndarray]], Region]:
    """(loops, fill): ``loops[i]`` is the rings (mm) of shell i, ``fill`` the region inside.

    ``fill`` is where infill line centres may go: one spacing inside the
    innermost loop (the bead edges touch), or ``width/2`` inside with no
    shells, grown by ``reach`` (the infill overlap).
    """
    loops: list[list[np.ndarray]] = []
    for i in range(count):
        eroded = offset(region, -(loop_depth(i, width, spacing) + spacing / 4))
        rings = _rings(offset(eroded, spacing / 4), spacing / 2)
        if not rings:
            break
        loops.append(rings)
    depth = loop_depth(count, width, spacing) if count else width / 2
    fill = offset(region, reach - depth) if len(loops) == count else []
    return loops, fill
