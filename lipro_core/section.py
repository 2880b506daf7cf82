"""Cross-sections straight from the component meshes (paper, section III.B).

``dissect(mesh, z)`` cuts one mesh with the plane z; ``modify(C, P, op)``
applies one Boolean operation; ``xsect(PL, OL, z)`` is Algorithm 1.
The result is a Section: a list of ExPolygons (outer contour + holes).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: Operation codes in OL (the paper's Ψ, plus intersection).
UNION, DIFFERENCE, INTERSECTION = 1, -1, 2
OPS = {UNION: "union", DIFFERENCE: "difference", INTERSECTION: "intersection"}


@dataclass(frozen=True, eq=False)
class ExPolygon:
    """An outer contour with its holes (Slic3r's ExPolygon).

    ``contour`` is an (n, 2) array, counter-clockwise; each hole an (k, 2)
    array, clockwise. Rings are not repeated-closed (last != first).
    """

    contour: np.ndarray
    holes: tuple[np.ndarray, ...] = ()


@dataclass(frozen=True, eq=False)
class Section:
    """The cross-section of a model at one layer.

    ``expolygons`` are disjoint; an island inside a hole is an ExPolygon of its
    own, and ``depth[i]`` says how deep it sits (0 = outermost, 1 = an island
    in a hole of a depth-0 part, ...), so the section is a tree of any depth.
    """

    z: float
    index: int
    expolygons: tuple[ExPolygon, ...] = ()
    depth: tuple[int, ...] = field(default=())


def dissect(mesh, z):  # PLACEHOLDER: being implemented (issue 3)
    raise NotImplementedError


def modify(C, P, op):  # PLACEHOLDER: being implemented (issue 3)
    raise NotImplementedError


def xsect(PL, OL, z, index=0):  # PLACEHOLDER: being implemented (issue 3)
    raise NotImplementedError
