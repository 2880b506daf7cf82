"""What plugins provide: Technologies (model -> layers) and Sinks (layers -> machine or file).

A plugin subclasses these and returns instances/classes from its hook
implementations (see ``lipro_core.hookspecs``).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from numbers import Real
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from lipro_core.settings import Schema, Settings

if TYPE_CHECKING:
    from lipro_core.job import Job
    from lipro_core.model import Model
    from lipro_core.toolpath import LayerPlan


#: Unit suffixes of summary keys and the unit ``lipro run`` prints (``time_s`` -> "time: 1 min").
UNITS = {"_s": "s", "_mm3": "mm³", "_mm": "mm", "_ml": "ml", "_g": "g", "_m": "m"}
UNIT_SUFFIXES = tuple(UNITS)
#: ``LayerPlan.info`` keys with a shared meaning that the run summary totals: info key ->
#: (summary key, factor from the info value's unit to the summary key's, decimals shown).
SHARED_TOTALS = {
    "filament_length": ("filament_m", 0.001, 3),  # mm of filament -> m
    "mass": ("mass_g", 1.0, 2),  # g of material
}


@dataclass
class Totals:
    """Sums over the layers a job made: count, ``time`` (s), ``material`` (mm³), and every
    numeric ``LayerPlan.info`` value under its own key (``info``)."""

    layers: int = 0
    time: float = 0.0
    material: float = 0.0
    info: dict[str, float] = field(default_factory=dict)

    def add(self, layer: LayerPlan) -> None:
        self.layers += 1
        self.time += float(layer.time)
        self.material += float(layer.material)
        for key, value in layer.info.items():
            if isinstance(value, Real) and not isinstance(value, bool):
                self.info[key] = self.info.get(key, 0.0) + float(value)


class Technology:
    """An additive-manufacturing technology: turns a Model into LayerPlans.

    A Technology is stateless (one instance serves every job); ``start(model, settings)``
    makes the ``lipro_core.job.Job`` of one run, which owns its Slicer and calls the
    methods below with itself. Override ``plan`` (and what else differs from the defaults).

    name          short id used on the command line (``--tech NAME``)
    description   one line for ``lipro plugins``
    settings      the Schema of everything it reads from a profile / --set (built from
                  ``lipro_core.machine``'s fragment and its own settings)
    outputs       what its LayerPlans carry: a subset of {"gcode", "image", "paths",
                  "deposition"}
    default_suffix file suffix written when no -o is given (".gcode", ".sl1", ...)
    port_sink     name of the sink used with ``--port`` (e.g. "printer", "projector")
    default_profile bundled profile used when no --profile is given (or None)
    fixed_settings settings a running job cannot change (``Job.with_settings``), besides
                  the layer heights
    renamed_settings {old name: new name} of its settings that were renamed: a profile
                  file that still sets the old name is refused, naming the new one
    """

    name: ClassVar[str] = ""
    description: ClassVar[str] = ""
    settings: ClassVar[Schema] = Schema([])
    outputs: ClassVar[frozenset[str]] = frozenset()
    default_suffix: ClassVar[str] = ""
    port_sink: ClassVar[str | None] = None
    default_profile: ClassVar[str | None] = None
    fixed_settings: ClassVar[tuple[str, ...]] = ()
    renamed_settings: ClassVar[dict[str, str]] = {}

    def build_volume(self, settings: Settings) -> np.ndarray:
        """[[xmin, ymin, zmin], [xmax, ymax, zmax]] in mm the machine can reach."""
        raise NotImplementedError

    def resolution(self, settings: Settings) -> float:
        """The in-plane step (mm) at which implicit geometry (a lattice component) is
        contoured per layer: fine enough for the finest feature this technology makes
        (FFF a quarter line width, DLP the pixel). Default 0.05 mm."""
        from lipro_core.lattices import DEFAULT_STEP

        return DEFAULT_STEP

    def start(self, model: Model, settings: Settings) -> Job:
        """The Job of one run on ``model`` (already placed) at ``settings``."""
        from lipro_core.job import Job

        return Job(self, model, settings)

    def layer_count(self, job: Job) -> int:
        """How many layers ``plan`` yields: by default the job's Slicer's."""
        return len(job.slicer)

    def check(self, job: Job) -> None:
        """Refuse what the settings alone cannot catch, before anything is sent (default: none)."""

    def plan(self, job: Job, layers: range | None = None) -> Iterator[LayerPlan]:
        """Yield one LayerPlan per layer, in order, lazily (layer k is computed when asked for).

        ``job.model`` is already placed in the build volume; ``job.slicer`` gives its
        Sections; ``layers`` restricts the output to those layer indices (``--layers
        A:B``), default all.
        """
        raise NotImplementedError

    def prologue(self, job: Job) -> list[str]:
        """Machine commands sent once before the first layer (start G-code, homing)."""
        return []

    def resume_prologue(self, job: Job, layer: int) -> list[str]:
        """Commands sent instead of ``prologue`` when a job restarts at ``layer``
        (``--resume-from LAYER``): heat, home X/Y only, set Z and E, continue.

        The default refuses: a technology that can resume overrides this.
        """
        from lipro_core.errors import LiproError

        raise LiproError(
            f"technology {self.name!r} cannot resume a job (--resume-from); run it from the "
            "start, or make some of its layers with --layers A:B"
        )

    def epilogue(self, job: Job) -> list[str]:
        """Machine commands sent once after the last layer (end G-code)."""
        return []

    def finish_gcode(
        self, settings: Settings, layers: Sequence[tuple[int, float, float]]
    ) -> Callable[[str], str] | None:
        """How a G-code file is completed once the whole job is written: a function of the
        file's text, given each written layer's (index, seconds, material mm³), that adds
        what only the end knows (the print time, progress lines); None (the default): the
        file stays as written. The printer guard checked the text before; what is added
        must be comments or progress commands (M73)."""
        return None

    def abort(self, settings: Settings) -> list[str]:
        """Commands that make the machine safe after a fault or Ctrl-C (heaters off, lift...)."""
        return []

    def summary(self, totals: Totals, settings: Settings) -> dict:
        """The job's figures for the run summary, from the totals over the layers made.

        Keys end in a unit suffix (``UNIT_SUFFIXES``). The default gives the estimated
        time, the material volume in ml (1 ml = 1000 mm³), the ``SHARED_TOTALS`` info keys
        (FFF: filament in m, mass in g) and every info key that itself ends in a unit suffix.
        What the layers do not have (no time, no material: a laser) is left out.
        """
        out = {}
        if totals.time:
            out["estimated_time_s"] = round(totals.time, 1)
        if totals.material:
            out["material_ml"] = round(totals.material / 1000.0, 3)
        for key, (name, factor, decimals) in SHARED_TOTALS.items():
            if key in totals.info:
                out[name] = round(totals.info[key] * factor, decimals)
        for key, value in totals.info.items():
            if key.endswith(UNIT_SUFFIXES) and key not in out:
                out[key] = round(value, 3)
        return out


class Sink:
    """Where LayerPlans go: a file, a serial printer, a projector, a simulator.

    Class attributes describe it to the runner:

    name      id (``printer``, ``gcode``, ``sl1``, ``projector``...)
    suffixes  output file suffixes it writes (``-o part.gcode``); empty for machines
    needs     the LayerPlan contents it consumes, a subset of Technology.outputs
    technologies  the technology names whose plans it understands (None: any technology
              whose ``outputs`` include ``needs``); ``accepts(technology)`` applies both

    The runner calls ``open()`` once, then ``write()`` for every layer in
    order, then ``close()``; on a fault or Ctrl-C it calls ``abort()`` instead
    of ``close()``. ``write`` may block while the machine works (that is
    what the bounded queue in front of it is for).
    """

    name: ClassVar[str] = ""
    description: ClassVar[str] = ""
    suffixes: ClassVar[tuple[str, ...]] = ()
    needs: ClassVar[frozenset[str]] = frozenset()
    technologies: ClassVar[frozenset[str] | None] = None

    @classmethod
    def accepts(cls, technology: Technology) -> bool:
        """Whether this sink can take ``technology``'s plans (the runner offers it only then)."""
        named = cls.technologies is None or technology.name in cls.technologies
        return named and cls.needs <= technology.outputs

    @classmethod
    def fit(cls) -> str:
        """What the sink accepts, for messages and ``lipro plugins``."""
        if cls.technologies is not None:
            return "technology " + ", ".join(sorted(cls.technologies))
        return "plans with " + ", ".join(sorted(cls.needs)) if cls.needs else "any technology"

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
