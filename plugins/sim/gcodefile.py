"""Read a G-code file's extrusions back as beads, layer by layer, for the deposition check.

Layers are the file's ``;LAYER:n`` markers where it has them (moves before the first
marker, a priming line, belong to none), else the distinct Z heights of its extruding
moves, lowest first. Moves are G0/G1 with X Y Z E F words, and G2/G3 arcs in the XY plane
(G17), with the centre as I J (offsets from the start) or a radius R (negative: the arc
longer than half a turn), read as chords within ``ARC_TOLERANCE`` of the arc, Z and E
shared out along them; an arc in another plane (G18/G19) is refused. XYZ absolute (G90)
or relative (G91), E absolute (M82) or relative (M83, and G91 until M82/M83), ``G92 E``
resets the E position. A move extrudes when it goes forward in E and in X/Y; its kind is the
``;TYPE:`` comment in force (PrusaSlicer's or Cura's names), ``infill`` without one.

A bead's width comes from the plastic it lays per mm, by the flow model of
``lipro_fff.flow``: a bead of width w and height h has the cross-section
(w - h)·h + π·(h/2)² = spacing·h, spacing = w - h·(1 - π/4); so
w = E per mm × filament area / h + h·(1 - π/4). The height is given by the caller (the
model's layer height), so a layer lost from the file does not change its neighbours' beads.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path as FilePath

import numpy as np

from lipro_core.errors import LiproError
from lipro_core.toolpath import Path

#: ``;TYPE:`` names (PrusaSlicer's and Cura's) to path kinds; unknown names are infill
TYPE_KINDS = {
    "external perimeter": "external_perimeter",
    "overhang perimeter": "external_perimeter",
    "perimeter": "perimeter",
    "gap fill": "gap_fill",
    "internal infill": "infill",
    "solid infill": "solid_infill",
    "bridge infill": "bottom_skin",
    "top solid infill": "top_skin",
    "skirt": "skirt",
    "skirt/brim": "skirt",
    "support material": "support",
    "support material interface": "support_interface",
    "wall-outer": "external_perimeter",
    "wall-inner": "perimeter",
    "skin": "solid_infill",
    "fill": "infill",
    "support": "support",
    "support-interface": "support_interface",
}

#: two beads in a row are one Path when their plastic per mm differs by less than this
SAME_FLOW = 0.01
#: an arc's chords stay this close to it (mm)
ARC_TOLERANCE = 0.002

_WORD = re.compile(r"([A-Za-z])\s*([-+]?(?:\d+\.?\d*|\.\d+))")


@dataclass(frozen=True)
class GcodeLayer:
    """One layer of a G-code file: its moves as arrays (one row per move, in file order).

    ``start`` and ``end`` are (n, 2) x, y; ``volume`` the mm³ each move extrudes (0 for
    travel, filament length × filament area); ``kinds`` each move's path kind.
    """

    index: int | None  # the ;LAYER:n marker, None when layers come from Z
    z: float  # the Z of its extruding moves (the highest)
    start: np.ndarray
    end: np.ndarray
    volume: np.ndarray
    kinds: tuple[str, ...]

    @property
    def material(self) -> float:
        """mm³ of plastic the layer's moves extrude."""
        return float(self.volume.sum())

    def paths(self, height: float) -> tuple[Path, ...]:
        """The layer's beads at ``height`` (runs of moves of one kind and flow become one
        Path, closed when it ends where it began) and its travel moves."""
        length = np.linalg.norm(self.end - self.start, axis=1)
        extrudes = (self.volume > 0) & (length > 0)
        per_mm = np.divide(self.volume, length, out=np.zeros_like(length), where=extrudes)
        kinds = np.array(self.kinds, dtype=object)
        prev = np.roll(np.arange(len(length)), 1)
        joins = (
            extrudes
            & extrudes[prev]
            & (kinds == kinds[prev])
            & (np.abs(per_mm - per_mm[prev]) <= SAME_FLOW * per_mm)
            & np.all(self.start == self.end[prev], axis=1)
        )
        joins[:1] = False
        moving = np.flatnonzero(extrudes)
        run_of = np.cumsum(extrudes & ~joins)[moving]
        paths = []
        for run in np.split(moving, np.flatnonzero(np.diff(run_of)) + 1) if len(moving) else ():
            a, b = int(run[0]), int(run[-1])
            points = np.vstack([self.start[a : a + 1], self.end[a : b + 1]])
            closed = len(points) > 3 and bool(np.all(points[0] == points[-1]))
            flow = float(self.volume[a : b + 1].sum() / length[a : b + 1].sum())
            paths.append(
                Path(
                    self.kinds[a],
                    points[:-1] if closed else points,
                    width=bead_width(flow, height),
                    height=height,
                    closed=closed,
                )
            )
        moves = ~extrudes & (length > 0)
        travel = zip(self.start[moves], self.end[moves], strict=True)
        paths += [Path("travel", np.array([s, e])) for s, e in travel]
        return tuple(paths)


def bead_width(mm3_per_mm: float, height: float) -> float:
    """The width of a bead of ``height`` laying ``mm3_per_mm`` (the flow model inverted)."""
    return mm3_per_mm / height + height * (1.0 - math.pi / 4.0)


@dataclass(frozen=True)
class GcodeFile:
    """A G-code file's layers, found by marker index (``by_index``) or by Z (``at``)."""

    source: str
    layers: tuple[GcodeLayer, ...]

    @cached_property
    def _by_index(self) -> dict[int, GcodeLayer]:
        return {layer.index: layer for layer in self.layers if layer.index is not None}

    def layer(self, index: int, z: float) -> GcodeLayer | None:
        """The file's layer ``index`` (by its marker), or without markers the one at ``z``."""
        if self._by_index:
            return self._by_index.get(index)
        return next((layer for layer in self.layers if abs(layer.z - z) < 1e-3), None)


def read_gcode(source: str | FilePath, filament_diameter: float = 1.75) -> GcodeFile:
    """Read ``source``'s moves into layers (see the module doc)."""
    try:
        text = FilePath(source).read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise LiproError(f"gcode = {str(source)!r}: cannot read it ({exc.strerror})") from None
    area = math.pi * filament_diameter**2 / 4.0
    pos = np.zeros(3)
    e = 0.0
    xyz_relative = e_relative = False
    layer: int | None = None
    kind = "infill"
    plane = "G17"
    rows: list[tuple] = []  # (layer, x0, y0, x1, y1, z, filament mm, kind)
    for number, raw in enumerate(text.splitlines(), 1):
        code, _, comment = raw.partition(";")
        comment = comment.strip()
        if comment.startswith("LAYER:"):
            try:
                layer = int(comment[6:])
            except ValueError:
                raise LiproError(
                    f"{source}:{number}: ;LAYER:{comment[6:]} is not a layer number"
                ) from None
        elif comment.startswith("TYPE:"):
            kind = TYPE_KINDS.get(comment[5:].strip().lower(), "infill")
        words = dict((k.upper(), float(v)) for k, v in _WORD.findall(code))
        command = code.split(maxsplit=1)[0].upper() if code.strip() else ""
        if command in _MOVES:
            new = pos.copy()
            for i, axis in enumerate("XYZ"):
                if axis in words:
                    new[i] = new[i] + words[axis] if xyz_relative else words[axis]
            de = 0.0
            if "E" in words:
                de = words["E"] if e_relative else words["E"] - e
                e = e + de if e_relative else words["E"]
            if _MOVES[command]:
                if plane != "G17":
                    raise LiproError(
                        f"{source}:{number}: {raw.strip()!r} is an arc in the {plane} plane; "
                        "only XY arcs (G17) can be read: export the file without arcs"
                    )
                where = f"{source}:{number}: {raw.strip()!r}"
                points = arc(pos, new, words, clockwise=_MOVES[command] == "cw", where=where)
                z = np.linspace(pos[2], new[2], len(points))[1:]
                share = np.linalg.norm(np.diff(points, axis=0), axis=1)
                share = share / share.sum() if share.sum() > 0 else np.full(len(share), 0.0)
                for p, q, zq, part in zip(points[:-1], points[1:], z, share, strict=True):
                    rows.append((layer, p[0], p[1], q[0], q[1], zq, de * part, kind))
            else:
                rows.append((layer, pos[0], pos[1], new[0], new[1], new[2], de, kind))
            pos = new
        elif command in ("G17", "G18", "G19"):
            plane = command
        elif command == "G92" and "E" in words:
            e = words["E"]
        elif command in ("M82", "M83"):
            e_relative = command == "M83"
        elif command in ("G90", "G91"):
            xyz_relative = e_relative = command == "G91"
    return GcodeFile(str(source), _layers(rows, area))


#: move commands: straight (None), or an arc clockwise ("cw") or counter-clockwise ("ccw")
_MOVES = {"G0": None, "G1": None, "G00": None, "G01": None}
_MOVES |= {"G2": "cw", "G02": "cw", "G3": "ccw", "G03": "ccw"}


def arc(
    start: np.ndarray, end: np.ndarray, words: dict, clockwise: bool, where: str = "arc"
) -> np.ndarray:
    """The (n, 2) points of an XY arc from ``start`` to ``end`` (both included), its
    centre ``I J`` from the start or its radius ``R``; chords within ARC_TOLERANCE.
    An end equal to the start with I J is a full circle. ``where`` names the line in
    the LiproError for an arc that has no centre."""
    s, t = start[:2], end[:2]
    if "I" in words or "J" in words:
        c = s + [words.get("I", 0.0), words.get("J", 0.0)]
    elif "R" in words and np.any(s != t):
        r, chord = words["R"], t - s
        d = float(np.hypot(*chord))
        h = math.sqrt(max(r * r - d * d / 4, 0.0))
        left = np.array([-chord[1], chord[0]]) / d  # the centre of a short CCW arc
        c = (s + t) / 2 + left * h * (1 if (r > 0) != clockwise else -1)
    else:
        raise LiproError(
            f"{where}: an arc needs its centre as I J, or a radius R and an end other than "
            "its start"
        )
    a0 = math.atan2(*(s - c)[::-1])
    a1 = math.atan2(*(t - c)[::-1])
    sweep = (a0 - a1) % (2 * math.pi) if clockwise else (a1 - a0) % (2 * math.pi)
    if sweep == 0.0:
        sweep = 2 * math.pi  # back to the start: a full circle
    r0, r1 = float(np.hypot(*(s - c))), float(np.hypot(*(t - c)))
    big = max(r0, r1)
    step = 2 * math.acos(max(-1.0, 1 - ARC_TOLERANCE / big)) if big > ARC_TOLERANCE else math.pi
    n = max(1, math.ceil(sweep / step))
    f = np.linspace(0.0, 1.0, n + 1)
    angle = a0 + (-sweep if clockwise else sweep) * f
    radius = r0 + (r1 - r0) * f
    points = c + radius[:, None] * np.c_[np.cos(angle), np.sin(angle)]
    points[0], points[-1] = s, t
    return points


def _layers(rows: list[tuple], area: float) -> tuple[GcodeLayer, ...]:
    """Group the moves by ;LAYER: marker when the file has them, else by extruding Z."""
    if not rows:
        return ()
    marker = np.array([-1 if r[0] is None else r[0] for r in rows])
    seg = np.array([r[1:7] for r in rows], dtype=np.float64)
    kinds = np.array([r[7] for r in rows], dtype=object)
    start, end, z, de = seg[:, 0:2], seg[:, 2:4], seg[:, 4], seg[:, 5]
    extrudes = (de > 0) & np.any(start != end, axis=1)
    if np.any(marker >= 0):
        keys, labels = marker, [int(k) for k in np.unique(marker[marker >= 0])]
    else:  # by Z: each move belongs to the layer of the last extruding move's Z so far
        levels = np.round(np.where(extrudes, z, np.nan), 4)
        last = np.maximum.accumulate(np.where(extrudes, np.arange(len(z)), -1))
        keys = np.where(last >= 0, levels[np.maximum(last, 0)], np.nan)
        labels = sorted(set(levels[extrudes].tolist()))
    out = []
    for label in labels:
        m = keys == label
        if not np.any(m & extrudes):
            continue
        out.append(
            GcodeLayer(
                label if np.any(marker >= 0) else None,
                float(z[m & extrudes].max()),
                start[m],
                end[m],
                np.where(extrudes[m], de[m] * area, 0.0),
                tuple(kinds[m]),
            )
        )
    return tuple(sorted(out, key=lambda layer: layer.z))
