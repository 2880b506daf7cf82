"""Progress of a run: silent, one updating terminal line, or one log line per layer."""

from __future__ import annotations

import logging
import sys
import time
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from lipro_core.runner import Run

log = logging.getLogger("lipro")


class Progress:
    """Progress reporting; this base class is silent (not a terminal, or --quiet)."""

    def start(self, run: Run) -> None:
        self.total = len(run.layers)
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
