"""Geometry a P3D script builds solids with: profiles, sweep, transform, Mesh.

See docs/p3d-geometry.md for the conventions (frames, Euler order, file formats).
The renderer (``lipro_core.geometry.render``) is imported on demand; it needs Pillow.
"""

from lipro_core.geometry.mesh import Mesh, MeshWarning, load_stl
from lipro_core.geometry.polygons import signed_area
from lipro_core.geometry.profiles import Load, circle, load, polygon, rectangle
from lipro_core.geometry.sweep import revolve, sweep
from lipro_core.geometry.transform import rotation_matrix, transform

__all__ = [
    "Load",
    "Mesh",
    "MeshWarning",
    "circle",
    "load",
    "load_stl",
    "polygon",
    "rectangle",
    "revolve",
    "rotation_matrix",
    "signed_area",
    "sweep",
    "transform",
]
