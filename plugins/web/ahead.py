"""Layers planned ahead: while no preview request runs, one background thread plans the
layers around the last one the page asked for, so that the slider's next layer, near or
far, is an answer already made (issue 17).

``Ahead.serving()`` wraps every HTTP request (``Serving``, the app's middleware);
``Ahead.after(work, k)`` is called when
layer ``k`` of ``work`` has been answered. The thread then walks ``order(k, n)`` (outward
from k in blocks, each block upward, so most layers continue the skins' window of the one
before) and makes each layer's answer with ``make(work, j)`` unless ``have(work, j)``. It
waits while a request is in flight and for ``QUIET`` after it, so a request that arrives
waits at most for the one layer being planned; a newer ``after`` restarts the walk from its
layer; the thread ends when its walk is done (the next ``after`` starts another).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

#: layers per block of the walk (about a skins' window: one window rebuilt per block)
BLOCK = 8
#: seconds without a request before the walk goes on (the page's requests come in bursts:
#: a layer's Section and tool paths, a slider drag, a page load)
QUIET = 0.25


def order(k: int, n: int, limit: int | None = None) -> Iterator[int]:
    """Layers 0..n-1 outward from ``k`` in blocks of ``BLOCK``, each block upward:
    k..k+B-1, k-B..k-1, k+B..k+2B-1, ...; at most ``limit`` of them."""
    limit = n if limit is None else min(limit, n)
    given, i = 0, 0
    while given < limit and (k + i * BLOCK < n or k - (i - 1) * BLOCK > 0):
        blocks = [(k - i * BLOCK, k - (i - 1) * BLOCK)] if i else []
        blocks.append((k + i * BLOCK, k + (i + 1) * BLOCK))
        for lo, hi in blocks:
            for j in range(max(lo, 0), min(hi, n)):
                if given == limit:
                    return
                given += 1
                yield j
        i += 1


class Serving:
    """ASGI middleware: the layers planned ahead (``app.state.ahead``) wait while an HTTP
    request runs."""

    def __init__(self, app: Any):
        self.app = app

    async def __call__(self, scope, receive, send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        with scope["app"].state.ahead.serving():
            await self.app(scope, receive, send)


class Ahead:
    """One background thread that makes layer answers while no request runs."""

    def __init__(
        self,
        make: Callable[[Any, int], Any],
        have: Callable[[Any, int], bool],
        limit: int | None = None,
    ):
        self._make, self._have, self.limit = make, have, limit
        self._cond = threading.Condition()
        self._busy = 0
        self._last = 0.0  # when the last request ended (time.monotonic)
        self._target: tuple[Any, int] | None = None
        self._thread: threading.Thread | None = None
        self.planned = 0  # layers this thread has made (for tests and the bench)

    @contextmanager
    def serving(self) -> Iterator[None]:
        """While a request runs: the thread waits before its next layer."""
        with self._cond:
            self._busy += 1
        try:
            yield
        finally:
            with self._cond:
                self._busy -= 1
                self._last = time.monotonic()
                self._cond.notify_all()

    def after(self, work: Any, k: int) -> None:
        """Layer ``k`` of ``work`` was answered: plan around it from now on."""
        with self._cond:
            self._target = (work, k)
            if self._thread is None:
                self._thread = threading.Thread(target=self._run, name="lipro-ahead", daemon=True)
                self._thread.start()
            self._cond.notify_all()

    def stop(self) -> None:
        """End the walk after the layer being planned (the next ``after`` starts another)."""
        with self._cond:
            self._target = None
            self._cond.notify_all()

    def close(self, timeout: float | None = 30) -> None:
        """``stop`` and wait for the thread to end (the app's shutdown)."""
        self.stop()
        with self._cond:
            thread = self._thread
        if thread is not None:
            thread.join(timeout)

    def idle(self, timeout: float | None = None) -> bool:
        """Wait until the thread has nothing left to do (True) or ``timeout`` passed."""
        with self._cond:
            return self._cond.wait_for(lambda: self._thread is None, timeout)

    def _run(self) -> None:
        while True:
            with self._cond:
                target = self._target
                if target is None:
                    self._thread = None
                    self._cond.notify_all()
                    return
            if self._walk(target):
                with self._cond:
                    if self._target is target:
                        self._target = None

    def _quiet(self, target: tuple[Any, int]) -> bool:
        """Wait until no request has run for ``QUIET`` s; False if a newer target came."""
        with self._cond:
            while self._target is target:
                wait = None if self._busy else self._last + QUIET - time.monotonic()
                if wait is not None and wait <= 0:
                    return True
                self._cond.wait(wait)
            return False

    def _walk(self, target: tuple[Any, int]) -> bool:
        """Make the answers around the target's layer; False when a newer target came."""
        work, k = target
        for j in order(k, work.layer_count, self.limit):
            if not self._quiet(target):
                return False
            if self._have(work, j):
                continue
            try:
                self._make(work, j)
            except Exception:  # the page's own request for this layer reports it
                return True
            self.planned += 1
        return True
