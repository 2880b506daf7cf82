"""Slicing and rasterising in worker processes for ``workers`` > 1: this module as a worker.

On two cores the planner thread's slicing (Python and pyclipper, holding the GIL) is the
bottleneck of a resin export: the threads that rasterise and encode wait for it. So the
layers go in tasks (ranges of ``chunk`` layers) to this process and ``workers - 1`` fresh
interpreters started on this module (never the caller's main module, so a script needs no
``__main__`` guard), each with its own Job of the same placed model and settings. A task
comes back as its layers' ``Exposed`` (the lit block of each image, its lit pixels, its
islands); this process makes the LayerPlans from them in layer order, so the plans, and
every byte of the files, are those of ``workers = 1``. A task's first layer finds its
islands over the layer below it, sliced again by whoever takes the task.

A worker gets the job (pickled, on its input) with its first task, answers each task with
``("ok", exposed)`` or ``("error", exception)``, exits when its input closes and dies with
its parent (``worker_command``, ``die_with_parent``); it runs with ``-P`` (no module from
the current folder), ignores SIGINT (a Ctrl-C reaches only the parent) and drops warnings
(the parent has issued those of the same job already).
"""

from __future__ import annotations

import gc
import os
import pickle
import queue
import signal
import subprocess
import sys
import warnings
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

from lipro_dlp.pipeline import Ordered

from lipro_core.plugin import LiproError, Settings, die_with_parent, end_child, worker_command

if TYPE_CHECKING:
    from lipro_dlp.raster import Rasterizer
    from lipro_dlp.supports import Supports
    from lipro_dlp.technology import Exposed

    from lipro_core.plugin import Job

#: Pixels of images per task (bounds what is in flight): 18 layers at 2560 × 1440, 1 at 12K.
CHUNK_PIXELS = 1 << 26
#: At most this many layers per task.
CHUNK = 16


def worker_count(settings: Settings) -> int:
    """Processes slicing layers, this one included: 0 = min(CPU count, 4), 1 = this one
    only; never more than the CPU count."""
    n = int(settings["workers"]) if "workers" in settings else 1
    cpus = os.cpu_count() or 1
    return min(cpus, 4) if n == 0 else min(n, cpus)


def tasks(todo: range, settings: Settings) -> list[range]:
    """``todo`` in ranges of at most ``CHUNK`` layers and ``CHUNK_PIXELS`` of images."""
    pixels = int(settings["resolution_x"]) * int(settings["resolution_y"])
    size = max(1, min(CHUNK, CHUNK_PIXELS // pixels))
    return [todo[i : i + size] for i in range(0, len(todo), size)]


class Here:
    """Tasks done in this process, on a Job's own Slicer."""

    def __init__(self, slicer: Any, raster: Rasterizer, supports: Supports | None):
        self.slicer, self.raster, self.supports = slicer, raster, supports

    @classmethod
    def of(cls, job: Job) -> Here:
        """For a Job started in this process (a worker's)."""
        from lipro_dlp.raster import Rasterizer
        from lipro_dlp.supports import Supports

        supports = Supports.of(job.slicer, job.model, job.settings)
        return cls(job.slicer, Rasterizer(job.settings), supports)

    def __call__(self, task: tuple[range, bool]) -> list[Exposed]:
        """The Exposed of ``layers``; ``cured``: islands over the cured layer below (part
        and supports, as in a whole run), else over its bare Section (a run's first layer)."""
        from lipro_dlp.technology import exposures

        layers, cured = task
        k = layers.start - 1
        below = self.slicer.section(k) if k >= 0 else None
        if below is not None and cured and self.supports is not None:
            below = self.supports.cured(k, below)
        return list(exposures(self.slicer.sections(layers), self.raster, self.supports, below))


class Worker:
    """One worker process; calling it with a task sends it and waits for the answer."""

    def __init__(self, job: Job):
        self.proc = subprocess.Popen(
            worker_command("lipro_dlp.workers"),
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            process_group=0,  # a Ctrl-C at the terminal is not sent to it
        )
        self.job: tuple | None = (job.model, job.settings)  # sent with the first task

    def __call__(self, task: tuple[range, bool]) -> list[Exposed]:
        try:
            if self.job is not None:
                self._send(self.job)
                self.job = None
            self._send(task)
            kind, value = pickle.load(self.proc.stdout)
        except (EOFError, BrokenPipeError, pickle.UnpicklingError, ValueError):
            raise LiproError(
                f"dlp: a worker process stopped unexpectedly (exit code {self.proc.poll()}); "
                "set workers=1 to slice in this process only"
            ) from None
        if kind == "error":
            raise value
        return value

    def _send(self, obj: Any) -> None:
        pickle.dump(obj, self.proc.stdin, protocol=pickle.HIGHEST_PROTOCOL)
        self.proc.stdin.flush()

    def close(self) -> None:
        """End the process now (a task it is running is not waited for)."""
        end_child(self.proc)


def parallel_exposures(job: Job, todo: range, n: int, here: Here) -> Iterator[Exposed]:
    """The Exposed of ``todo``'s layers, in order, from this process (``here``, on the
    Job's Slicer) and ``n - 1`` workers.

    Each of ``n`` threads takes the next task and whichever of the processes is free, so
    a fast one takes more; at most ``n`` tasks wait beyond those running. Fewer than three
    tasks are all done here. Closing the generator ends the workers.
    """
    chunks = tasks(todo, job.settings)
    n = n if len(chunks) >= 3 else 1  # a short job: not worth starting a process
    idle: queue.SimpleQueue = queue.SimpleQueue()
    idle.put(here)
    workers = [Worker(job) for _ in range(n - 1)]
    for w in workers:
        idle.put(w)

    def run(task: tuple[range, bool]) -> list[Exposed]:
        slot = idle.get()
        try:
            return slot(task)
        finally:
            idle.put(slot)

    pending = Ordered(ahead=n, workers=n)
    try:
        for j, layers in enumerate(chunks):
            for _, done in pending.submit(j, run, (layers, j > 0)):
                yield from done
        for _, done in pending.drain():
            yield from done
    finally:
        for w in workers:  # first, so that a thread waiting for one gets EOF at once
            w.close()
        pending.cancel()


def _answer(here: Here | None, job: tuple, task: tuple[range, bool]) -> tuple[Here, tuple]:
    """This worker's Here (made on the first task) and its answer to ``task``."""
    try:
        if here is None:
            from lipro_dlp.technology import DlpTechnology

            here = Here.of(DlpTechnology().start(*job))
        return here, ("ok", here(task))
    except Exception as exc:  # sent to the parent, which raises it
        try:
            pickle.loads(pickle.dumps(exc))  # some exceptions pickle but do not unpickle
        except Exception:
            exc = LiproError(f"dlp: a worker failed: {type(exc).__name__}: {exc}")
        return here, ("error", exc)


def main() -> None:
    """A worker: read the job, then answer tasks until the input closes."""
    from lipro_core.runner import GC_THRESHOLDS

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if len(sys.argv) > 1:
        die_with_parent(int(sys.argv[1]))
    gc.set_threshold(*GC_THRESHOLDS)
    warnings.simplefilter("ignore")
    inbox = sys.stdin.buffer
    outbox = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # anything printed goes to stderr, not into the answers
    here = None
    try:
        job = pickle.load(inbox)
        while True:
            here, answer = _answer(here, job, pickle.load(inbox))
            pickle.dump(answer, outbox, protocol=pickle.HIGHEST_PROTOCOL)
            outbox.flush()
    except (EOFError, BrokenPipeError):  # the parent closed the pipe or went away
        return


if __name__ == "__main__":
    main()
