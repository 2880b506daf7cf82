"""Process scheduling of FFF planning: how many processes, which layers each task holds.

``parallel_features`` gives the same (k, section, LayerFeatures) stream as
``planner.layer_features``, computed by this process and ``workers - 1`` worker processes
(``lipro_fff.workers``).
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from typing import Any

from lipro_fff import planner
from lipro_fff.planner import LayerFeatures

from lipro_core.plugin import Section, Settings

#: layers per task sent to a worker process (each task also slices the skins' margin)
CHUNK = 40
#: tasks in flight per worker (bounds the layers held in memory)
AHEAD = 2


def worker_count(settings: Settings) -> int:
    """Processes planning for ``workers`` (this one included): 0 = min(CPU count, 4),
    1 = this process only; never more than the CPU count."""
    n = int(settings["workers"]) if "workers" in settings else 1
    cpus = os.cpu_count() or 1
    return min(cpus, 4) if n == 0 else min(n, cpus)


def tasks(todo: range, chunk: int, workers: int) -> list[range]:
    """``todo`` in tasks of ``chunk`` layers, smaller towards the end: at most what is left
    over twice the number of processes, at least ``chunk // 4``, so that no process is left
    with a long task when the others run out (each task also slices its skins' margin)."""
    out, i, least = [], 0, max(1, chunk // 4)
    while i < len(todo):
        size = max(least, min(chunk, (len(todo) - i) // (2 * workers)))
        out.append(todo[i : i + size])
        i += size
    return out


def _start_pool(tasks: list[range], n: int, model: Any, settings: Settings, ahead: int) -> Any:
    """``n`` worker processes sharing ``tasks`` with this one (``lipro_fff.workers.Shared``)."""
    from lipro_fff.workers import Shared

    return Shared(tasks, n, model, settings, ahead)


def parallel_features(
    model: Any,
    slicer: Any,
    settings: Settings,
    todo: range,
    workers: int,
    chunk: int = 0,
    kept: Any = None,
) -> Iterator[tuple[int, Section, LayerFeatures]]:
    """``layer_features`` computed by ``workers`` processes: this one and ``workers - 1``.

    The layers go in tasks of ``chunk``. This process plans the first task itself (the
    first layer comes as fast as in-process) and starts the workers after its first layer;
    each worker takes the next task as soon as it is free, at most ``AHEAD`` per process
    beyond the one needed next. Whenever the task needed next is still with a worker,
    this process plans the next free task itself instead of waiting (it also orders and
    writes every layer, so it takes fewer). Closing the generator ends the workers.
    ``kept`` is ``layer_features``' (for what this process plans).
    """
    chunks = tasks(todo, chunk or CHUNK, workers)
    if workers < 2 or len(chunks) < 3:
        yield from planner.layer_features(slicer, settings, todo, process=False, kept=kept)
        return
    pool = None

    def here(layers: range) -> list:
        return list(planner.layer_features(slicer, settings, layers, process=False, kept=kept))

    try:
        for item in planner.layer_features(slicer, settings, chunks[0], process=False, kept=kept):
            yield item
            if pool is None:  # after the first layer: the workers start while task 0 goes on
                pool = _start_pool(chunks, workers - 1, model, settings, AHEAD * workers)
        for j in range(1, len(chunks)):
            yield from pool.result(j, here)
    finally:
        if pool is not None:
            pool.close()
