"""FFF's planning grid on the core's polygon kernel (``lipro_core.geometry.polygons``).

The planner's regions live on a 10 nm grid (``Region.scale``, 1e5 units per mm), coarser
than the Sections' 1 nm: every offset, Boolean and island of perimeters, infill, skins and
gap fill is the kernel's, on this grid's integers. A Section enters planning simplified
within ``resolution`` (PrusaSlicer's gcode_resolution).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from lipro_core.geometry import polygons as kernel
from lipro_core.geometry.polygons import intersect_all

__all__ = [
    "RESOLUTION",
    "Region",
    "intersect_all",
    "polygons",
    "simplified",
    "simplified_rings",
    "to_region",
]

#: default largest distance (mm) a simplified outline strays from the section's
#: (Douglas-Peucker; PrusaSlicer's gcode_resolution); the ``resolution`` setting
RESOLUTION = 0.0125


class Region(kernel.Region):
    """A normalised set of integer rings on FFF's 10 nm planning grid."""

    __slots__ = ()
    scale = 1e5


def simplified(rings: Sequence[np.ndarray], resolution: float = RESOLUTION) -> Region:
    """Rings that already form a normalised region (a Section's: disjoint, oriented),
    simplified within ``resolution`` mm, on the grid; no union."""
    return simplified_rings(rings, resolution, False)[0]


def simplified_rings(
    rings: Sequence[np.ndarray], resolution: float = RESOLUTION, mm: bool = True
) -> tuple[Region, list[np.ndarray]]:
    """``simplified``, and with ``mm`` its rings in mm (the same as its ``rings()``)."""
    paths, out = kernel.on_grid(kernel.simplify_rings(rings, resolution), Region.scale, mm)
    return Region(paths), out


def to_region(rings: Iterable[np.ndarray], resolution: float = RESOLUTION) -> Region:
    """Any float rings (mm) as a Region: simplified, then a non-zero union."""
    ints = simplified([np.asarray(r, dtype=np.float64) for r in rings], resolution)
    return Region(kernel.clip(ints, [], kernel.UNION)) if ints else Region()


def polygons(region: Region) -> np.ndarray:
    """The islands of ``region`` as an array of shapely polygons."""
    return region.polygons()
