"""Helpers for testing plugins: a cube model, a recording sink, fake installation."""

from __future__ import annotations

import contextlib
import importlib
from collections.abc import Iterator, Sequence
from types import SimpleNamespace
from typing import Any, ClassVar

import numpy as np

from lipro_core import plugins
from lipro_core.geometry.mesh import Mesh
from lipro_core.model import Component, Model
from lipro_core.technology import Sink
from lipro_core.toolpath import LayerPlan

#: Corner order: vertex i is at (i & 1, i >> 1 & 1, i >> 2 & 1); faces wind outwards.
_CUBE_FACES = np.array(
    [
        [0, 2, 3],
        [0, 3, 1],
        [4, 5, 7],
        [4, 7, 6],
        [0, 1, 5],
        [0, 5, 4],
        [2, 6, 7],
        [2, 7, 3],
        [0, 4, 6],
        [0, 6, 2],
        [1, 3, 7],
        [1, 7, 5],
    ],
    dtype=np.int64,
)


def box_mesh(
    size: Sequence[float] = (10.0, 10.0, 4.0), origin: Sequence[float] = (0.0, 0.0, 0.0)
) -> Mesh:
    """A closed, outward-wound box of ``size`` (mm) with its lowest corner at ``origin``."""
    corners = np.array([[i & 1, i >> 1 & 1, i >> 2 & 1] for i in range(8)], dtype=np.float64)
    return Mesh(corners * np.asarray(size, float) + np.asarray(origin, float), _CUBE_FACES)


def cube_model(
    size: Sequence[float] = (10.0, 10.0, 4.0),
    origin: Sequence[float] = (0.0, 0.0, 0.0),
    source: str = "cube",
) -> Model:
    """A one-component Model: a box of ``size`` mm (default 10 x 10 x 4)."""
    return Model((Component(box_mesh(size, origin)),), {}, source)


class _EntryPoint:
    """Enough of importlib.metadata.EntryPoint for the plugin manager."""

    def __init__(self, name: str, plugin: Any):
        self.name = name
        self.plugin = plugin
        self.value = (
            plugin if isinstance(plugin, str) else getattr(plugin, "__name__", repr(plugin))
        )

    def load(self) -> Any:
        return importlib.import_module(self.plugin) if isinstance(self.plugin, str) else self.plugin


def count_slicers(monkeypatch: Any) -> list:
    """The Slicers built in this process from now on (pytest's ``monkeypatch`` undoes it)."""
    from lipro_core import slicing

    built: list = []
    original = slicing.Slicer.__init__

    def counting(slicer: Any, *args: Any, **kwargs: Any) -> None:
        built.append(slicer)
        original(slicer, *args, **kwargs)

    monkeypatch.setattr(slicing.Slicer, "__init__", counting)
    return built


class HookSet(SimpleNamespace):
    """A plugin made of hook implementations given as keywords, for tests:
    ``HookSet(lipro_technologies=hookimpl(f))``. Hashable by identity, as pluggy needs."""

    __eq__ = object.__eq__
    __hash__ = object.__hash__


@contextlib.contextmanager
def installed(
    plugin: Any, name: str, distribution: str = "test-plugin", version: str = "0"
) -> Iterator[None]:
    """Within the block, ``plugin`` (an object or a module name) is found as if an installed
    distribution declared it in the ``lipro`` entry-point group under ``name``."""
    original = plugins._entry_points

    def entry_points():
        yield _EntryPoint(name, plugin), distribution, version
        yield from original()

    plugins._entry_points = entry_points
    plugins.reset()
    try:
        yield
    finally:
        plugins._entry_points = original
        plugins.reset()


class RecordingSink(Sink):
    """A sink that keeps what it is given: ``events`` (in order) and ``layers``.

    Every instance is appended to the class's ``instances`` list, so a test can
    look at the sink a runner made. Subclass and override ``write`` to inject faults.
    """

    name = "recording"
    description = "keeps every layer in memory (tests)"
    suffixes = (".rec",)
    needs = frozenset()
    instances: ClassVar[list[RecordingSink]] = []

    def __init__(self, *args: Any, **kwargs: Any):
        super().__init__(*args, **kwargs)
        self.events: list[tuple[str, Any]] = []
        self.layers: list[LayerPlan] = []
        type(self).instances.append(self)

    def open(self, prologue: list[str]) -> None:
        self.events.append(("open", list(prologue)))

    def write(self, layer: LayerPlan) -> None:
        self.events.append(("write", layer.index))
        self.layers.append(layer)

    def close(self, epilogue: list[str]) -> dict:
        self.events.append(("close", list(epilogue)))
        return {"recorded": len(self.layers)}

    def abort(self, reason: str) -> None:
        self.events.append(("abort", reason))
