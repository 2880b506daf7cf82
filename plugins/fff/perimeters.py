"""Shells: the paper's curve offsets (step 5a), with pyclipper.

Loop i's centre line lies ``width/2 + i·spacing`` inside the island's
boundary, holes included; what is left inside the last loop is the fill
region. A part too thin for a loop gets none (never a self-crossing path):
each offset is an *opening* that drops slivers narrower than spacing/2.
"""

from __future__ import annotations

from lipro_fff.clip import Region, opening


def loop_depth(index: int, width: float, spacing: float) -> float:
    """Distance in mm from the boundary to the centre line of loop ``index`` (0 = outermost)."""
    return width / 2 + index * spacing


def perimeters(
    island: Region, count: int, width: float, spacing: float
) -> tuple[list[Region], Region]:
    """(loops, fill): ``loops[i]`` is the rings of shell i, ``fill`` the region inside them.

    ``fill`` is where infill line centres may go: one spacing inside the
    innermost loop (the bead edges touch), or ``width/2`` inside with no shells.
    """
    sliver = spacing / 4
    loops: list[Region] = []
    for i in range(count):
        rings = opening(island, loop_depth(i, width, spacing), sliver)
        if not rings:
            break
        loops.append(rings)
    depth = loop_depth(count, width, spacing) if count else width / 2
    fill = opening(island, depth, sliver) if len(loops) == count else []
    return loops, fill
