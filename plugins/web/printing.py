"""The server's one door to the core pipeline: validate a job, plan its layers from any layer,
continue it with changed settings or parameters.

``Plan.validate(request)`` does everything ``lipro run`` does before it opens a port (model in
the sandbox, settings resolved, placement, fit, the core Job's checks, start/end templates
through the guard) and raises the same one-sentence LiproErrors. A Plan wraps the core's
``Job`` (``technology.start(model, settings)``): ``plan.layers_from(k)`` plans layers k.. on a
worker thread a few layers ahead; ``plan.changed(settings, params, at)`` is the plan that
continues the print at layer ``at`` with new values (``job.with_settings``: the same Slicer;
a params change starts a Job on the new model), or a LiproError saying why it cannot. A
``.gcode`` file is a ``GcodePlan``: its layers are the file's own, numbered by its
``;LAYER:n`` markers (``layer_parts``), every line checked by the guard at validation.
"""

from __future__ import annotations

import re
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from lipro_web.gcoderesume import FileState, restart

from lipro_core import plugins, profiles, runner
from lipro_core.errors import LiproError, ModelError, SettingsError
from lipro_core.job import Job
from lipro_core.placement import place
from lipro_core.printer.guard import Limits, check_templates
from lipro_core.settings import Settings
from lipro_core.technology import Technology
from lipro_core.toolpath import LayerPlan

#: Settings that a print cannot change half-way besides those the core's Job refuses (layer
#: heights, and each technology's ``fixed_settings``: FFF's nozzle and filament diameters):
#: the machine's geometry, or where the part is.
FIXED = {
    "bed_size": "it is the machine's size, not a print setting",
    "max_height": "it is the machine's size, not a print setting",
    "center": "it would move the part away from the layers already made",
    "pixel_size": "it would change the size of the layers already exposed",
    "resolution_x": "it is the projector's size, not a print setting",
    "resolution_y": "it is the projector's size, not a print setting",
    "rotate": "it would turn the part away from the layers already exposed",
}
#: Job fields that name what the job is, not how it is made.
IDENTITY = {
    "technology": "a print cannot change technology half-way",
    "printer": "a print cannot move to another printer half-way",
}


@dataclass(frozen=True)
class Request:
    """What a job asks for: the file, the printer's technology/profile/settings, its own values."""

    path: Path
    technology: str
    profile: str | None = None
    machine: Mapping[str, Any] = field(default_factory=dict)  # the printer's [settings]
    settings: Mapping[str, Any] = field(default_factory=dict)  # the job's own, changes applied
    params: Mapping[str, Any] = field(default_factory=dict)
    layers: str | None = None


def resolve_settings(request: Request) -> tuple[Technology, Settings]:
    """The technology and the settings: profile, then the printer's table, then the job's."""
    technology = plugins.technology(request.technology)
    base = profiles.resolve(technology, request.profile)
    settings = base.schema.resolve(
        ("the profile", dict(base)),
        ("the printer's settings", dict(request.machine)),
        ("the job's settings", dict(request.settings)),
    )
    return technology, settings


class Plan:
    """A validated model job: the core's Job (placed model, resolved settings, its Slicer)
    and the layers to make."""

    kind = "model"

    def __init__(self, request: Request, job: Job, shift: np.ndarray, layers: range):
        self.request = request
        self.job = job
        self.shift = shift  # how the placement moved the model
        self.layers = layers

    technology = property(lambda self: self.job.technology)
    settings = property(lambda self: self.job.settings)
    model = property(lambda self: self.job.model)
    layer_count = property(lambda self: self.job.layer_count)

    @classmethod
    def validate(cls, request: Request, shift: np.ndarray | None = None) -> Plan:
        """Everything checked before anything is sent; ``shift`` keeps an earlier placement."""
        if request.path.suffix.lower() == ".gcode":
            return GcodePlan.validate(request)
        technology, settings = resolve_settings(request)
        if technology.port_sink is None:
            raise SettingsError(f"technology {technology.name!r} cannot drive a machine")
        from lipro_core.model import load

        if not request.path.is_file():
            raise ModelError(f"{request.path.name}: no such file in the server's files")
        raw = load(request.path, params=dict(request.params))
        runner.check_components(raw, settings)
        volume = np.asarray(technology.build_volume(settings), dtype=float)
        if shift is None:
            placed = place(raw, volume, bool(settings.get("center", True)))
            shift = np.asarray(placed.bounds, float)[0] - np.asarray(raw.bounds, float)[0]
        else:
            placed = _placed_at(raw, shift, volume)
        job = technology.start(placed, settings)
        if job.layer_count <= 0:
            raise ModelError(f"{request.path.name}: the model has no layers at these settings")
        job.check()
        plan = cls(request, job, shift, runner.layer_range(request.layers, job.layer_count))
        plan.limits()  # the start and end templates through the guard
        return plan

    # -- what the machine is sent ----------------------------------------------------------

    def limits(self, resumed: bool = False) -> Limits:
        """The guard, advanced through the start template (``resumed``: a fresh one, for the
        resume sequence to declare where the machine is)."""
        if resumed:
            return Limits.from_settings(self.technology, self.settings)
        return check_templates(self.technology, self.settings, self.model, self.prologue())

    def prologue(self) -> list[str]:
        return self.job.prologue()

    def resume_prologue(self, layer: int, z: float | None) -> list[str]:
        """The technology's restart at ``layer``; ``z`` (where the server left the head, when
        known) replaces its assumed height, and the head is lifted before X/Y are homed."""
        lines = self.job.resume_prologue(layer)
        if z is None:
            return lines
        out = []
        for line in lines:
            if line.startswith("G92 Z"):
                rest = line.split(None, 2)[2:]  # "E0" and whatever follows Z
                top = float(self.technology.build_volume(self.settings)[1][2])
                out.append(" ".join([f"G92 Z{z:.3f}", *rest]))
                out.append(f"G0 Z{min(z + 5.0, top):.3f} F600")
            else:
                out.append(line)
        return out

    def epilogue(self) -> list[str]:
        return self.job.epilogue()

    def abort(self) -> list[str]:
        return list(self.technology.abort(self.settings))

    def sink_class(self) -> type:
        return runner.choose_sink(self.technology, port="machine")

    def layer_top(self, k: int) -> float:
        return float(self.job.layers.top(k))

    # -- planning --------------------------------------------------------------------------

    def layers_from(self, start: int) -> Iterator[LayerPlan]:
        """Layers ``start`` to the end, planned on a worker thread a few layers ahead."""
        todo = range(start, self.layers.stop)
        if not todo:
            return
        planner = runner.Planner(runner.Run(self.job, todo))
        planner.start()
        try:
            yield from planner.layers()
        finally:
            planner.stop()

    # -- change and continue ---------------------------------------------------------------

    def changed(
        self, settings: Mapping[str, Any], params: Mapping[str, Any], at: int
    ) -> tuple[Plan, list[str]]:
        """The plan that continues at layer ``at`` with these changes, and its warnings."""
        refuse(settings)
        for key, value in settings.items():
            if key in FIXED and self.settings.get(key) != value:
                raise SettingsError(f"setting {key!r} cannot change during a print: {FIXED[key]}")
        job = self.job.with_settings(settings)  # the core refuses what the layers made fix
        request = replace(
            self.request,
            settings={**self.request.settings, **settings},
            params={**self.request.params, **params},
        )
        if not params:
            return Plan(request, job, self.shift, self.layers), []
        request = replace(request, layers=None)
        new = Plan.validate(request, shift=self.shift)
        # a job to the top goes to the new top; one that stops below it stops there still
        whole = self.layers.stop == self.layer_count
        stop = new.layer_count if whole else min(self.layers.stop, new.layer_count)
        if stop <= at:
            raise ModelError(
                f"params {dict(params)}: the model would end at layer {new.layer_count - 1}, "
                f"below layer {at} where the print continues"
            )
        new.layers = range(self.layers.start, stop)
        new.request = replace(request, layers=None if whole else f"{self.layers.start}:{stop}")
        warnings = []
        if params and at > self.layers.start:
            first = _first_difference(self, new, range(self.layers.start, at))
            if first is not None:
                warnings.append(
                    f"params {dict(params)} change layer {first}, which is already made; "
                    f"the layers before {at} stay as printed"
                )
        return new, warnings


def refuse(changes: Mapping[str, Any]) -> None:
    """Refuse the job fields that can never change during a print."""
    for key in changes:
        if key in IDENTITY:
            raise SettingsError(f"{key!r} cannot change during a print: {IDENTITY[key]}")


def _placed_at(model: Any, shift: np.ndarray, volume: np.ndarray) -> Any:
    """``model`` moved by ``shift`` (the first placement's), refused when it leaves the volume."""
    moved = model.translated(*shift) if np.any(shift) else model
    b = np.asarray(moved.bounds, float)
    low = b[0] - np.asarray(volume, float)[0]
    high = np.asarray(volume, float)[1] - b[1]
    if np.any(low < -1e-9) or np.any(high < -1e-9):
        raise ModelError(
            f"{model.source or 'the part'}: with these params the part leaves the build volume "
            "where the print stands"
        )
    return moved


def _first_difference(old: Plan, new: Plan, layers: range) -> int | None:
    """The first of ``layers`` whose section differs between the two plans' models."""
    pairs = zip(old.job.slicer.sections(layers), new.job.slicer.sections(layers), strict=True)
    for sa, sb in pairs:
        if abs(sa.area - sb.area) > 1e-6 * max(1.0, sa.area) or (
            not sa.is_empty and not np.allclose(sa.bounds, sb.bounds, atol=1e-6)
        ):
            return sa.index
    return None


#: A numbered layer marker (LIPRO's and Cura's ``;LAYER:n``), and PrusaSlicer's unnumbered one.
_LAYER_N = re.compile(r"^;LAYER:\s*(-?\d+)\s*$")
_LAYER_CHANGE = re.compile(r"^;LAYER_CHANGE")


def layer_parts(lines: list[str], name: str) -> tuple[list[list[str]], int]:
    """A G-code file's lines by layer: (parts, first layer); part k is layer k.

    With ``;LAYER:n`` markers, part n runs from marker n to the next marker, the lines
    before the first marker (the start) belong to the first one's part, a number the file
    skips (a layer with nothing, left unmarked) is an empty part and a repeated one goes on
    with its part; numbers below 0 (Cura's raft) count up from 0 instead. Else with
    PrusaSlicer's ``;LAYER_CHANGE``, part 0 is the start and part k follows the k-th marker;
    without any, the file is one part. A marker that goes down is a LiproError naming it.
    """
    numbered = [(i, int(m.group(1))) for i, x in enumerate(lines) if (m := _LAYER_N.match(x))]
    if not numbered:
        cuts = [i for i, x in enumerate(lines) if _LAYER_CHANGE.match(x)]
        bounds = [0, *cuts, len(lines)]
        return [lines[a:b] for a, b in zip(bounds[:-1], bounds[1:], strict=True)], 0
    shift = max(0, -numbered[0][1])
    parts: list[list[str]] = [[] for _ in range(numbered[0][1] + shift)]
    last = -1
    for (i, n), (j, _) in zip(numbered, [*numbered[1:], (len(lines), 0)], strict=True):
        n += shift
        if n < last:
            raise LiproError(
                f"{name} line {i + 1}: ;LAYER:{n - shift} comes after ;LAYER:{last - shift}; "
                "layer markers must go up"
            )
        parts.extend([] for _ in range(n + 1 - len(parts)))
        parts[n].extend(lines[0 if last < 0 else i : j])
        last = n
    return parts, numbered[0][1] + shift


class GcodePlan(Plan):
    """A G-code file as a job: its layers are the file's, every line checked at validation."""

    kind = "gcode"

    @classmethod
    def validate(cls, request: Request, shift: np.ndarray | None = None) -> GcodePlan:
        if request.params or request.settings or request.layers:
            raise SettingsError(
                f"{request.path.name}: a G-code file is printed as it is; it takes no params, "
                "settings or layers"
            )
        technology, settings = resolve_settings(request)
        try:
            stat = request.path.stat()  # before the read: a change while it reads shows later
            text = request.path.read_text(encoding="utf-8", errors="replace")
        except OSError as e:
            raise LiproError(f"{request.path.name}: cannot be read ({e})") from None
        lines = text.splitlines()
        chunks, first = layer_parts(lines, request.path.name)
        Limits.from_settings(technology, settings).check_all(lines, request.path.name)
        plan = cls(request, technology, settings, chunks, first)
        plan.file = {"file_size": stat.st_size, "file_mtime_ns": stat.st_mtime_ns}
        return plan

    def __init__(
        self,
        request: Request,
        technology: Technology,
        settings: Settings,
        chunks: list[list[str]],
        first: int = 0,
    ):
        self.request = request
        self.chunks = chunks  # by layer number (lipro_web.printing.layer_parts)
        self.shift = np.zeros(3)
        self.layers = range(first, len(chunks))
        self._technology, self._settings = technology, settings
        self._state: tuple[int, FileState] = (0, FileState())
        self.file: dict[str, int] = {}  # its size and mtime (ns) when validated: the job row's

    technology = property(lambda self: self._technology)
    settings = property(lambda self: self._settings)
    model = property(lambda self: None)
    layer_count = property(lambda self: len(self.chunks))

    def limits(self, resumed: bool = False) -> Limits:
        return Limits.from_settings(self.technology, self.settings)

    def prologue(self) -> list[str]:
        return []

    def unchanged_since(self, recorded: Mapping[str, Any]) -> None:
        """Raise a LiproError if the file is not the one ``recorded`` (a job row's
        ``file_size`` and ``file_mtime_ns``, taken when the job was made; a job recorded
        before they were kept has None and passes)."""
        size, mtime = recorded.get("file_size"), recorded.get("file_mtime_ns")
        if size is None or mtime is None:
            return
        now = self.file
        if (now["file_size"], now["file_mtime_ns"]) != (size, mtime):
            raise LiproError(
                f"{self.request.path.name} changed since the job started ({size} bytes, "
                f"modified {_when(mtime)}; now {now['file_size']} bytes, modified "
                f"{_when(now['file_mtime_ns'])}), so its layers may not be the ones printed; "
                "start it again as a new job"
            )

    def resume_prologue(self, layer: int, z: float | None) -> list[str]:
        """The file's restart at ``layer`` (lipro_web.gcoderesume), its start again at layer
        0; LiproError saying why when it cannot restart there."""
        name = self.request.path.name
        if len(self.chunks) == 1:
            raise LiproError(
                f"{name} has no layer markers (;LAYER:), so where it stopped is not known; "
                "slice it again from the layer where it stopped"
            )
        if layer <= self.layers.start or layer >= len(self.chunks):
            return []  # the start again (nothing of the part is made yet), or nothing left
        try:
            top = float(self.limits().volume[1, 2])
            return restart(self._state_at(layer), layer, self.chunks[layer], z, top)
        except LiproError as e:
            raise LiproError(f"{name}: {e}; slice it again from that layer") from None

    def _state_at(self, layer: int) -> FileState:
        """The state the file's parts before ``layer`` leave (followed on from the last one
        asked for when that was earlier)."""
        done, state = self._state
        if done > layer:
            done, state = 0, FileState()
        for k in range(done, layer):
            state.follow(self.chunks[k], f"layer {k}")
        self._state = (layer, state)
        return state

    def epilogue(self) -> list[str]:
        return []

    def layer_top(self, k: int) -> float | None:
        """The Z (the file's own) of the last move up to the end of part ``k`` that lays
        material: where the head is while part k is made (None before any)."""
        return self._state_at(k + 1).printing_z

    def layers_from(self, start: int) -> Iterator[LayerPlan]:
        for k in range(start, len(self.chunks)):
            yield LayerPlan(index=k, z=0.0, height=0.0, gcode=tuple(self.chunks[k]))

    def changed(self, settings, params, at):
        raise SettingsError(
            f"{self.request.path.name}: a G-code file is printed as it is; its settings "
            "cannot change (slice it again)"
        )


def _when(mtime_ns: int) -> str:
    """A file time as the server's local time, to the second."""
    return time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(mtime_ns / 1e9))
