"""Geometry a P3D script builds solids with: profiles, sweep, transform, Mesh."""

from lipro_core.geometry.mesh import Mesh, load_stl
from lipro_core.geometry.profiles import Load, circle, load, polygon, rectangle
from lipro_core.geometry.sweep import sweep
from lipro_core.geometry.transform import transform

__all__ = ["Load", "Mesh", "circle", "load", "load_stl", "polygon", "rectangle", "sweep", "transform"]
