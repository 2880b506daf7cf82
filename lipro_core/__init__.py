"""LIPRO core: geometry for P3D scripts, direct slicing, and the plugin framework.

A P3D script starts with ``from lipro_core import *`` and gets the paper's
library: polygon, circle, rectangle, load/Load, sweep, revolve, transform, dissect,
modify, xsect, param, plus a few math names (pi, sqrt, sin, cos, ...).
Importing lipro_core imports no technology plugin.
"""

from math import acos, asin, atan, atan2, cos, degrees, hypot, pi, radians, sin, sqrt, tan

import numpy as np

from lipro_core.errors import LiproError, ModelError, SettingsError
from lipro_core.geometry import (
    Load,
    Mesh,
    circle,
    load,
    load_stl,
    polygon,
    rectangle,
    revolve,
    sweep,
    transform,
)
from lipro_core.hookspecs import hookimpl
from lipro_core.model import Component, Model, param
from lipro_core.section import (
    DIFFERENCE,
    INTERSECTION,
    UNION,
    ExPolygon,
    Section,
    dissect,
    modify,
    xsect,
)

__version__ = "0.1.0"

__all__ = [
    "DIFFERENCE",
    "INTERSECTION",
    "UNION",
    "Component",
    "ExPolygon",
    "Load",
    "Mesh",
    "Model",
    "Section",
    "circle",
    "dissect",
    "load",
    "load_stl",
    "modify",
    "param",
    "polygon",
    "rectangle",
    "revolve",
    "sweep",
    "transform",
    "xsect",
    "np",
    "pi",
    "sqrt",
    "sin",
    "cos",
    "tan",
    "asin",
    "acos",
    "atan",
    "atan2",
    "hypot",
    "radians",
    "degrees",
]
_ = (LiproError, ModelError, SettingsError, hookimpl)
