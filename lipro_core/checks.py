"""Checks that a job makes the whole part: no empty first layer, no silent gap in z.

A layer is *empty* when its plan makes nothing of the part (``is_empty``: no path but
travel and skirt, no lit pixel, no material), whatever the reason: a mesh open or inside
out there, a part floating above another, features too small for the technology.
``LayerWatch`` sees the planned layers in order, in the runner, before the sink does:

- an empty layer 0 whose section is empty too (or not in the plan: DLP) stops the job
  before the sink is opened, so nothing is sent (PrusaSlicer refuses "an object with no
  extrusions in the first layer" too);
- other empty layers (above it, or a layer 0 whose section is too thin to make) are
  one ``EmptyLayerWarning`` at the end of the job listing their z ranges, or, with the
  setting ``on_empty_layers = "error"``, a ModelError as soon as a range is known to
  lie below a layer that is made (at that layer): the job stops there and a file is not
  written. Empty layers at the top (a tip too small to make, a fin) are a warning only:
  nothing is printed in mid-air above them.

A layer whose ``info`` has the key ``ABSENT`` is the technology's to report (the sim's
G-code file check: the file lacks the layer, the model does not): it is neither empty
nor made here, so it is not blamed on the mesh and never refused as layer 0.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from typing import Any

import numpy as np

from lipro_core import overhangs
from lipro_core.errors import ModelError
from lipro_core.toolpath import LayerPlan

#: values of the core setting ``on_empty_layers``
POLICIES = ("warn", "error")


class EmptyLayerWarning(UserWarning):
    """Layers of a job make no material: the part above them is printed in mid-air."""


#: ``LayerPlan.info`` key: why a layer has nothing, which its technology reports itself
ABSENT = "absent"

#: path kinds that do not make the part
NOT_PART = ("travel", "skirt")


def is_empty(layer: LayerPlan) -> bool:
    """Whether a planned layer makes nothing of the part: no path of a kind other than
    travel or skirt when it has paths (FFF, path plugins), else no lit pixel when it has
    an image (DLP), else no material."""
    if layer.paths:
        return not any(p.kind not in NOT_PART and len(p.points) for p in layer.paths)
    if layer.image is not None:  # a uint8 image's maximum: one fast pass (np.any is slower)
        image = layer.image
        return image.max(initial=0) == 0 if image.dtype == np.uint8 else not np.any(image)
    return not layer.material > 0


class LayerWatch:
    """Follows a job's planned layers (``add`` each in order, then ``finish``)."""

    def __init__(self, source: str = "", policy: str = "warn"):
        if policy not in POLICIES:
            raise ModelError(f"on_empty_layers = {policy!r}; valid are {' and '.join(POLICIES)}")
        self.source = source or "the part"
        self.policy = policy
        self.gaps: list[tuple[LayerPlan, LayerPlan]] = []  # (first, last) empty layer of each
        self.top: tuple[LayerPlan, LayerPlan] | None = None  # the empty layers at the top
        self._open: tuple[LayerPlan, LayerPlan] | None = None
        self.islands: list = []  # every layer's ``info["islands"]`` (lipro_core.overhangs)

    def add(self, layer: LayerPlan) -> None:
        """Record one planned layer; raises for an empty layer 0, and with the policy
        ``error`` when a range of empty layers ends below a layer that is made."""
        self.islands.extend(layer.info.get("islands", ()))
        if layer.info.get(ABSENT):
            return
        if is_empty(layer):
            if layer.index == 0 and not _has_area(layer):
                raise ModelError(
                    f"{self.source}: the first layer (z {_z(layer.z - layer.height)}–"
                    f"{_z(layer.z)} mm) has nothing to print, so the part would be started in "
                    "mid-air; nothing was sent (is the mesh open or inside out at its bottom?)"
                )
            self._open = (self._open[0] if self._open else layer, layer)
            return
        if self._open is not None:
            self.gaps.append(self._open)
            self._open = None
            if self.policy == "error":
                raise ModelError(self.describe() + " (on_empty_layers = error)")

    def finish(self) -> None:
        """After the last layer: the one warning if any layer was empty, one if any had
        islands."""
        self.top, self._open = self._open, None
        if self.gaps or self.top:
            warnings.warn(self.describe(), EmptyLayerWarning, stacklevel=2)
        if self.islands:
            warnings.warn(
                overhangs.describe(self.islands, self.source), overhangs.IslandWarning, stacklevel=2
            )

    def describe(self) -> str:
        """One sentence naming every range of empty layers."""
        parts = []
        if self.gaps:
            count = sum(b.index - a.index + 1 for a, b in self.gaps)
            ranges = ", ".join(_range(a, b) for a, b in self.gaps)
            parts.append(
                f"{_layers(count)} with nothing to print at {ranges}; what lies above is "
                "printed in mid-air"
            )
        if self.top:
            a, b = self.top
            parts.append(
                f"the top {_layers(b.index - a.index + 1)} at {_range(a, b)} "
                f"{'has' if a is b else 'have'} nothing to print and {'is' if a is b else 'are'} "
                "not made"
            )
        return (
            f"{self.source}: {'; '.join(parts)} (the mesh is open or inside out there, or its "
            "section too small to print)"
        )


def _layers(n: int) -> str:
    return f"{n} layer{'' if n == 1 else 's'}"


def _range(a: LayerPlan, b: LayerPlan) -> str:
    z = f"z {_z(a.z - a.height)}–{_z(b.z)} mm"
    return f"{z} (layer {a.index})" if a is b else f"{z} (layers {a.index}–{b.index})"


def _has_area(layer: LayerPlan) -> bool:
    """Whether the layer's plan carries a Section with area (too small for the technology
    to make, then: a thin first layer, not a part missing at the bed)."""
    section = layer.info.get("section")
    return section is not None and not section.is_empty


def watched(layers: Iterator[LayerPlan], watch: LayerWatch) -> Iterator[LayerPlan]:
    """The layers, each ``add``-ed to ``watch`` before it is passed on; ``finish`` at the end."""
    for layer in layers:
        watch.add(layer)
        yield layer
    watch.finish()


def watch_for(job: Any) -> LayerWatch:
    """The LayerWatch of a runner Job (its model's source, its ``on_empty_layers``)."""
    policy = job.settings.get("on_empty_layers", "warn") if job.settings is not None else "warn"
    return LayerWatch(getattr(job.model, "source", "") or "", policy)


def _z(value: float) -> str:
    return f"{value:.2f}".rstrip("0").rstrip(".")
