"""Slicer: one Section per layer, straight from the model's component meshes.

Layer k spans ``[bottom_k, top_k]`` with ``top_0 = first_layer_height`` and
``top_k = top_{k-1} + layer_height``; it is cut at its mid-height. A layer is
produced only while its cut plane lies below the model's top (the highest
point of its union components), so the top is rounded to the nearest layer
boundary: a layer is printed when more than half of it is inside the part.

The triangles are kept sorted by their lowest z (an interval index in the
spirit of Minetto et al.'s slicing): a layer at height h looks at the triangles
with ``zmin < h`` found by ``searchsorted`` and keeps those with ``zmax >= h``.
For speed the layers are cut from one index of all components (``_Index``, one
stable argsort of int32 face numbers; the mesh's own arrays, not a copy of its
triangles): one vectorised cut and chaining per layer
instead of one per component, with each ring labelled by its component, so
Algorithm 1 still sees every component's own rings. The first layer cut is
found by a scan instead, so a changed model shows its first layer before the
sort is paid.
"""

from __future__ import annotations

import itertools
import math
import warnings
from collections import OrderedDict
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from lipro_core import lattices
from lipro_core.errors import ModelError, SettingsError
from lipro_core.section import (
    COMPONENT_OPS,
    EPS,
    MODIFY,
    UNION,
    OpenMeshWarning,
    Section,
    combine,
    cut_labelled,
)


@dataclass(frozen=True)
class Layers:
    """The layer rule (docs/architecture.md): layer k's top, thickness and cut plane.

    ``top(k) = first_layer_height + k·layer_height``; layer 0 is ``first_layer_height``
    thick, the others ``layer_height``; a layer is cut at its mid-height.
    """

    layer_height: float
    first_layer_height: float

    @classmethod
    def of(cls, settings: Mapping[str, Any]) -> Layers:
        """The layers of a job's settings (``first_layer_height`` 0 or absent: layer_height)."""
        lh = float(settings["layer_height"])
        return cls(lh, float(settings.get("first_layer_height") or lh))

    def top(self, k: int) -> float:
        """Top of layer k (where the nozzle or the build plate goes)."""
        return self.first_layer_height + k * self.layer_height

    def height(self, k: int) -> float:
        """Thickness of layer k."""
        return self.first_layer_height if k == 0 else self.layer_height

    def cut_z(self, k: int) -> float:
        """Height of the plane that cuts layer k (its mid-height)."""
        return self.top(k) - self.height(k) / 2

    def count(self, z_max: float) -> int:
        """Number of layers whose cut plane lies below ``z_max``."""
        fl, lh = self.first_layer_height, self.layer_height
        if not z_max > fl / 2:
            return 0
        x = (z_max - fl) / lh + 0.5  # layers k >= 1 with cut_z(k) < z_max: k < x
        return 1 + max(0, math.ceil(x - 1e-9) - 1)


@dataclass(frozen=True)
class Zone:
    """One component's own cut at a layer, with the settings it sets for its region.

    ``rings`` are closed rings as the mesh cut gives them (a P3D script's ``SL`` entry
    for that component is ``settings``); a technology intersects them with what it makes
    of the layer (FFF: the infill), the later component winning where zones overlap.
    A lattice component (``lipro_core.lattices``) always has a Zone; its ``lines`` are
    the centre lines of its walls (open polylines), where a single bead belongs.
    """

    component: int
    rings: tuple[np.ndarray, ...]
    settings: Mapping[str, Any]
    lines: tuple[np.ndarray, ...] = ()  # centre lines of thin walls (a lattice's)
    modifier: bool = False  # a modifier's settings go on top of the others'


class _Index:
    """All components' triangles in one interval index (one cut per layer for the model).

    One component's vertices and faces are used as they are (no copy); several are joined
    into one vertex array, each one's faces offset by its first vertex, in PL order. The
    faces themselves are never reordered. ``layer(k)`` (the cut planes ``heights``) takes
    layer k's triangles from a table of faces sorted once by zmin (``order``): the table
    lists, layer by layer, the faces with zmin < h <= zmax, each layer's stably sorted by
    zmin, so each component's faces keep their own order and its rings come out exactly
    as a cut of that component alone would give them; a face's component is found from
    ``starts`` (its first face). The table is built ``chunk`` layers at a time, when one
    of them is first asked for (``chunks``: per chunk, its faces int32 and where each
    layer's start), so a far layer pays for its own chunk, not for the whole model's. The
    sort waits for the second layer: the first (a model just changed, its first layer
    shown) takes its triangles from a scan of all of them, in the same order. ``at(h)``
    does the same for any plane.
    """

    #: layers whose part of the table is built at once
    chunk = 32

    def __init__(self, meshes: list, heights: Sequence[float] = ()):
        if len(meshes) == 1:
            self.vertices = np.asarray(meshes[0].vertices, dtype=np.float64).reshape(-1, 3)
            self.faces = np.asarray(meshes[0].faces, dtype=np.int64).reshape(-1, 3)
        else:
            offsets = np.cumsum([0] + [len(m.vertices) for m in meshes])
            self.vertices = np.concatenate([m.vertices for m in meshes]).reshape(-1, 3)
            faces = [np.asarray(m.faces).reshape(-1, 3) for m in meshes]
            self.faces = np.concatenate([f + o for f, o in zip(faces, offsets, strict=False)])
        self.starts = np.cumsum([0] + [len(m.faces) for m in meshes])
        self.shells = _loose(meshes, self.starts)
        self.zmin, self.zmax = self._ranges()
        spans = list(itertools.pairwise(self.starts.tolist()))
        #: each component's lowest and highest z (inf and -inf without faces)
        self.lo = [float(self.zmin[i:j].min()) if j > i else math.inf for i, j in spans]
        self.hi = [float(self.zmax[i:j].max()) if j > i else -math.inf for i, j in spans]
        self.order: np.ndarray | None = None  # faces by zmin (then zmin, zmax are in its order)
        self.scanned = False
        self.planes(heights)

    def planes(self, heights: Sequence[float]) -> None:
        """Set the cut planes of ``layer(k)`` (increasing heights)."""
        self.heights = np.asarray(heights, dtype=np.float64)
        self.chunks: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def _ranges(self) -> tuple[np.ndarray, np.ndarray]:
        """Each face's lowest and highest z."""
        z = self.vertices[:, 2]
        zmin = z[self.faces[:, 0]]
        zmax = zmin.copy()
        for k in (1, 2):
            zk = z[self.faces[:, k]]
            np.minimum(zmin, zk, out=zmin)
            np.maximum(zmax, zk, out=zmax)
        return zmin, zmax

    @property
    def sorted(self) -> bool:
        """Whether the sort by zmin was paid (not after the first layer alone)."""
        return self.order is not None

    def labels(self, faces: np.ndarray) -> np.ndarray:
        """The component of each of the face numbers ``faces``."""
        if len(self.starts) == 2:
            return np.zeros(len(faces), dtype=np.int64)
        return np.searchsorted(self.starts, faces, "right") - 1

    def _taken(self, hit: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """The faces ``hit``: vertex indices, components, loose shells (None: all sealed)."""
        shells = None if self.shells is None else self.shells.take(hit)
        return self.faces.take(hit, axis=0), self.labels(hit), shells  # take(): masks are slow

    def _scan(self, c: float) -> np.ndarray:
        """The faces with zmin < c <= zmax, stably sorted by zmin, from all of them."""
        hit = np.flatnonzero((self.zmin < c) & (self.zmax >= c))
        return hit[np.argsort(self.zmin[hit], kind="stable")]

    def _first(self) -> bool:
        """Whether this is the first plane asked for before the sort (it is scanned)."""
        if self.order is not None or self.scanned:
            if self.order is None:
                order = np.argsort(self.zmin, kind="stable")
                self.zmin, self.zmax = self.zmin[order], self.zmax[order]
                self.order = order.astype(np.int32) if len(order) < 1 << 31 else order
            return False
        self.scanned = True
        return True

    def at(self, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """(faces, labels, loose shells) of the triangles that can cross the plane h, in zmin
        order (``_taken``)."""
        c = h - EPS
        if self._first():
            return self._taken(self._scan(c))
        n = int(np.searchsorted(self.zmin, c, "left"))
        return self._taken(self.order[np.flatnonzero(self.zmax[:n] >= c)])

    def layer(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """``at(heights[k])`` from the table (its chunk built when first asked for)."""
        if self._first():
            return self._taken(self._scan(self.heights[k] - EPS))
        i, j = divmod(k, self.chunk)
        if i not in self.chunks:
            self.chunks[i] = self._table(i * self.chunk)
        members, first = self.chunks[i]
        return self._taken(members[first[j] : first[j + 1]])

    def _table(self, k0: int) -> tuple[np.ndarray, np.ndarray]:
        """The table of layers ``k0 .. k0 + chunk - 1``: each face listed under every one of
        them it can cross, in zmin order; and where each layer's faces start."""
        c = self.heights[k0 : k0 + self.chunk] - EPS
        n = int(np.searchsorted(self.zmin, c[-1], "left"))  # the faces below the last plane
        lo = np.searchsorted(c, self.zmin[:n], "right")  # first layer with zmin < c
        hi = np.searchsorted(c, self.zmax[:n], "right")  # first layer with zmax < c
        count = hi - lo
        some = np.flatnonzero(count > 0)
        face, lo, count = self.order[some], lo[some], count[some]
        # entry e of face i is layer lo_i + (e - first entry of i), faces in zmin order
        layer = np.repeat(lo - (np.cumsum(count) - count), count)
        layer += np.arange(len(layer))
        by_layer = np.argsort(layer.astype(np.uint8), kind="stable")  # chunk <= 256 layers
        first = np.zeros(len(c) + 1, dtype=np.int64)
        first[1:] = np.cumsum(np.bincount(layer, minlength=len(c)))
        return np.repeat(face, count)[by_layer], first


def _loose(meshes: list, starts: np.ndarray) -> np.ndarray | None:
    """Per face of all ``meshes`` (their faces numbered on from ``starts``): -1 where the
    winding is trusted, else its loose shell's number (``Mesh.loose_shells``); None: all trusted.
    """
    each = [m.loose_shells for m in meshes]  # Mesh caches it, and pickles it
    if all(x is None for x in each):
        return None
    return np.concatenate(
        [
            np.full(j - i, -1, dtype=np.int64) if x is None else np.where(x < 0, -1, x + i)
            for x, (i, j) in zip(each, itertools.pairwise(starts.tolist()), strict=True)
        ]
    )


class Slicer:
    """Lazy per-layer cross-sections of a model (anything with ``.components``,
    each with ``.mesh`` and ``.op``).

    ``section(k)`` keeps the last ``cache_size`` Sections (skins look at neighbours);
    ``zones(k)`` gives the layer's Zones, one per component that has settings of its
    own, from the same cut. ``resolution`` (mm) is the grid step at which a lattice
    component's implicit function is contoured (``Technology.resolution``).
    """

    cache_size = 16

    def __init__(
        self,
        model,
        layer_height: float,
        first_layer_height: float | None = None,
        resolution: float | None = None,
        cache_size: int | None = None,
    ):
        if cache_size is not None:
            self.cache_size = int(cache_size)
        self.layer_height = _positive("layer_height", layer_height)
        self.first_layer_height = (
            self.layer_height
            if first_layer_height is None
            else _positive("first_layer_height", first_layer_height)
        )
        self.resolution = _positive("resolution", resolution or lattices.DEFAULT_STEP)
        comps = list(getattr(model, "components", ()))
        if not comps:
            raise ModelError("the model has no components to slice")
        self._ops: list[int] = []
        for i, c in enumerate(comps):
            op = c.op
            if op not in COMPONENT_OPS or isinstance(op, bool):
                raise ModelError(f"component {i} has operation {op!r}; use 1, -1, 2 or 0")
            if i == 0 and op != UNION:
                raise ModelError(f"component 0 has operation {op}; the first must be a union (1)")
            self._ops.append(int(op))
        self._lattices = [(i, c.mesh) for i, c in enumerate(comps) if lattices.of(c.mesh)]
        self._own = _zoned(comps)
        self.layers = Layers(self.layer_height, self.first_layer_height)
        self._all = _Index([c.mesh for c in comps])
        self._warned: set[int] = set()
        self.z_max = max(hi for hi, op in zip(self._all.hi, self._ops, strict=True) if op == UNION)
        self._n = self.layers.count(self.z_max)
        self._all.planes([self.layers.cut_z(k) for k in range(self._n)])
        self._cache: OrderedDict[int, tuple[Section, list[Zone]]] = OrderedDict()

    def __len__(self) -> int:
        return self._n

    def _check(self, k: int) -> int:
        if not 0 <= k < self._n:
            raise IndexError(f"layer {k} is out of range 0..{self._n - 1}")
        return int(k)

    def top(self, k: int) -> float:
        """Top of layer k (where the nozzle goes)."""
        return self.layers.top(self._check(k))

    def height(self, k: int) -> float:
        """Thickness of layer k."""
        return self.layers.height(self._check(k))

    def cut_z(self, k: int) -> float:
        """Height of the plane that cuts layer k (its mid-height)."""
        return self.layers.cut_z(self._check(k))

    def section(self, k: int) -> Section:
        """The Section of layer k (cached: the last ``cache_size`` are kept)."""
        return self._layer(k)[0]

    @property
    def zone_settings(self) -> list[dict]:
        """The settings of every component that has Zones, in PL order."""
        return [own for _, own in self._own]

    def zones(self, k: int) -> list[Zone]:
        """Layer k's Zones: each component with settings of its own or a lattice, where it
        is cut."""
        return self._layer(k)[1]

    def _layer(self, k: int) -> tuple[Section, list[Zone]]:
        k = self._check(k)
        hit = self._cache.get(k)
        if hit is not None:
            self._cache.move_to_end(k)
            return hit
        s = self._compute(k)
        self._cache[k] = s
        if len(self._cache) > self.cache_size:
            self._cache.popitem(last=False)
        return s

    def _compute(self, k: int) -> tuple[Section, list[Zone]]:
        h = self.cut_z(k)
        faces, labels, shells = self._all.layer(k)
        rings, ring_label, open_label = cut_labelled(
            self._all.vertices, faces, labels, h, shells=shells
        )
        per: list[list[np.ndarray]] = [[] for _ in self._ops]
        for r, i in zip(rings, ring_label.tolist(), strict=True):
            per[i].append(r)
        for i in sorted(set(open_label.tolist())):  # (np.unique would import numpy.ma)
            self._warn_open(i, h)
        lines: dict[int, tuple] = {}
        for i, mesh in self._lattices:
            per[i], walls = lattices.of(mesh).layer(mesh, per[i], h, self.resolution)
            lines[i] = tuple(walls)
        zones = [
            Zone(i, tuple(per[i]), own, lines.get(i, ()), self._ops[i] == MODIFY)
            for i, own in self._own
            if per[i]
        ]
        return combine(((per[i], op) for i, op in enumerate(self._ops)), h, k), zones

    def _warn_open(self, i: int, h: float) -> None:
        if i not in self._warned:
            self._warned.add(i)
            warnings.warn(
                f"component {i} is not a closed mesh: open chains of its cut were dropped "
                "(its layers lose area where the mesh is open)",
                OpenMeshWarning,
                stacklevel=5,
            )

    def __iter__(self) -> Iterator[Section]:
        return self.sections()

    def sections(self, layers: Iterable[int] | None = None) -> Iterator[Section]:
        """Yield the Sections of ``layers`` (default: all) one at a time, in order given."""
        for k in range(self._n) if layers is None else layers:
            yield self.section(k)


def _zoned(comps: list) -> list[tuple[int, dict]]:
    """(index, settings) of the components that are Zones: those with settings of their own
    (modifiers included), and a union without any after one with some (inside its own
    volume the job's settings win again: the later component wins; a modifier changes
    only the settings it names); and every lattice (its Zone carries the walls' centre
    lines)."""
    out: list[tuple[int, dict]] = []
    for i, c in enumerate(comps):
        mine = dict(getattr(c, "settings", None) or {})
        if mine or lattices.of(c.mesh) or (any(m for _, m in out) and c.op == UNION):
            out.append((i, mine))
    return out


def _positive(name: str, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise SettingsError(f"{name} = {value!r} is not a number; use a height in mm > 0") from None
    if not (math.isfinite(v) and v > 0):
        raise SettingsError(f"{name} = {value!r} is invalid; use a height in mm > 0")
    return v
