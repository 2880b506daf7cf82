"""Planning processes for ``workers`` > 1: ``python -m lipro_fff.workers``, pickles over pipes.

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
(``die_with_parent``: it gets the parent's pid as its argument).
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

from lipro_core.plugin import LiproError, die_with_parent, end_child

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
            # -P: not the current folder
            [sys.executable, "-P", "-m", "lipro_fff.workers", str(os.getpid())],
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

    Each worker has a feeder thread that takes the lowest untaken task as soon as its
    worker is free, while fewer than ``ahead`` tasks are taken beyond the one this process
    needs next (that bounds the answers held in memory). ``result(j, here)`` gives task
    j's layer features: this process plans tasks itself with ``here`` whenever the one it
    needs is still with a worker and one is left to take, so no core waits. A task's
    exception is raised, and a worker's warnings are issued, by ``result`` for that task,
    in the caller's thread, as planning in this process would.
    """

    def __init__(self, tasks: list[range], n: int, model: Any, settings: Any, ahead: int):
        self.tasks, self.ahead = tasks, ahead
        self.taken = 1  # tasks below this are taken; task 0 is this process's
        self.wanted = 1  # the task this process needs next
        self.answers: dict[int, tuple[bool, Any, list]] = {}  # j -> (ok, works or error, warnings)
        self.stopped = False
        self.cond = threading.Condition()
        self.workers = [Worker(model, settings) for _ in range(n)]
        self.feeders = [threading.Thread(target=self._feed, args=(w,)) for w in self.workers]
        for feeder in self.feeders:
            feeder.daemon = True
            feeder.start()

    def _take(self) -> int | None:
        """The lowest untaken task, now taken, or None (call with the lock held)."""
        if self.stopped or self.taken >= len(self.tasks):
            return None
        self.taken += 1
        return self.taken - 1

    def _feed(self, worker: Worker) -> None:
        while True:
            with self.cond:
                self.cond.wait_for(lambda: self.stopped or self.taken - self.wanted < self.ahead)
                j = self._take()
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
                k = j if j >= self.taken else None  # nobody has it: plan it here
                if k is not None:
                    self.taken = j + 1
                elif self.taken - self.wanted <= self.ahead:
                    k = self._take()  # a later one, here, while a worker has this one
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
            works = list(layer_features(slicer, job["settings"], layers, process=False))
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
