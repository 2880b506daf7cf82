"""DLP pad and straight supports: what makes a part with islands and overhangs printable.

``supports = true`` puts a column under each island and overhang (``lipro_core.overhangs``,
at ``support_angle``): one on a ``support_spacing`` grid fixed to the plate at each point
the overhang covers, or at a point of it when it covers none. A column is
``support_diameter`` wide and tapers over ``support_tip_length`` to
``support_tip_diameter`` where it meets the part; it stands on the plate, or on the part
where a vertical ray from its tip meets the part's mesh below (then it does not go
through it). ``pad_layers`` > 0 adds a pad: the first layer's section and the columns'
feet grown by ``pad_margin``, on the first ``pad_layers`` layers, at the bottom exposure.
The part stays where it is, so its own pixels are those it has without supports; the
supports' pixels are drawn beside them (``Supports.section``).

Which layers can overhang is read from the mesh first (``overhang_layers``), so only
those layers and the ones under them are sliced for it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from lipro_core.geometry.polygons import UNION, Region, boolean, offset
from lipro_core.plugin import (
    Section,
    Settings,
    overhang_distance,
    overhang_layers,
    overhangs,
)

#: sides of a column's polygon
SIDES = 16


@dataclass(frozen=True)
class Columns:
    """Straight columns: foot and tip heights (mm) and position of each."""

    x: np.ndarray
    y: np.ndarray
    foot: np.ndarray  # z where it stands (0: the plate)
    tip: np.ndarray  # z where it meets the part


def _region(section: Section) -> Region:
    return Region.from_rings(section.rings())


def _union(section: Section, extra: Section, k: int) -> Section:
    return boolean(_region(section), _region(extra), UNION).section(section.z, k)


def sample(region: Region, spacing: float, taken: np.ndarray) -> np.ndarray:
    """Points for columns under ``region``: the ``spacing`` grid's points inside it, and
    for each piece that holds none a point of it farther than ``spacing`` from ``taken``."""
    import shapely

    pieces = region.polygons()
    lo, hi = np.asarray(shapely.total_bounds(pieces)).reshape(2, 2)
    gx = np.arange(np.ceil(lo[0] / spacing), np.floor(hi[0] / spacing) + 1) * spacing
    gy = np.arange(np.ceil(lo[1] / spacing), np.floor(hi[1] / spacing) + 1) * spacing
    grid = np.array(np.meshgrid(gx, gy)).reshape(2, -1).T
    out = []
    for poly in pieces:
        inside = grid[shapely.contains_xy(poly, grid[:, 0], grid[:, 1])] if len(grid) else grid
        if len(inside):
            out.append(inside)
            continue
        p = np.array(shapely.get_coordinates(shapely.point_on_surface(poly)))
        mine = np.vstack([taken, *out]) if len(out) else taken
        if not len(mine) or np.hypot(*(mine - p).T).min() > spacing:
            out.append(p)
    return np.vstack(out) if out else np.zeros((0, 2))


def feet(model: Any, points: np.ndarray, tips: np.ndarray, clearance: float) -> np.ndarray:
    """Where each column stands: the highest facet of the model a vertical ray from its
    tip meets more than ``clearance`` below it, else 0 (the plate)."""
    out = np.zeros(len(points))
    for comp in model.components:
        tri = np.asarray(comp.mesh.triangles, dtype=np.float64)
        a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
        for i, (p, top) in enumerate(zip(points, tips, strict=True)):
            v0, v1, vp = b[:, :2] - a[:, :2], c[:, :2] - a[:, :2], p - a[:, :2]
            den = v0[:, 0] * v1[:, 1] - v1[:, 0] * v0[:, 1]
            ok = np.abs(den) > 1e-12
            u = np.where(ok, (vp[:, 0] * v1[:, 1] - v1[:, 0] * vp[:, 1]) / np.where(ok, den, 1), -1)
            v = np.where(ok, (v0[:, 0] * vp[:, 1] - vp[:, 0] * v0[:, 1]) / np.where(ok, den, 1), -1)
            hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1)
            z = a[hit, 2] + u[hit] * (b[hit, 2] - a[hit, 2]) + v[hit] * (c[hit, 2] - a[hit, 2])
            z = z[z < top - clearance]
            if len(z):
                out[i] = max(out[i], float(z.max()))
    return out


class Supports:
    """A DLP job's columns and pad, found once (only the layers that can overhang, and
    the ones below them, are sliced); ``section(k)`` is layer k's support geometry."""

    @classmethod
    def of(cls, slicer: Any, model: Any, settings: Settings) -> Supports | None:
        """The job's Supports, or None when it has neither columns nor pad."""
        on = settings["supports"] or settings["pad_layers"] > 0
        return cls(slicer, model, settings) if on else None

    def add(self, k: int, section: Section, image: np.ndarray, raster: Any):
        """Layer k's image with the supports' pixels lit too (the part's stay as they are),
        and the cured Section (part and supports: what the next layer rests on)."""
        extra = self.section(k)
        if extra is None:
            return image, section
        return np.maximum(image, raster(extra)), _union(section, extra, k)

    def cured(self, k: int, section: Section) -> Section:
        """Layer k's part and supports (``add``'s Section, without drawing them)."""
        extra = self.section(k)
        return section if extra is None else _union(section, extra, k)

    def exposure(self, k: int) -> float:
        """Layer k's exposure: the bottom exposure on the pad's layers."""
        from lipro_dlp.technology import exposure

        s = self.settings
        return float(s.bottom_exposure_time) if k < self.pad_layers else exposure(k, s)

    def __init__(self, slicer: Any, model: Any, settings: Settings):
        s = self.settings = settings
        self.slicer = slicer
        n = len(slicer)
        self.pad_layers = min(int(s["pad_layers"]), n)
        self.diameter = float(s["support_diameter"])
        self.tip_d = float(s["support_tip_diameter"])
        self.tip_len = float(s["support_tip_length"])
        points, tips = np.zeros((0, 2)), np.zeros(0)
        if s["supports"] and n:
            cut = np.array([slicer.cut_z(k) for k in range(n)])
            distance = overhang_distance(float(s["layer_height"]), s["support_angle"])
            for j in overhang_layers(model, cut, s["support_angle"]).tolist():
                here = _region(slicer.section(j))
                o = overhangs(here, _region(slicer.section(j - 1)), distance)
                if not o:
                    continue
                new = sample(o, float(s["support_spacing"]), points)
                points = np.vstack([points, new])
                tips = np.concatenate([tips, np.full(len(new), slicer.top(j - 1))])
        foot = feet(model, points, tips, 2 * float(s["layer_height"])) if len(tips) else tips
        self.columns = Columns(points[:, 0], points[:, 1], foot, tips)
        self.pad = self._pad() if self.pad_layers else Region()

    def _discs(self, keep: np.ndarray, radius: np.ndarray) -> Region:
        c = self.columns
        a = np.linspace(0, 2 * np.pi, SIDES, endpoint=False)
        ring = np.column_stack([np.cos(a), np.sin(a)])
        centres = np.column_stack([c.x[keep], c.y[keep]])
        return Region.from_rings(list(centres[:, None] + radius[:, None, None] * ring))

    def _pad(self) -> Region:
        c = self.columns
        on_plate = c.foot <= 0
        feet = self._discs(on_plate, np.full(int(on_plate.sum()), self.diameter / 2))
        first = _region(self.slicer.section(0))
        return offset(boolean(first, feet, UNION), float(self.settings["pad_margin"]))

    def section(self, k: int) -> Section | None:
        """Layer k's columns (and pad): the Section its pixels are drawn from, or None."""
        z = self.slicer.cut_z(k)
        c = self.columns
        on = (c.foot <= z) & (z < c.tip)
        out = Region()
        if on.any():
            left = c.tip[on] - z  # distance to the tip
            d = np.where(
                left >= self.tip_len,
                self.diameter,
                self.tip_d + (self.diameter - self.tip_d) * left / max(self.tip_len, 1e-9),
            )
            out = self._discs(on, d / 2)
        if k < self.pad_layers:
            out = boolean(out, self.pad, UNION)
        return out.section(z, k) if out else None
