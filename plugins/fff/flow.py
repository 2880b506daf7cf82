"""Slic3r's flow model: a bead is a rectangle with semicircular sides.

A bead of width ``w`` and height ``h`` has the cross-section
``(w - h)·h + π·(h/2)²``; neighbouring beads are laid ``w - h·(1 - π/4)``
apart so that ``spacing × h`` equals the bead area and a solid region gets
exactly its own volume of plastic.
"""

from __future__ import annotations

import math


def bead_area(width: float, height: float) -> float:
    """Cross-section of one extruded bead in mm²."""
    return (width - height) * height + math.pi * (height / 2) ** 2


def spacing(width: float, height: float) -> float:
    """Centre-to-centre distance of touching beads in mm (bead_area / height)."""
    return width - height * (1 - math.pi / 4)


def filament_area(filament_diameter: float) -> float:
    """Cross-section of the filament in mm²."""
    return math.pi * (filament_diameter / 2) ** 2


def e_per_mm(width: float, height: float, filament_diameter: float) -> float:
    """Millimetres of filament per millimetre of bead."""
    return bead_area(width, height) / filament_area(filament_diameter)
