"""The layer-image pipeline every resin sink shares: work on a few threads, results in order.

Encoding a layer (zlib for a PNG, numpy for a ``.goo`` run-length image) releases the GIL, so
a small thread pool overlaps it with slicing and rasterising. ``Ordered`` keeps at most
``ahead`` layers in flight, so memory stays flat however many layers the job has, and hands
the results back in the order they were submitted: the output's bytes do not depend on how
the threads were scheduled.
"""

from __future__ import annotations

import os
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any, ClassVar

import numpy as np

from lipro_core.plugin import LayerPlan, LiproError, Sink

#: Layers in flight at once: enough to keep every thread busy, few enough that a 12K
#: layer's images (tens of MB each) do not pile up.
AHEAD = 4


def threads() -> int:
    """Encoder threads: one per core, at most four."""
    return max(1, min(4, os.cpu_count() or 1))


class Ordered:
    """Runs ``fn(*args)`` on a thread pool; ``submit`` returns the finished results in order.

    ``submit`` blocks (by finishing the oldest task) while more than ``ahead`` are pending;
    ``drain`` finishes the rest; ``cancel`` drops what has not started.
    """

    def __init__(self, ahead: int = AHEAD, workers: int | None = None):
        self.ahead = ahead
        self.pool = ThreadPoolExecutor(max_workers=workers or threads())
        self.pending: deque[tuple[Any, Future]] = deque()

    def submit(self, key: Any, fn: Callable[..., Any], *args: Any) -> list[tuple[Any, Any]]:
        """Queue ``fn(*args)`` under ``key``; the (key, result) pairs now due, oldest first."""
        self.pending.append((key, self.pool.submit(fn, *args)))
        done = []
        while len(self.pending) > self.ahead:
            done.append(self._pop())
        return done

    def drain(self) -> list[tuple[Any, Any]]:
        """Every pending (key, result), in order; then the pool is shut down."""
        done = [self._pop() for _ in range(len(self.pending))]
        self.pool.shutdown()
        return done

    def cancel(self) -> None:
        self.pending.clear()
        self.pool.shutdown(cancel_futures=True)

    def _pop(self) -> tuple[Any, Any]:
        key, future = self.pending.popleft()
        return key, future.result()


def imap(
    fn: Callable[[Any], Any], items: Iterable[Any], ahead: int = AHEAD
) -> Iterator[tuple[Any, Any]]:
    """(item, fn(item)) for each item, in order, with up to ``ahead`` computed on threads."""
    work = Ordered(ahead)
    try:
        for item in items:
            yield from work.submit(item, fn, item)
        yield from work.drain()
    finally:
        work.cancel()


def lit_rows(image: np.ndarray) -> np.ndarray:
    """The indices of the rows with a non-zero pixel of a uint8 image (one pass: each row's
    maximum)."""
    return np.flatnonzero(image.max(axis=1))


def lit_span(image: np.ndarray) -> slice:
    """The rows from the first to the last one with a non-zero pixel (empty if none is)."""
    lit = lit_rows(image)
    return slice(int(lit[0]), int(lit[-1]) + 1) if len(lit) else slice(0, 0)


class ImageSink(Sink):
    """A file of layer images: each layer encoded on the pipeline's threads, stored in order.

    Subclasses give ``begin`` (create the output), ``encode`` (a layer's image -> bytes, run
    on a worker thread, so it must not touch ``self`` state that ``store`` changes; ``rows``
    is ``lit_span(image)``: the image is dark above and below them),
    ``store`` (write one encoded layer, in layer order), ``finish`` (complete the file after
    the last layer) and ``discard`` (remove an unfinished file). The counts and totals the
    summaries need (``count``, ``print_time``, ``material``, ``slow``) are kept here.
    """

    needs: ClassVar[frozenset[str]] = frozenset({"image"})

    def open(self, prologue: list[str]) -> None:
        self.count = 0
        self.print_time = 0.0
        self.material = 0.0
        self.slow = 0
        self.shape: tuple[int, int] | None = None
        self.started = time.monotonic()
        self.begin()
        self.work = Ordered()

    def write(self, layer: LayerPlan) -> None:
        image = layer.image
        if image is None or image.dtype != np.uint8 or image.ndim != 2:
            raise LiproError(f"layer {layer.index} has no (H, W) uint8 image to write")
        if self.shape is None:
            self.shape = image.shape
            self.first_image(image)
        elif image.shape != self.shape:
            raise LiproError(
                f"layer {layer.index} image is {image.shape}, earlier ones {self.shape}"
            )
        for key, done in self.work.submit(self.count, self._encode, image, layer):
            self._store(key, done)
        self.count += 1
        self.print_time += layer.time
        self.material += layer.material

    def _encode(self, image: np.ndarray, layer: LayerPlan) -> tuple[bytes, int]:
        rows = lit_span(image)
        return self.encode(image, layer, rows), np.count_nonzero(image[rows])

    def _store(self, k: int, done: tuple[bytes, int]) -> None:
        data, lit = done
        self.store(k, data)
        size = self.shape[0] * self.shape[1]
        self.slow += 100.0 * lit / size > float(self.settings.area_fill)

    def close(self, epilogue: list[str]) -> dict:
        for key, done in self.work.drain():
            self._store(key, done)
        self.finish()
        return {
            "file": self.target,
            "layers": self.count,
            "print_time_s": round(self.print_time, 1),
            "material_ml": round(self.material / 1000.0, 3),
            "export_s": round(time.monotonic() - self.started, 2),
        }

    def abort(self, reason: str) -> None:
        """Drop the unfinished file."""
        work = getattr(self, "work", None)
        if work is not None:
            work.cancel()
        self.discard()

    def first_image(self, image: np.ndarray) -> None:
        """Check the first layer's image against the output format (its shape is now known)."""

    def begin(self) -> None:
        raise NotImplementedError

    def encode(self, image: np.ndarray, layer: LayerPlan, rows: slice) -> bytes:
        raise NotImplementedError

    def store(self, k: int, data: bytes) -> None:
        raise NotImplementedError

    def finish(self) -> None:
        raise NotImplementedError

    def discard(self) -> None:
        raise NotImplementedError
