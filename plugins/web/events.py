"""Live events from the job threads to the WebSocket clients.

``publish(message)`` may be called from any thread; each subscriber (an asyncio queue on the
server's event loop) gets it at once. Frequent kinds (``layer``, ``temperatures``) are
coalesced per job or printer to at most one per ``INTERVAL``: the latest is sent when the
interval ends (or before any other event, so the order holds), so none is older than
``INTERVAL`` when it leaves.
"""

from __future__ import annotations

import asyncio
import contextlib
import threading
import time
from typing import Any

#: The least time between two coalesced events of one kind for one job or printer (s): at
#: most 12 a second, and a coalesced event leaves within 80 ms of what it reports.
INTERVAL = 0.08
#: Event kinds that are coalesced, and the key that tells their sources apart.
COALESCED = {"layer": "job", "temperatures": "printer"}


class EventBus:
    """Fan-out of JSON-able dicts to asyncio subscribers."""

    def __init__(self) -> None:
        self._loop: asyncio.AbstractEventLoop | None = None
        self._subscribers: set[asyncio.Queue] = set()
        self._last: dict[tuple, float] = {}
        self._pending: dict[tuple, dict] = {}
        self._lock = threading.Lock()

    def bind(self, loop: asyncio.AbstractEventLoop) -> None:
        """The loop the subscribers live on (the server's, at start-up)."""
        self._loop = loop

    def subscribe(self) -> asyncio.Queue:
        q: asyncio.Queue = asyncio.Queue(maxsize=1000)
        self._subscribers.add(q)
        return q

    def unsubscribe(self, q: asyncio.Queue) -> None:
        self._subscribers.discard(q)

    def publish(self, message: dict[str, Any]) -> None:
        """Send ``message`` to every subscriber (from any thread)."""
        message.setdefault("time", round(time.time(), 3))
        loop = self._loop
        if loop is None or loop.is_closed():
            return
        with contextlib.suppress(RuntimeError):  # the loop closed meanwhile
            loop.call_soon_threadsafe(self._on_loop, message)

    def _on_loop(self, message: dict) -> None:
        kind = message.get("event")
        if kind not in COALESCED:
            for key in list(self._pending):  # older: they go first, so the order holds
                self._flush(key)
            self._deliver(message)
            return
        key = (kind, message.get(COALESCED[kind]))
        now = time.monotonic()
        wait = self._last.get(key, -1e9) + INTERVAL - now
        if wait <= 0:
            self._last[key] = now
            self._deliver(message)
            return
        if key not in self._pending:
            self._loop.call_later(wait, self._flush, key)
        self._pending[key] = message

    def _flush(self, key: tuple) -> None:
        message = self._pending.pop(key, None)
        if message is not None:
            self._last[key] = time.monotonic()
            self._deliver(message)

    def _deliver(self, message: dict) -> None:
        for q in list(self._subscribers):
            with contextlib.suppress(asyncio.QueueFull):  # a stuck client loses events
                q.put_nowait(message)
