"""The Section: a layer's cross-section as a tree of ExPolygons (outer contour + holes)."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from lipro_core.geometry.polygons import EVENODD, NONZERO, UNION, clip, signed_area, to_paths


@dataclass(frozen=True, eq=False)
class ExPolygon:
    """An outer contour with its holes (Slic3r's ExPolygon).

    ``contour`` is an (n, 2) array, counter-clockwise; each hole an (k, 2)
    array, clockwise. Rings are not repeated-closed (last != first).
    """

    contour: np.ndarray
    holes: tuple[np.ndarray, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "contour", _ring(self.contour))
        object.__setattr__(self, "holes", tuple(_ring(h) for h in self.holes))

    @property
    def area(self) -> float:
        return signed_area(self.contour) + sum(signed_area(h) for h in self.holes)

    def to_shapely(self):
        from shapely.geometry import Polygon

        return Polygon(self.contour, self.holes)


@dataclass(frozen=True, eq=False)
class Section:
    """The cross-section of a model at one layer.

    ``expolygons`` are disjoint; an island inside a hole is an ExPolygon of its
    own, and ``depth[i]`` says how deep it sits (0 = outermost, 1 = an island
    in a hole of a depth-0 part, ...), ``parent[i]`` is the index of the
    ExPolygon whose hole holds it (-1 for a root), so the section is a tree of
    any depth. Parents come before their children.
    """

    z: float
    index: int
    expolygons: tuple[ExPolygon, ...] = ()
    depth: tuple[int, ...] = field(default=())
    parent: tuple[int, ...] = field(default=())

    def __post_init__(self) -> None:
        n = len(self.expolygons)
        object.__setattr__(self, "expolygons", tuple(self.expolygons))
        object.__setattr__(self, "depth", tuple(self.depth) or (0,) * n)
        object.__setattr__(self, "parent", tuple(self.parent) or (-1,) * n)
        if not len(self.depth) == len(self.parent) == n:
            raise ValueError(f"Section: {n} expolygons need {n} depth and parent entries")

    @property
    def area(self) -> float:
        """Filled area in mm²."""
        return float(sum(e.area for e in self.expolygons))

    @property
    def is_empty(self) -> bool:
        return not self.expolygons

    @property
    def bounds(self) -> np.ndarray:
        """[[xmin, ymin], [xmax, ymax]]; zeros for an empty section."""
        if not self.expolygons:
            return np.zeros((2, 2))
        pts = np.concatenate([e.contour for e in self.expolygons])
        return np.array([pts.min(axis=0), pts.max(axis=0)])

    def rings(self) -> list[np.ndarray]:
        """All contours and holes, oriented (CCW outer, CW holes)."""
        return [r for e in self.expolygons for r in (e.contour, *e.holes)]

    def to_shapely(self):
        """A shapely MultiPolygon (empty if the section is)."""
        from shapely.geometry import MultiPolygon

        return MultiPolygon([e.to_shapely() for e in self.expolygons])

    @classmethod
    def from_shapely(cls, geom, z: float, index: int = 0) -> Section:
        """Build a Section from a shapely (Multi)Polygon or GeometryCollection."""
        import shapely

        rings = []
        for poly in shapely.get_parts(geom):
            if poly.geom_type != "Polygon" or poly.is_empty:
                continue
            rings.append(np.asarray(poly.exterior.coords)[:-1, :2])
            rings.extend(np.asarray(i.coords)[:-1, :2] for i in poly.interiors)
        # a shapely polygon's rings are read even-odd (holes may have any orientation)
        return cls.from_rings(rings, z, index, fill=EVENODD)

    @classmethod
    def from_rings(
        cls,
        rings: Iterable[np.ndarray],
        z: float,
        index: int = 0,
        fill: int = NONZERO,
    ) -> Section:
        """The union of rings (non-zero fill unless told otherwise) as a Section."""
        from lipro_core.section.repair import tree_section

        return tree_section(clip(to_paths(rings), [], UNION, tree=True, fill=fill), z, index)


def _ring(r) -> np.ndarray:
    a = np.asarray(r, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 2:
        raise ValueError(f"a ring must be an (n, 2) array, got shape {a.shape}")
    return a
