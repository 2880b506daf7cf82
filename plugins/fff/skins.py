"""Top and bottom skins: what a layer's fill region shares with too few layers above or below.

The paper's "top layers" step (5b): an area of layer k not covered by every
section of layers k - bottom_layers .. k + top_layers is filled solid. The
part of it not covered by the very next layer up is ``top_skin``, the part not
covered by the one just below is ``bottom_skin``, the rest ``solid_infill``;
everything else is sparse ``infill``. Solid areas thinner than ``2·radius`` are
dropped (sloped walls would otherwise get a sliver on every layer). Where part of
the fill region is uncovered, the covered rest stays sparse only where it is at
least ``sparse_width`` wide (3/4 of a sparse line distance): a narrower strip holds
only stubs of infill lines, so it is solid too. This fills a sloped wall's layer
whose uncovered edges are slivers with a narrow strip between them (Cura does).

``Window`` keeps the intersection of the sections in that sliding range in
blocks fixed by layer index, so each layer costs a few Booleans whatever the
range, and a window slid to layer k holds what a fresh one there holds. It
computes them only when the intersection is asked for: ``classify`` given the
window first checks (with shapely, no Boolean) whether every section in reach
covers the fill region, which is so on most layers of a part.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import shapely
from lipro_fff import flow
from lipro_fff.clip import Region
from lipro_fff.settings import line_width

from lipro_core.geometry.polygons import DIFFERENCE, INTERSECTION, boolean, opening
from lipro_core.plugin import Settings


def _meet(a: Region | None, b: Region) -> Region:
    return b if a is None else boolean(a, b, INTERSECTION)


class Window:
    """The intersection of a sliding run of regions (push the newest, pop the oldest).

    The regions are numbered as they are pushed, from ``first`` on, and the
    intersection is grouped by blocks of ``span`` numbers (the multiples of ``span``
    start one): the part of the window in its oldest block is folded from that
    block's newest region down, the part in the next block from its oldest up, and
    the two are intersected. The grouping hangs on the numbers alone, so a window
    that slid to a place gives the very vertices that one filled there gives (clipper's
    result hangs on the order of its Booleans), whichever layers asked for it. Each
    step costs a few Booleans, whatever ``span``; they are done only when ``value``
    needs them. ``span`` defaults to the window's length when it is first popped.
    """

    def __init__(self, span: int = 0, first: int = 0) -> None:
        self.span = span
        self._first = self._next = first  # the numbers of the oldest and the next region
        self._items: dict[int, Region] = {}
        self._down: tuple[int, dict[int, Region]] = (first, {})  # (block end, folds down to i)
        self._up: tuple[int, dict[int, Region]] = (first, {})  # (block start, folds up to i)
        self._shapes: dict[int, tuple[np.ndarray, shapely.Geometry]] = {}  # by id(region)

    def __len__(self) -> int:
        return self._next - self._first

    def push(self, region: Region) -> None:
        self._items[self._next] = region
        self._next += 1

    def pop(self) -> None:
        if not self._items:
            raise IndexError("pop from an empty Window")
        self.span = self.span or len(self)
        gone = self._items.pop(self._first)
        self._down[1].pop(self._first, None)
        self._first += 1
        if all(r is not gone for r in self._items.values()):
            self._shapes.pop(id(gone), None)

    def refill(self, first: int, regions: Sequence[Region]) -> None:
        """Hold ``regions``, numbered from ``first`` on, instead (the window moved anywhere,
        as a preview's slider moves it). What was built of the regions held before is kept
        where they are held again, the same objects at the same numbers: their shapes, and
        the folds over runs of them."""
        old, self._items = self._items, dict(enumerate(regions, first))
        self._first, self._next = first, first + len(self._items)
        same = {i for i, r in self._items.items() if old.get(i) is r}
        end, down = self._down
        kept = {i: v for i, v in down.items() if same.issuperset(range(i, end + 1))}
        self._down = (end, kept)
        start, up = self._up
        self._up = (start, {i: v for i, v in up.items() if same.issuperset(range(start, i + 1))})
        held = {id(r) for r in self._items.values()}
        self._shapes = {key: shape for key, shape in self._shapes.items() if key in held}

    def value(self) -> Region:
        """The intersection of everything in the window."""
        a, b = self._first, self._next - 1
        if b < a:
            return Region()
        start = a - a % self.span if self.span else a  # the block of the oldest region
        end = start + self.span - 1 if self.span else b
        if a == start and b <= end:
            return self._fold_up(a, b)
        older = self._fold_down(min(end, b), a)
        return boolean(older, self._fold_up(end + 1, b), INTERSECTION) if b > end else older

    def _fold_up(self, start: int, i: int) -> Region:
        """The intersection of regions start .. i, folded from ``start`` up."""
        if self._up[0] != start:
            self._up = (start, {})
        done = self._up[1]
        for j in range(start + len(done), i + 1):
            done[j] = _meet(done.get(j - 1), self._items[j])
        return done[i]

    def _fold_down(self, end: int, i: int) -> Region:
        """The intersection of regions i .. end, folded from ``end`` down."""
        if self._down[0] != end:
            self._down = (end, {})
        done = self._down[1]
        for j in range(min(done, default=end + 1) - 1, i - 1, -1):
            done[j] = _meet(done.get(j + 1), self._items[j])
        return done[i]

    def covers(self, region: Region) -> bool:
        """Whether every region in the window covers ``region`` (shapely predicates)."""
        items = list(self._items.values())
        if not region or not items or not all(items):
            return False
        shapes = np.array([self._shape(r)[1] for r in items])
        return bool(shapely.covers(shapes, shapely.multipolygons(region.polygons())).all())

    def parts(self, region: Region) -> list[shapely.Polygon]:
        """The islands of ``region`` as shapely polygons (built once while it is in the window)."""
        return list(self._shape(region)[0])

    def _shape(self, region: Region) -> tuple[np.ndarray, shapely.Geometry]:
        """(polygons, prepared multipolygon) of ``region``, kept while it is in the window."""
        if id(region) in self._shapes:
            return self._shapes[id(region)]
        polys = region.polygons()
        shape = shapely.multipolygons(polys)
        shapely.prepare(shape)
        if any(r is region for r in self._items.values()):
            self._shapes[id(region)] = polys, shape
        return polys, shape


def shell_depth(settings: Settings) -> float:
    """How far inside its section a layer's interior starts: the centre line of its
    innermost perimeter (w/2 + (perimeters - 1)·spacing; w/2 without perimeters). With
    ``ensure_vertical_shell_thickness`` the skins compare a layer's fill with its
    neighbours' interiors, so a sloped wall's fill is solid where a layer in reach has
    (most of) a perimeter, or nothing, over or under it."""
    w = line_width(settings)
    sp = flow.spacing(w, settings["layer_height"])
    return w / 2 + max(settings["perimeters"] - 1, 0) * sp


#: a covered strip next to a skin stays sparse only from this share of the sparse line
#: distance up (measured on PrusaSlicer's torus: 1.0 also fills layers that
#: PrusaSlicer and Cura print sparse, 0.5 leaves a 1.1 mm strip of 20 % infill)
NARROW = 0.75


def sparse_width(settings: Settings, spacing: float) -> float:
    """The narrowest covered strip next to a skin that stays sparse: ``NARROW`` times
    the sparse line distance ``spacing·100/infill_density`` (0 without sparse infill)."""
    density = float(settings["infill_density"])
    return NARROW * spacing * 100 / density if 0 < density < 100 else 0.0


def small_to_solid(regions: dict[str, Region], area: float) -> dict[str, Region]:
    """``regions`` with the sparse islands smaller than ``area`` mm² made solid infill
    (PrusaSlicer's ``solid_infill_below_area``: a small area is filled solid anyway)."""
    if area <= 0 or not regions["infill"]:
        return regions
    islands = regions["infill"].islands()
    small = [i for i in islands if i.area < area]
    if not small:
        return regions
    out = dict(regions)
    out["infill"] = Region(r for i in islands if i.area >= area for r in i)
    out["solid_infill"] = Region([*regions["solid_infill"], *(r for i in small for r in i)])
    return out


def classify(
    fill: Region,
    covered: Region | Window | None,
    above: Region | None,
    below: Region | None,
    radius: float,
    min_sparse: float = 0.0,
    sparse: float = 0.0,
) -> dict[str, Region]:
    """Split ``fill`` into {"infill", "solid_infill", "top_skin", "bottom_skin"} regions.

    ``covered`` is the intersection of the regions of the layers within reach (their
    sections, or with ``ensure_vertical_shell_thickness`` their interiors), or the
    ``Window`` of them (None: no top or bottom layers asked for); ``above`` / ``below``
    the sections of the next layer up / down (None when top_layers / bottom_layers is
    0); sparse islands under ``min_sparse`` mm² are solid infill (``small_to_solid``);
    where some of ``fill`` is uncovered, covered strips narrower than ``sparse`` mm
    (``sparse_width``) are solid too (when there are none, the split is the plain rule's,
    Boolean for Boolean).
    """
    out = {"infill": fill, "solid_infill": Region(), "top_skin": Region(), "bottom_skin": Region()}
    if not fill or covered is None:
        return small_to_solid(out, min_sparse)
    if isinstance(covered, Window):
        if covered.covers(fill):  # fill - covered has no area (opening drops rounding slivers)
            return small_to_solid(out, min_sparse)
        covered = covered.value()
    uncovered = boolean(fill, covered, DIFFERENCE)
    if not uncovered:
        return small_to_solid(out, min_sparse)
    solid = opening(uncovered, radius)
    if sparse > 2 * radius:  # covered strips too narrow for sparse infill are solid too
        kept = boolean(fill, uncovered, DIFFERENCE)
        wide = opening(kept, sparse / 2)
        if opening(boolean(kept, wide, DIFFERENCE), radius):
            solid = opening(boolean(fill, wide, DIFFERENCE), radius)
    if not solid:
        return small_to_solid(out, min_sparse)
    # what is left for sparse infill, without slivers: those go to the solid area
    out["infill"] = opening(boolean(fill, solid, DIFFERENCE), radius)
    solid = boolean(fill, out["infill"], DIFFERENCE)
    rest = solid
    if above is not None:
        out["top_skin"] = opening(boolean(solid, above, DIFFERENCE), radius)
        rest = boolean(rest, out["top_skin"], DIFFERENCE)
    if below is not None and rest:
        out["bottom_skin"] = opening(boolean(rest, below, DIFFERENCE), radius)
        rest = boolean(rest, out["bottom_skin"], DIFFERENCE)
    out["solid_infill"] = opening(rest, radius / 4) if rest else Region()
    return small_to_solid(out, min_sparse)
