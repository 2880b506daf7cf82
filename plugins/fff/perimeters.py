"""Shells: the paper's curve offsets (step 5a) on the polygon kernel, and the gaps they leave.

Loop i's centre line lies ``width/2 + i·spacing`` inside the boundary of the
layer's region, holes included. A part too thin for a loop gets none, never a
self-crossing or doubled-back path: each loop is an opening (shrink a quarter
spacing further, grow it back, clipped to the loop before the opening so a mitred
corner never comes closer to the boundary) that cuts off necks narrower than half
a spacing, and a ring whose mean width (2·area / length) is under half a spacing is dropped.
Loop i+1 is offset from loop i (the same set as offsetting the boundary, since
an opening's erosion is the plain erosion), and the opening is done only where
it changes something: when shrinking loop i by one more spacing changes the area
otherwise than a mitred offset without topology change would (Steiner's formula
``A − L·t + t²·Σ tan(θ/2)``), i.e. some part of it vanished or split. Otherwise
one offset per loop.

What the loops leave uncovered is collected for gap fill (``gapfill.py``):

* ``thin``: the parts of the region too narrow for loop 0 (narrower than
  ``width + spacing/2``);
* ``gaps``: between loop i's inner bead edge (``spacing/2`` inside it) and loop
  i+1's outer bead edge, or the fill region, the areas too narrow for one more loop.

A gap costs two offsets and a Boolean, so it is computed only next to a loop
where that test found a topology change (or a sliver ring was dropped).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from lipro_fff.clip import Region, simplified_rings

from lipro_core.geometry.polygons import (
    DIFFERENCE,
    INTERSECTION,
    boolean,
    offset,
    ring_arrays,
    shoelace,
)

MICRON = 1e-3  # mm


def loop_depth(index: int, width: float, spacing: float) -> float:
    """Distance in mm from the boundary to the centre line of loop ``index`` (0 = outermost)."""
    return width / 2 + index * spacing


@dataclass
class Shells:
    """A region's shells and what they leave for gap fill (regions in clipper units)."""

    loops: list[list[np.ndarray]] = field(default_factory=list)  # loops[i]: rings (mm)
    fill: Region = field(default_factory=Region)  # where infill line centres may go
    gaps: Region = field(default_factory=Region)  # too narrow for another loop
    thin: Region = field(default_factory=Region)  # too narrow for loop 0


def ring_measures(rings: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per ring (mm): signed area, length, and Σ tan(θ/2) over its turns θ (left > 0)."""
    pts, nxt, start = ring_arrays(rings)
    q = pts.take(nxt, axis=0)  # take: several times faster than indexing on small arrays
    edge = q - pts
    area = shoelace(pts, q, start)
    length = np.add.reduceat(np.hypot(edge[:, 0], edge[:, 1]), start)
    out = edge.take(nxt, axis=0)  # the edge leaving each edge's end point
    ex, ey, ox, oy = edge[:, 0], edge[:, 1], out[:, 0], out[:, 1]
    turn = np.arctan2(ex * oy - ey * ox, ex * ox + ey * oy)
    return area, length, np.add.reduceat(np.tan(turn / 2), start)


Measures = tuple[np.ndarray, np.ndarray, np.ndarray]


def _event(measures: Measures, t: float, shrunk: Region, tol: float) -> bool:
    """Whether shrinking rings with these ``ring_measures`` by ``t`` (giving ``shrunk``)
    changed their topology."""
    if not shrunk:
        return True
    area, length, tans = measures
    predicted = float(area.sum() - length.sum() * t + tans.sum() * t * t)
    return abs(shrunk.area - predicted) > tol


def _keep(
    region: Region, min_width: float, rings: list[np.ndarray] | None = None
) -> tuple[Region, list[np.ndarray], bool, Measures]:
    """(rings kept, the same in mm, whether any was dropped, their ``ring_measures``):
    drops outer slivers. ``rings``: the region's rings in mm, if known."""
    if not region:
        return Region(), [], False, (np.zeros(0),) * 3
    rings = region.rings() if rings is None else rings
    area, length, tans = ring_measures(rings)
    keep = (area < 0) | (2 * area >= min_width * length)  # holes always
    if keep.all():
        return region, rings, False, (area, length, tans)
    flags = keep.tolist()
    kept = Region(r for r, k in zip(region, flags, strict=True) if k)
    mm = [r for r, k in zip(rings, flags, strict=True) if k]
    return kept, mm, True, (area[keep], length[keep], tans[keep])


def shells(
    region: Region,
    count: int,
    width: float,
    spacing: float,
    reach: float = 0.0,
    gaps: bool = True,
    thin: bool = True,
) -> Shells:
    """The loops, fill region, gap and thin-wall regions of ``region`` (see the module doc).

    ``fill`` is where infill line centres may go: one spacing inside the
    innermost loop (the bead edges touch), or ``width/2`` inside with no
    shells, grown by ``reach`` (the infill overlap); empty unless all
    ``count`` loops exist somewhere.
    """
    out = Shells()
    if not region:
        return out
    if count == 0:
        out.fill = offset(region, reach - width / 2)
        return out
    r = spacing / 4
    tol = 0.5 * spacing * spacing  # smaller changes cannot hold a gap-fill line
    levels: list[Region] = []  # loop i's rings in clipper units
    flags: set[int] = set()  # i: fill the gap between loops i and i+1 (-1: thin walls)
    x = offset(region, -width / 2)
    if thin and _event(ring_measures(region.rings()), width / 2, x, tol):
        flags.add(-1)
    for i in range(count):
        kept, rings, dropped, measures = _keep(x, spacing / 2)
        if not rings:
            flags.add(i - 1)
            break
        last = i + 1 == count
        step = spacing - reach if last else spacing
        nxt = offset(kept, -step)  # the next loop, or the fill region, before opening
        if _event(measures, step, nxt, tol):  # a part vanished or split: open this loop
            before = kept.area
            # a mitred dilation can push a sharp corner past an edge that vanished in the
            # erosion: clip the opening to the loop it came from (w/2 + i·s inside, exactly)
            # (simplified at 1 µm: the mitres of a fine curve cross the loop every few nm)
            opened = boolean(offset(offset(kept, -r), r), kept, INTERSECTION)
            opened, mm = simplified_rings(opened.rings(), MICRON)
            kept, rings, dropped, _ = _keep(opened, spacing / 2, mm)
            flags.add(i)
            if before - kept.area > tol:  # the opening cut something off
                flags.add(i - 1)
            if not rings:
                break
        if dropped:
            flags.add(i - 1)
        levels.append(kept)
        out.loops.append(rings)
        x = nxt
    if len(levels) == count:
        out.fill = x
    if thin and (-1 in flags):
        outer = offset(levels[0], width / 2) if levels else Region()
        out.thin = boolean(region, outer, DIFFERENCE)
    if gaps:
        for i in sorted(f for f in flags if 0 <= f < len(levels)):
            inner = offset(levels[i], -spacing / 2)
            if i + 1 < len(levels):
                nxt = offset(levels[i + 1], spacing / 2)
            elif i + 1 == count:  # inside the innermost loop: where infill lines fit
                core = offset(levels[i], -(spacing + r))
                nxt = offset(core, r + spacing / 2)
                out.fill = offset(core, r + reach)
            else:
                nxt = Region()
            out.gaps += boolean(inner, nxt, DIFFERENCE)
    return out


def perimeters(
    region: Region, count: int, width: float, spacing: float, reach: float = 0.0
) -> tuple[list[list[np.ndarray]], Region]:
    """(loops, fill): ``loops[i]`` is the rings (mm) of shell i, ``fill`` the region inside."""
    s = shells(region, count, width, spacing, reach, gaps=False, thin=False)
    return s.loops, s.fill
