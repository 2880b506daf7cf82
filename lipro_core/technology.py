"""What plugins provide: Technologies (model -> layers) and Sinks (layers -> machine or file).

A plugin subclasses these and returns instances/classes from its hook
implementations (see ``lipro_core.hookspecs``).
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from lipro_core.settings import Schema, Settings

if TYPE_CHECKING:
    from lipro_core.model import Model
    from lipro_core.toolpath import LayerPlan


class Technology:
    """An additive-manufacturing technology: turns a Model into LayerPlans.

    name          short id used on the command line (``--tech NAME``)
    description   one line for ``lipro plugins``
    settings      the Schema of everything it reads from a profile / --set
    outputs       what its LayerPlans carry: a subset of {"gcode", "image", "paths"}
    default_suffix file suffix written when no -o is given (".gcode", ".sl1", ...)
    port_sink     name of the sink used with ``--port`` (e.g. "printer", "projector")
    default_profile bundled profile used when no --profile is given (or None)
    """

    name: ClassVar[str] = ""
    description: ClassVar[str] = ""
    settings: ClassVar[Schema] = Schema([])
    outputs: ClassVar[frozenset[str]] = frozenset()
    default_suffix: ClassVar[str] = ""
    port_sink: ClassVar[str | None] = None
    default_profile: ClassVar[str | None] = None

    def build_volume(self, settings: Settings) -> np.ndarray:
        """[[xmin, ymin, zmin], [xmax, ymax, zmax]] in mm the machine can reach."""
        raise NotImplementedError

    def layer_count(self, model: Model, settings: Settings) -> int:
        """How many layers ``plan`` yields for this (placed) model."""
        raise NotImplementedError

    def plan(
        self, model: Model, settings: Settings, layers: range | None = None
    ) -> Iterator[LayerPlan]:
        """Yield one LayerPlan per layer, in order, lazily (layer k is computed when asked for).

        ``model`` is already placed in the build volume; ``layers`` restricts the
        output to those layer indices (``--layers A:B``), default all.
        """
        raise NotImplementedError

    def prologue(self, model: Model, settings: Settings) -> list[str]:
        """Machine commands sent once before the first layer (start G-code, homing)."""
        return []

    def resume_prologue(self, model: Model, settings: Settings, layer: int) -> list[str]:
        """Commands sent instead of ``prologue`` when a job restarts at ``layer``
        (``--resume-from LAYER``): heat, home X/Y only, set Z and E, continue.

        The default refuses: a technology that can resume overrides this.
        """
        from lipro_core.errors import LiproError

        raise LiproError(f"technology {self.name!r} cannot resume a job (--resume-from)")

    def epilogue(self, model: Model, settings: Settings) -> list[str]:
        """Machine commands sent once after the last layer (end G-code)."""
        return []

    def abort(self, settings: Settings) -> list[str]:
        """Commands that make the machine safe after a fault or Ctrl-C (heaters off, lift...)."""
        return []


class Sink:
    """Where LayerPlans go: a file, a serial printer, a projector, a simulator.

    Class attributes describe it to the runner:

    name      id (``printer``, ``gcode``, ``sl1``, ``projector``...)
    suffixes  output file suffixes it writes (``-o part.gcode``); empty for machines
    needs     the LayerPlan contents it consumes, a subset of Technology.outputs

    The runner calls ``open()`` once, then ``write()`` for every layer in
    order, then ``close()``; on a fault or Ctrl-C it calls ``abort()`` instead
    of ``close()``. ``write`` may block while the machine works (that is
    what the bounded queue in front of it is for).
    """

    name: ClassVar[str] = ""
    description: ClassVar[str] = ""
    suffixes: ClassVar[tuple[str, ...]] = ()
    needs: ClassVar[frozenset[str]] = frozenset()

    def __init__(self, target: str, technology: Technology, settings: Settings, model: Model):
        self.target = target
        self.technology = technology
        self.settings = settings
        self.model = model

    def open(self, prologue: list[str]) -> None:
        """Connect / create the output and send the prologue."""

    def write(self, layer: LayerPlan) -> None:
        raise NotImplementedError

    def close(self, epilogue: list[str]) -> dict:
        """Send the epilogue, finish the output; return a summary dict (shown to the user)."""
        return {}

    def abort(self, reason: str) -> None:
        """Make the machine safe (send ``technology.abort(settings)``, blank the projector)."""
