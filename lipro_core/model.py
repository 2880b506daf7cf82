"""P3D loading, parameters (the paper's "mask"), validation. PLACEHOLDER: issue 3."""

from __future__ import annotations

from dataclasses import dataclass, field

from lipro_core.geometry.mesh import Mesh


@dataclass(frozen=True, eq=False)
class Component:
    mesh: Mesh
    op: int = 1
    settings: dict = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class Model:
    components: tuple[Component, ...]
    params: dict = field(default_factory=dict)
    source: str = ""


def param(name, default, min=None, max=None, choices=None, help=""):  # noqa: A002
    return default
