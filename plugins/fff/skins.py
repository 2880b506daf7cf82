"""Top and bottom skins: what a layer's fill region shares with too few layers above or below.

The paper's "top layers" step (5b): an area of layer k not covered by every
section of layers k - bottom_layers .. k + top_layers is filled solid. The
part of it not covered by the very next layer up is ``top_skin``, the part not
covered by the one just below is ``bottom_skin``, the rest ``solid_infill``;
everything else is sparse ``infill``. Solid areas thinner than ``2·radius`` are
dropped (sloped walls would otherwise get a sliver on every layer), and so are
sparse ones (they become solid).

``Window`` keeps the intersection of the sections in that sliding range with
a two-stack queue, so each layer costs a few Booleans whatever the range.
"""

from __future__ import annotations

from lipro_fff.clip import Region, boolean, opening


def _meet(a: Region | None, b: Region) -> Region:
    return b if a is None else boolean(a, b, "intersection")


class Window:
    """The intersection of a sliding run of regions (push the newest, pop the oldest)."""

    def __init__(self) -> None:
        self._front: list[Region] = []  # suffix intersections, oldest last
        self._back: list[Region] = []
        self._back_meet: Region | None = None

    def __len__(self) -> int:
        return len(self._front) + len(self._back)

    def push(self, region: Region) -> None:
        self._back.append(region)
        self._back_meet = _meet(self._back_meet, region)

    def pop(self) -> None:
        if not self._front:
            acc: Region | None = None
            for region in reversed(self._back):
                acc = _meet(acc, region)
                self._front.append(acc)
            self._back, self._back_meet = [], None
        self._front.pop()

    def value(self) -> Region:
        """The intersection of everything in the window."""
        if self._front and self._back_meet is not None:
            return boolean(self._front[-1], self._back_meet, "intersection")
        if self._front:
            return self._front[-1]
        return self._back_meet if self._back_meet is not None else []


def classify(
    fill: Region,
    covered: Region | None,
    above: Region | None,
    below: Region | None,
    radius: float,
) -> dict[str, Region]:
    """Split ``fill`` into {"infill", "solid_infill", "top_skin", "bottom_skin"} regions.

    ``covered`` is the intersection of the sections of the layers within
    reach (None: no top or bottom layers asked for); ``above`` / ``below`` the
    sections of the next layer up / down (None when top_layers / bottom_layers is 0).
    """
    out: dict[str, Region] = {"infill": fill, "solid_infill": [], "top_skin": [], "bottom_skin": []}
    if not fill or covered is None:
        return out
    solid = opening(boolean(fill, covered, "difference"), radius)
    if not solid:
        return out
    # what is left for sparse infill, without slivers: those go to the solid area
    out["infill"] = opening(boolean(fill, solid, "difference"), radius)
    solid = boolean(fill, out["infill"], "difference")
    rest = solid
    if above is not None:
        out["top_skin"] = opening(boolean(solid, above, "difference"), radius)
        rest = boolean(rest, out["top_skin"], "difference")
    if below is not None and rest:
        out["bottom_skin"] = opening(boolean(rest, below, "difference"), radius)
        rest = boolean(rest, out["bottom_skin"], "difference")
    out["solid_infill"] = opening(rest, radius / 4) if rest else []
    return out
