"""Run a job: model -> settings -> placement -> plan -> bounded queue -> sink.

``prepare()`` validates everything (model, settings, placement, fit, sink
choice, layer range) before anything is opened; ``execute()`` then plans on a
worker thread that stays a few layers ahead of the sink, so layer N+1 is
computed while layer N is being made. Ctrl-C or any fault stops the worker
between layers and calls ``sink.abort(reason)``.
"""

from __future__ import annotations

import contextlib
import gc
import itertools
import logging
import queue
import sys
import threading
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lipro_core import checks, plugins, profiles
from lipro_core.errors import Cancelled, LiproError, ModelError, SettingsError
from lipro_core.settings import Settings
from lipro_core.technology import Sink, Technology, Totals
from lipro_core.toolpath import LayerPlan

log = logging.getLogger("lipro")

#: How many planned layers may wait for the sink.
QUEUE_SIZE = 3
#: How often (s) blocked queue operations look at the cancellation flag.
POLL = 0.05


@dataclass
class Job:
    """A validated job, ready to execute."""

    technology: Technology
    settings: Settings
    model: Any
    sink: Sink
    layers: range
    layer_count: int
    prologue: list[str] = field(default_factory=list)
    epilogue: list[str] = field(default_factory=list)
    machine: bool = False  # True when the sink drives a machine (--port)


# -- placement ---------------------------------------------------------------


def _fmt(v: Sequence[float]) -> str:
    return " x ".join(f"{x:g}" for x in np.round(np.asarray(v, dtype=float), 3)) + " mm"


def place(model: Any, volume: np.ndarray, center: bool = True) -> Any:
    """The model moved so its lowest point is on z = 0 and, if ``center``, its XY
    bounding box is centred in the build volume's; refused when it does not fit."""
    if not getattr(model, "components", ()):
        raise ModelError(f"{model.source or 'the model'}: the model has no components to make")
    bounds = np.asarray(model.bounds, dtype=float)
    vol = np.asarray(volume, dtype=float)
    size, room = bounds[1] - bounds[0], vol[1] - vol[0]
    if np.any(size > room + 1e-9):
        raise ModelError(
            f"{model.source or 'the part'}: the part is {_fmt(size)} but the build volume is "
            f"{_fmt(room)}; scale the part down or choose a bigger printer profile"
        )
    shift = np.array([0.0, 0.0, -bounds[0, 2]])
    if center:
        shift[:2] = (vol[0, :2] + vol[1, :2]) / 2 - (bounds[0, :2] + bounds[1, :2]) / 2
    placed = bounds + shift
    lo, hi = placed[0] < vol[0] - 1e-9, placed[1] > vol[1] + 1e-9
    if np.any(lo | hi):
        axis = "xyz"[int(np.argmax(lo | hi))]
        i = "xyz".index(axis)
        raise ModelError(
            f"{model.source or 'the part'}: the part spans {axis} "
            f"{placed[0, i]:g}..{placed[1, i]:g} mm, outside the build volume's {axis} "
            f"{vol[0, i]:g}..{vol[1, i]:g} mm"
            + ("" if center else " (remove --set center=false to centre it)")
        )
    if not np.any(shift):
        return model
    return model.translated(*shift)


# -- layer ranges ------------------------------------------------------------


def parse_layers(text: str) -> slice:
    """``A:B`` (either side may be empty) -> slice(A, B); a clear error otherwise."""
    a, sep, b = text.partition(":")
    try:
        if not sep:
            raise ValueError
        start = int(a) if a.strip() else None
        stop = int(b) if b.strip() else None
    except ValueError:
        raise SettingsError(
            f"--layers {text!r}: expected A:B with whole numbers, for example 0:10 (layers 0 to 9)"
        ) from None
    if (start is not None and start < 0) or (stop is not None and stop < 0):
        raise SettingsError(f"--layers {text!r}: layer numbers start at 0")
    return slice(start, stop)


def layer_range(layers: Any, count: int, resume_from: int | None = None) -> range:
    """The layers to make out of ``count``, from ``--layers`` and ``--resume-from``."""
    if resume_from is not None:
        if layers is not None:
            raise SettingsError("use either --layers or --resume-from, not both")
        if not 0 <= resume_from < count:
            raise SettingsError(
                f"--resume-from {resume_from}: the model has {count} layers (0 to {count - 1})"
            )
        return range(resume_from, count)
    if layers is None:
        return range(count)
    if isinstance(layers, str):
        layers = parse_layers(layers)
    if isinstance(layers, (range, slice)):
        start, stop = layers.start, layers.stop
    else:
        start, stop = layers
    start = 0 if start is None else int(start)
    stop = count if stop is None else int(stop)
    if not 0 <= start < stop <= count:
        raise SettingsError(
            f"--layers {start}:{stop}: the model has {count} layers; "
            f"valid is A:B with 0 <= A < B <= {count}"
        )
    return range(start, stop)


# -- sink choice -------------------------------------------------------------


def _suffix_match(sink: type[Sink], name: str) -> int:
    """Length of the longest of the sink's suffixes ``name`` ends with (0: none)."""
    low = name.lower()
    return max((len(s) for s in sink.suffixes if low.endswith(s.lower())), default=0)


def choose_sink(tech: Technology, port: str | None = None, output: str | None = None) -> type[Sink]:
    """The sink class for ``--port`` / ``-o``: by name for a port, by suffix for a file."""
    available = plugins.sinks()
    if port is not None:
        if output is not None:
            raise SettingsError(
                "give either --port (drive a machine) or -o (write a file), not both"
            )
        if not tech.port_sink:
            raise SettingsError(
                f"technology {tech.name!r} cannot drive a machine (--port); write a file with -o"
            )
        if tech.port_sink not in available:
            raise LiproError(
                f"technology {tech.name!r} drives machines through the sink {tech.port_sink!r}, "
                f"which is not installed; installed sinks: {', '.join(sorted(available)) or 'none'}"
            )
        return available[tech.port_sink]
    assert output is not None
    usable = [s for s in available.values() if s.suffixes and s.needs <= tech.outputs]
    best = max(usable, key=lambda s: _suffix_match(s, output), default=None)
    if best is None or _suffix_match(best, output) == 0:
        valid = sorted({x for s in usable for x in s.suffixes})
        raise SettingsError(
            f"-o {output}: technology {tech.name!r} cannot write that kind of file; "
            f"valid suffixes: {', '.join(valid) or 'none'}"
        )
    return best


# -- validation --------------------------------------------------------------


def _load_model(path: str | Path, params: Mapping[str, Any] | None) -> Any:
    from lipro_core import model as model_mod

    return model_mod.load(path, params=dict(params or {}))


def check_components(model: Any, settings: Settings) -> None:
    """Every component's own settings must be known to the technology and valid."""
    for i, comp in enumerate(model.components):
        if comp.settings:
            settings.schema.resolve(
                (f"component {i} of {model.source or 'the model'}", comp.settings)
            )


@dataclass
class Setup:
    """A model loaded, checked and placed for one technology at resolved settings."""

    technology: Technology
    settings: Settings
    model: Any
    layer_count: int
    layers: range


def setup(
    model_path: str | Path,
    tech: str | Technology,
    params: Mapping[str, Any] | None = None,
    profile: str | Path | None = None,
    overrides: Sequence[str] = (),
    layers: Any = None,
    resume_from: int | None = None,
) -> Setup:
    """Resolve the settings, load the model, check its components' settings, place it in the
    build volume and count its layers: what ``lipro run`` and ``lipro view`` share."""
    technology = plugins.technology(tech) if isinstance(tech, str) else tech
    settings = profiles.resolve(technology, profile, overrides)
    model = _load_model(model_path, params)
    check_components(model, settings)
    volume = np.asarray(technology.build_volume(settings), dtype=float)
    model = place(model, volume, bool(settings.get("center", True)))
    count = int(technology.layer_count(model, settings))
    if count <= 0:
        raise ModelError(f"{model_path}: the model has no layers at these settings")
    return Setup(technology, settings, model, count, layer_range(layers, count, resume_from))


def prepare(
    model_path: str | Path,
    tech: str | Technology,
    params: Mapping[str, Any] | None = None,
    profile: str | Path | None = None,
    overrides: Sequence[str] = (),
    port: str | None = None,
    output: str | Path | None = None,
    layers: Any = None,
    resume_from: int | None = None,
) -> Job:
    """Validate a whole job and build its (unopened) sink; nothing is opened or sent."""
    work = setup(model_path, tech, params, profile, overrides, layers, resume_from)
    technology, settings, model = work.technology, work.settings, work.model
    if output is None and port is None:
        output = Path(model_path).stem + technology.default_suffix
    sink_cls = choose_sink(technology, port, None if output is None else str(output))
    if output is not None and not Path(output).parent.is_dir():
        raise SettingsError(
            f"-o {output}: the folder {Path(output).parent} does not exist; create it first"
        )
    if resume_from is not None:
        prologue = technology.resume_prologue(model, settings, resume_from)
    else:
        prologue = technology.prologue(model, settings)
    epilogue = technology.epilogue(model, settings)
    return Job(
        technology,
        settings,
        model,
        sink_cls(port if port is not None else str(output), technology, settings, model),
        work.layers,
        work.layer_count,
        list(prologue),
        list(epilogue),
        machine=port is not None,
    )


# -- progress ----------------------------------------------------------------


class Progress:
    """Progress reporting; this base class is silent (not a terminal, or --quiet)."""

    def start(self, job: Job) -> None:
        self.total = len(job.layers)
        self.t0 = time.monotonic()

    def layer(self, done: int, index: int, ahead: int) -> None:
        """``done`` layers of the job are finished, the last being ``index``."""

    def finish(self) -> None:
        pass

    def _status(self, done: int, ahead: int) -> str:
        elapsed = max(time.monotonic() - self.t0, 1e-9)
        rate = done / elapsed
        left = (self.total - done) / rate if rate > 0 else 0.0
        m, s = divmod(int(left + 0.5), 60)
        return (
            f"layer {done} of {self.total}  {rate:.1f} layers/s  ETA {m}:{s:02d}"
            f"  {ahead} planned ahead"
        )


class TerminalProgress(Progress):
    """A single updating line on a terminal (at most ten updates a second)."""

    def __init__(self, stream: Any = None):
        self.stream = stream or sys.stderr
        self._last = 0.0

    def layer(self, done: int, index: int, ahead: int) -> None:
        now = time.monotonic()
        if now - self._last >= 0.1 or done == self.total:
            self._last = now
            self.stream.write("\r" + self._status(done, ahead) + "\033[K")
            self.stream.flush()

    def finish(self) -> None:
        self.stream.write("\r\033[K")
        self.stream.flush()


class LogProgress(Progress):
    """One log line per layer (--verbose when not on a terminal)."""

    def layer(self, done: int, index: int, ahead: int) -> None:
        log.info("layer %d done; %s", index, self._status(done, ahead))


def auto_progress(quiet: bool = False, verbose: bool = False) -> Progress:
    if quiet:
        return Progress()
    if sys.stderr.isatty():
        return TerminalProgress()
    return LogProgress() if verbose else Progress()


# -- the pipeline ------------------------------------------------------------

_DONE = object()


class _Failure:
    def __init__(self, exc: BaseException):
        self.exc = exc


class Planner(threading.Thread):
    """Runs ``technology.plan()`` on a worker thread into a bounded queue.

    The cancellation flag is checked between layers; the generator is closed
    when the worker stops, however it stops.
    """

    def __init__(self, job: Job, maxsize: int = QUEUE_SIZE):
        super().__init__(name="lipro-planner", daemon=True)
        self.job = job
        self.queue: queue.Queue = queue.Queue(maxsize=maxsize)
        self.cancel = threading.Event()
        self.planned = 0

    def run(self) -> None:
        job = self.job
        chain = plugins.process_layer_chain()
        gen = None
        try:
            gen = job.technology.plan(job.model, job.settings, job.layers)
            for layer in gen:
                if self.cancel.is_set():
                    return
                for hook in chain:
                    new = hook(layer=layer, technology=job.technology, settings=job.settings)
                    if new is not None:
                        layer = new
                self.planned += 1
                if not self._put(layer):
                    return
            self._put(_DONE)
        except BaseException as exc:  # handed to the consumer, which re-raises it
            self._put(_Failure(exc))
        finally:
            close = getattr(gen, "close", None)
            if close is not None:
                try:
                    close()
                except Exception:  # pragma: no cover - a generator that fails to close
                    log.debug("closing the plan generator failed", exc_info=True)

    def _put(self, item: object) -> bool:
        while not self.cancel.is_set():
            try:
                self.queue.put(item, timeout=POLL)
                return True
            except queue.Full:
                continue
        return False

    def layers(self) -> Iterator[LayerPlan]:
        """The planned layers, in order; re-raises the worker's exception."""
        while True:
            try:
                item = self.queue.get(timeout=POLL)
            except queue.Empty:
                if not self.is_alive() and self.queue.empty():
                    raise LiproError("the layer planner stopped without finishing") from None
                continue
            if item is _DONE:
                return
            if isinstance(item, _Failure):
                raise item.exc
            yield item

    def stop(self, timeout: float = 5.0) -> None:
        self.cancel.set()
        self.join(timeout)


def _reason(exc: BaseException) -> str:
    if isinstance(exc, KeyboardInterrupt):
        return "interrupted (Ctrl-C)"
    if isinstance(exc, LiproError):
        return str(exc)
    return f"internal error: {type(exc).__name__}: {exc}"


def _restated(exc: LiproError, message: str) -> LiproError:
    """The same kind of error with a longer message (same exit status)."""
    try:
        new = type(exc)(message)
    except TypeError:
        new = LiproError(message)
    new.exit_code = exc.exit_code
    return new


#: gc thresholds while a job runs: planning makes millions of short-lived lists (pyclipper
#: paths) and few cycles, and Python's default (700, 10, 10) runs the collector thousands of
#: times a job (6 % of the impeller's planning)
GC_THRESHOLDS = (20_000, 20, 20)


@contextlib.contextmanager
def fewer_collections() -> Iterator[None]:
    """Raise the cyclic garbage collector's thresholds for the block, then restore them."""
    before = gc.get_threshold()
    gc.set_threshold(*GC_THRESHOLDS)
    try:
        yield
    finally:
        gc.set_threshold(*before)


def execute(job: Job, progress: Progress | None = None) -> dict:
    """Plan -> queue -> sink; return the summary. On any fault abort the sink and raise."""
    with fewer_collections():
        return _execute(job, progress)


def _execute(job: Job, progress: Progress | None) -> dict:
    progress = progress or Progress()
    planner = Planner(job)
    totals, last = Totals(), None
    progress.start(job)
    planner.start()
    opened = False
    try:
        layers = checks.watched(planner.layers(), checks.watch_for(job))
        first = next(layers, None)  # an empty layer 0 is refused here, before the sink opens
        opened = True
        job.sink.open(job.prologue)
        for layer in itertools.chain(() if first is None else (first,), layers):
            if last is not None and layer.index <= last:
                raise LiproError(
                    f"technology {job.technology.name!r} produced layer {layer.index} after "
                    f"layer {last}; layers must come in increasing order"
                )
            job.sink.write(layer)
            totals.add(layer)
            last = layer.index
            progress.layer(totals.layers, layer.index, planner.planned - totals.layers)
        summary = dict(job.sink.close(job.epilogue) or {})
    except BaseException as exc:
        planner.cancel.set()
        progress.finish()
        reason, done = _reason(exc), totals.layers
        try:
            if opened:
                job.sink.abort(reason)
        except Exception as abort_exc:
            log.error("aborting %s failed too: %s", job.sink.target, abort_exc)
        resume = job.layers.start + done
        where = f"after {done} of {len(job.layers)} layers"
        if job.machine and done < len(job.layers):
            where += f"; resume with --resume-from {resume}"
        if isinstance(exc, KeyboardInterrupt):
            raise Cancelled(f"stopped by Ctrl-C {where}") from None
        if isinstance(exc, LiproError) and done:
            raise _restated(exc, f"{exc} (stopped {where})") from exc
        raise
    finally:
        planner.stop()
    progress.finish()
    result = {
        "technology": job.technology.name,
        ("port" if job.machine else "output"): job.sink.target,
        "layers": totals.layers,
        **job.technology.summary(totals, job.settings),
    }
    result.update(summary)
    return result


def run(*args: Any, progress: Progress | None = None, **kwargs: Any) -> dict:
    """Validate and run a job: ``prepare(*args, **kwargs)`` then ``execute``; its summary."""
    return execute(prepare(*args, **kwargs), progress)
