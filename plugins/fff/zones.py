"""Per-component shells and skins: a layer's region split among the components' zones.

A zone is a component's own cut at the layer with its settings (a P3D script's ``SL``
entry; a modifier's too). ``infill.zoned`` splits a region among them, the later
component winning where they overlap. Here the shells and the skins follow the pieces:

* ``perimeters`` (or ``shell_thickness`` in mm: the fewest loops whose beads lay at
  least that thickness, ``ceil(t / spacing)``) may differ per piece. The loops are those
  of the largest count; loop i is printed only where a piece asks for more than i loops
  (it is cut there into open perimeters), and each piece's fill region is the one of its
  own count, so infill reaches out to where its last loop is.
* ``top_layers`` / ``bottom_layers`` may differ per piece: each piece of the fill region
  is classified against as many layers above and below as it asks for, by the job's
  rule (with ``ensure_vertical_shell_thickness``, against those layers' interiors).

Where no zone changes them, the shells and skins are exactly the job's.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from lipro_fff.clip import Region, intersect_all
from lipro_fff.infill import Zone, zoned
from lipro_fff.perimeters import Shells, shells
from lipro_fff.skins import Window, classify, shell_depth, sparse_width

from lipro_core.geometry.polygons import INTERSECTION, UNION, boolean, clip_lines, offset

#: the settings that change a piece's shells
SHELL_KEYS = ("perimeters", "shell_thickness")
#: the settings that change a piece's skins
SKIN_KEYS = ("top_layers", "bottom_layers")


def perimeter_count(settings: Mapping[str, Any], spacing: float) -> int:
    """``perimeters``, or with ``shell_thickness`` > 0 the fewest loops laying that much."""
    t = float(settings.get("shell_thickness", 0.0) or 0.0)
    if t > 0:
        return max(1, math.ceil(t / spacing - 1e-9))
    return int(settings["perimeters"])


def _by_value(
    region: Region, zones: Sequence[Zone], settings: Mapping[str, Any], key: Any
) -> dict[Any, Region]:
    """``region``'s pieces grouped by ``key(settings of the piece)``."""
    out: dict[Any, Region] = {}
    for piece, own in zoned(region, zones, settings):
        k = key(own)
        out[k] = boolean(out[k], piece, UNION) if k in out else piece
    return out


@dataclass
class ZonedShells:
    """Shells of a region whose pieces ask for different loop counts."""

    shells: Shells
    #: keep[i]: where loop i is printed (None: all round)
    keep: list[Region | None] = field(default_factory=list)


def zoned_shells(
    region: Region,
    zones: Sequence[Zone],
    settings: Mapping[str, Any],
    width: float,
    spacing: float,
    reach: float,
) -> ZonedShells:
    """The region's shells with each zone's loop count (``perimeter_count``)."""
    s = settings
    job = perimeter_count(s, spacing)
    asks = any(k in z[1] for z in zones for k in SHELL_KEYS)
    groups = _by_value(region, zones, s, lambda o: perimeter_count(o, spacing)) if asks else {}
    if len(groups) <= 1:
        count = next(iter(groups), job)
        sh = shells(region, count, width, spacing, reach, s["gap_fill"], s["thin_walls"])
        return ZonedShells(sh, [None] * len(sh.loops))
    top = max(groups)
    gaps, thin = s["gap_fill"], s["thin_walls"]
    each = {c: shells(region, c, width, spacing, reach, gaps, thin) for c in groups}

    def part(kind: str) -> Region:
        return _union([boolean(getattr(each[c], kind), p, INTERSECTION) for c, p in groups.items()])

    out = Shells(loops=each[top].loops, fill=part("fill"), gaps=part("gaps"), thin=part("thin"))
    keep: list[Region | None] = []
    for i in range(len(out.loops)):
        more = [piece for c, piece in groups.items() if c > i]
        keep.append(None if len(more) == len(groups) else _union(more))
    return ZonedShells(out, keep)


def _union(regions: Sequence[Region]) -> Region:
    out = Region()
    for r in regions:
        out = boolean(out, r, UNION)
    return out


def cut_loops(
    loops: list[list[np.ndarray]], keep: Sequence[Region | None]
) -> tuple[list[list[np.ndarray]], list[tuple[int, np.ndarray]]]:
    """(closed loops, open (depth, polyline) pieces): each loop i cut to ``keep[i]``."""
    closed: list[list[np.ndarray]] = []
    loose: list[tuple[int, np.ndarray]] = []
    for i, rings in enumerate(loops):
        area = keep[i] if i < len(keep) else None
        if area is None:
            closed.append(rings)
            continue
        closed.append([])
        if area:
            lines = [np.vstack([r, r[:1]]) for r in rings]
            loose += [(i, p) for p in clip_lines(lines, area)]
    while closed and not closed[-1]:
        closed.pop()
    return closed, loose


def zoned_skins(
    fill: Region,
    zones: Sequence[Zone],
    settings: Mapping[str, Any],
    above: Sequence[Region],
    below: Sequence[Region],
    covered: Region | Window | None,
    radius: float,
) -> dict[str, Region]:
    """``skins.classify`` of ``fill`` with each zone's ``top_layers`` / ``bottom_layers``.

    ``above`` / ``below`` are the sections of the layers up / down, as far as the largest
    count asks; ``covered`` is the job's (its Window or their intersection, or None). A
    piece with counts of its own is compared with those layers' interiors (their
    sections inset by ``shell_depth``) when ``ensure_vertical_shell_thickness`` is on,
    as the job's Window is. ``radius`` is half the bead spacing.
    """
    s = settings
    job = (int(s["top_layers"]), int(s["bottom_layers"]))
    asks = any(k in z[1] for z in zones for k in SKIN_KEYS)
    key = lambda o: (int(o["top_layers"]), int(o["bottom_layers"]))  # noqa: E731
    groups = _by_value(fill, zones, s, key) if asks else {job: fill}
    depth = shell_depth(s) if s["ensure_vertical_shell_thickness"] else 0.0
    inner: dict[int, Region] = {}  # interiors by id(section), computed once

    def interior(r: Region) -> Region:
        if not depth or not r:
            return r
        if id(r) not in inner:
            inner[id(r)] = offset(r, -depth)
        return inner[id(r)]

    out: dict[str, Region] = {}
    for (t, b), piece in groups.items():
        up, down = above[:t], below[:b]
        if (t, b) == job and covered is not None:
            cov = covered
        else:
            reach = [interior(r) for r in (*up, *down)]
            cov = intersect_all(reach) if reach else None
        kinds = classify(
            piece,
            cov,
            up[0] if up else None,
            down[0] if down else None,
            radius,
            s["solid_infill_below_area"],
            sparse_width(s, 2 * radius),
        )
        if len(groups) == 1:
            return kinds
        for kind, region in kinds.items():
            out[kind] = boolean(out[kind], region, UNION) if kind in out else region
    return out
