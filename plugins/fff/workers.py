"""Planning processes for ``workers`` > 1: this module as a worker, pickles over pipes.

A worker is a fresh interpreter started on this module, not a multiprocessing child: it
never imports the caller's main module, so a plain script or a notebook that plans needs
no ``if __name__ == "__main__":`` guard, and no resource tracker runs beside it. The parent
sends ``(model, settings)`` once, then tasks (ranges of layer indices); the worker answers
each task, in order, with its ``planner.layer_features`` list or the exception it raised.
Warnings a worker raises (an open mesh) come back with the result and are issued again here,
in the thread that takes the result.
It runs with ``-P``: a module file in the current folder (a ``pyclipper.py``) is not imported.
A worker runs in a process group of its own and ignores SIGINT, so a Ctrl-C reaches only the
parent, which decides; a worker exits when its input closes, and dies with the parent
(``worker_command`` ties it to the parent in its first statement, before its imports;
``die_with_parent``: it gets the parent's pid as its argument).
"""

from __future__ import annotations

import gc
import os
import pickle
import signal
import struct
import subprocess
import sys
import threading
import warnings
from collections.abc import Callable
from typing import Any, BinaryIO

from lipro_core.plugin import LiproError, die_with_parent, end_child, worker_command

_HEAD = struct.Struct("<Q")  # the length of the pickle that follows


def send(stream: BinaryIO, obj: Any) -> None:
    """Write one length-prefixed pickle."""
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    stream.write(_HEAD.pack(len(data)))
    stream.write(data)
    stream.flush()


def receive(stream: BinaryIO) -> Any:
    """Read one length-prefixed pickle; EOFError if the stream ends first."""
    (size,) = _HEAD.unpack(_read(stream, _HEAD.size))
    return pickle.loads(_read(stream, size))


def _read(stream: BinaryIO, size: int) -> bytes:
    """Exactly ``size`` bytes (an unbuffered pipe may give fewer a read)."""
    parts, left = [], size
    while left:
        part = stream.read(left)
        if not part:
            raise EOFError("the stream ended")
        parts.append(part)
        left -= len(part)
    return b"".join(parts)


class Worker:
    """One planning process. ``plan(layers)`` sends a task and waits for its answer."""

    def __init__(self, model: Any, settings: Any):
        self.proc = subprocess.Popen(
            worker_command("lipro_fff.workers"),
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            process_group=0,  # a Ctrl-C at the terminal is not sent to it, even while it starts
        )
        self.job: tuple | None = (model, settings)  # sent with the first task

    def plan(self, layers: range) -> tuple[list, list]:
        """The layer features of ``layers`` and the worker's warnings as (message, category)
        pairs, for the caller to issue; the worker's exception re-raised."""
        try:
            if self.job is not None:
                send(self.proc.stdin, self.job)
                self.job = None
            send(self.proc.stdin, layers)
            kind, value, caught = receive(self.proc.stdout)
        except (EOFError, BrokenPipeError, ValueError):
            raise LiproError(
                f"fff: a planning worker process stopped unexpectedly (exit code "
                f"{self.proc.poll()}); set workers=1 to plan in this process only"
            ) from None
        if kind == "error":
            raise value
        return value, caught

    def close(self) -> None:
        """End the worker now (a task it is running is not waited for) and close its pipes."""
        end_child(self.proc)


class Shared:
    """Tasks (layer ranges) shared by this process and ``n`` worker processes, in order.

    Each worker has a feeder thread that takes a task as soon as its worker is free, while
    fewer than ``ahead`` tasks are taken beyond the one this process needs next (that
    bounds the answers held in memory). Each process goes on with the task after its
    last one while that is free, so it slides its skins' Window and reuses its sections
    instead of cutting a new margin (``bottom_layers + top_layers`` sections, their regions
    and interiors); otherwise a worker takes the lowest free task and this process the
    highest, as far from the workers' runs as the bound allows. ``result(j, here)`` gives
    task j's layer features: this process plans tasks itself with ``here`` whenever the
    one it needs is still with a worker and one is left to take, so no core waits. A
    task's exception is raised, and a worker's warnings are issued, by ``result`` for that
    task, in the caller's thread, as planning in this process would.
    """

    def __init__(self, tasks: list[range], n: int, model: Any, settings: Any, ahead: int):
        self.tasks, self.ahead = tasks, ahead
        self.owner = {0: 0}  # task -> the process that took it (0: this one, i: worker i)
        self.after = {0: 1}  # process -> the task after its last
        self.wanted = 1  # the task this process needs next
        self.answers: dict[int, tuple[bool, Any, list]] = {}  # j -> (ok, works or error, warnings)
        self.stopped = False
        self.cond = threading.Condition()
        self.workers = [Worker(model, settings) for _ in range(n)]
        self.feeders = [
            threading.Thread(target=self._feed, args=(i, w), daemon=True)
            for i, w in enumerate(self.workers, 1)
        ]
        for feeder in self.feeders:
            feeder.start()

    def _free(self, bound: int) -> list[int]:
        """The untaken tasks below ``wanted + bound`` (call with the lock held)."""
        stop = min(len(self.tasks), self.wanted + bound)
        return [j for j in range(self.wanted, stop) if j not in self.owner]

    def _take(self, p: int, bound: int) -> int | None:
        """The task process ``p`` plans next, now taken (see the class doc), or None
        (call with the lock held)."""
        free = [] if self.stopped else self._free(bound)
        if not free:
            return None
        j = self.after.get(p)
        return self._claim(p, j if j in free else free[-1] if p == 0 else free[0])

    def _claim(self, p: int, j: int) -> int:
        """Task ``j``, now process ``p``'s (call with the lock held)."""
        self.owner[j], self.after[p] = p, j + 1
        return j

    def _feed(self, p: int, worker: Worker) -> None:
        def ready() -> bool:  # a task to take, or none left to take
            done = self.stopped or len(self.owner) == len(self.tasks)
            return done or bool(self._free(self.ahead))

        while True:
            with self.cond:
                self.cond.wait_for(ready)
                j = self._take(p, self.ahead)
            if j is None:
                return
            try:
                answer = (True, *worker.plan(self.tasks[j]))
            except BaseException as exc:  # raised in the caller's thread by result()
                answer = (False, exc, [])
            with self.cond:
                self.answers[j] = answer
                self.cond.notify_all()
            if not answer[0]:
                return

    def result(self, j: int, here: Callable[[range], list]) -> list:
        """Task j's layer features (see the class doc); ``here(layers)`` plans in this process."""
        with self.cond:
            self.wanted = j
            self.cond.notify_all()
            while j not in self.answers:
                if j not in self.owner:  # nobody has it: plan it here
                    k: int | None = self._claim(0, j)
                else:  # a later one, here, while a worker has this one
                    k = self._take(0, self.ahead + 1)
                if k is None:
                    self.cond.wait()
                    continue
                self.cond.release()
                try:
                    answer = (True, here(self.tasks[k]), [])
                except Exception as exc:  # raised when task k is wanted, after those before it
                    answer = (False, exc, [])
                finally:
                    self.cond.acquire()
                self.answers[k] = answer
            ok, value, caught = self.answers.pop(j)
            self.wanted = j + 1
            self.cond.notify_all()
        for message, category in caught:
            warnings.warn(message, category, stacklevel=3)
        if not ok:
            raise value
        return value

    def close(self) -> None:
        """Stop taking tasks and end the workers now."""
        with self.cond:
            self.stopped = True
            self.cond.notify_all()
        for worker in self.workers:
            worker.close()
        for feeder in self.feeders:
            feeder.join(timeout=5)


def _answer(job: dict, layers: range) -> tuple:
    """("ok", layer features, warnings) or ("error", exception, warnings) for one task.

    ``job`` holds the model and settings; this process's Job (its Slicer) is started by
    the first task.
    """
    from lipro_fff.planner import layer_features
    from lipro_fff.technology import FFFTechnology

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            if "job" not in job:
                job["job"] = FFFTechnology().start(job["model"], job["settings"])
            slicer = job["job"].slicer
            # the Job's store: a task that goes on from this process's last one slides
            # its skins' Window and reads its sections instead of cutting them again
            kept = job["job"].kept
            works = list(layer_features(slicer, job["settings"], layers, process=False, kept=kept))
            result: tuple = ("ok", works)
        except Exception as exc:  # sent to the parent, which raises it
            try:
                pickle.loads(pickle.dumps(exc))  # some exceptions pickle but do not unpickle
            except Exception:
                exc = LiproError(f"fff: planning failed in a worker: {type(exc).__name__}: {exc}")
            result = ("error", exc)
    return (*result, [(str(w.message), w.category) for w in caught])


def main() -> None:
    """A worker: read (model, settings), then answer tasks until the input closes."""
    from lipro_core.runner import GC_THRESHOLDS

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if len(sys.argv) > 1:
        die_with_parent(int(sys.argv[1]))
    gc.set_threshold(*GC_THRESHOLDS)  # this process only plans, as a job in the runner
    inbox = sys.stdin.buffer
    outbox = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # anything printed goes to stderr, not into the answers
    try:
        model, settings = receive(inbox)
        job = {"model": model, "settings": settings}
        while True:
            send(outbox, _answer(job, receive(inbox)))
    except (EOFError, BrokenPipeError):  # the parent closed the pipe or went away
        return


if __name__ == "__main__":
    main()
