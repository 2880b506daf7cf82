"""Top and bottom skins: what a layer's fill region shares with too few layers above or below.

The paper's "top layers" step (5b): an area not covered by each of the
``top_layers`` layers above (or ``bottom_layers`` below) is filled solid. The
part of it not covered by the very next layer up is ``top_skin``, the part not
covered by the one just below is ``bottom_skin``, the rest ``solid_infill``;
everything else is sparse ``infill``. Solid areas thinner than ``2·radius`` are
dropped (sloped walls would otherwise get a sliver on every layer).
"""

from __future__ import annotations

from collections.abc import Sequence

from lipro_fff.clip import Region, boolean, intersect_all, offset


def _open(region: Region, radius: float) -> Region:
    return offset(offset(region, -radius), radius) if region else []


def classify(
    fill: Region, above: Sequence[Region], below: Sequence[Region], radius: float
) -> dict[str, Region]:
    """Split ``fill`` into {"infill", "solid_infill", "top_skin", "bottom_skin"} regions.

    ``above[i]`` is the section region of layer k+1+i (empty above the part),
    ``below[i]`` of layer k-1-i (empty under the bed); their lengths are the
    numbers of top and bottom layers.
    """
    out: dict[str, Region] = {"infill": fill, "solid_infill": [], "top_skin": [], "bottom_skin": []}
    if not fill or (not above and not below):
        return out
    interior = fill
    for group in (above, below):
        if group:
            interior = boolean(interior, intersect_all(group), "intersection")
    solid = _open(boolean(fill, interior, "difference"), radius)
    if not solid:
        return out
    solid = boolean(solid, fill, "intersection")
    out["infill"] = boolean(fill, solid, "difference")
    rest = solid
    if above:
        out["top_skin"] = _open(boolean(solid, above[0], "difference"), radius)
        rest = boolean(rest, out["top_skin"], "difference")
    if below and rest:
        out["bottom_skin"] = _open(boolean(rest, below[0], "difference"), radius)
        rest = boolean(rest, out["bottom_skin"], "difference")
    out["solid_infill"] = _open(rest, radius / 4) if rest else []
    return out
