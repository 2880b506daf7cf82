"""Cross-sections straight from the component meshes (paper, section III.B).

``dissect(mesh, z)`` cuts one mesh with the plane z; ``modify(C, P, op)``
applies one Boolean operation; ``xsect(PL, OL, z)`` is Algorithm 1.
The result is a Section: a tree of ExPolygons (outer contour + holes).

One job per module (robustness rules in docs/slicing.md):

* ``types``: ExPolygon and Section;
* ``cut``: the plane cut of a mesh and the chaining of its segments (faces whose winding
  ``lipro_core.geometry.shells.loose_shells`` does not trust: orientation-free);
* ``booleans``: the components' Booleans (``xsect``, ``modify``, ``combine``);
* ``repair``: a Clipper PolyTree as a valid Section.

The polygons themselves (integers, Booleans, areas) are the kernel's,
``lipro_core.geometry.polygons``.
"""

from lipro_core.geometry.polygons import (
    DIFFERENCE,
    INTERSECTION,
    MAX_COORD,
    OPS,
    SCALE,
    UNION,
    signed_area,
    simplify_rings,
)
from lipro_core.section.booleans import COMPONENT_OPS, MODIFY, SIMPLIFY, combine, modify, xsect
from lipro_core.section.cut import EPS, OpenMeshWarning, cut, cut_labelled, dissect
from lipro_core.section.types import ExPolygon, Section

__all__ = [
    "DIFFERENCE",
    "EPS",
    "INTERSECTION",
    "COMPONENT_OPS",
    "MAX_COORD",
    "MODIFY",
    "OPS",
    "SCALE",
    "SIMPLIFY",
    "UNION",
    "ExPolygon",
    "OpenMeshWarning",
    "Section",
    "combine",
    "cut",
    "cut_labelled",
    "dissect",
    "modify",
    "signed_area",
    "simplify_rings",
    "xsect",
]
