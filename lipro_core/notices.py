"""Warnings for people: ``lipro: warning: <one sentence>`` on stderr, each once per job.

The core and plugins warn with ``warnings.warn`` (``MeshWarning``, ``OpenMeshWarning``,
``EmptyLayerWarning``, ...); inside ``shown()`` every ``UserWarning`` is printed as one
line without Python's source line, the first time its text appears, and not at all
when ``quiet``. Outside it (a library user), Python's own warning machinery applies.
"""

from __future__ import annotations

import contextlib
import sys
import warnings
from collections.abc import Iterator
from typing import IO


def line(message: Warning | str) -> str:
    """The one-line text of a warning: its first line, stripped."""
    text = str(message).strip()
    return text.splitlines()[0] if text else ""


@contextlib.contextmanager
def shown(quiet: bool = False, stream: IO[str] | None = None) -> Iterator[set[str]]:
    """Print warnings raised in the block as ``lipro: warning: ...`` lines, each text once;
    yields the set of texts shown so far."""
    seen: set[str] = set()

    def show(message, category, filename, lineno, file=None, text=None) -> None:
        one = line(message)
        if quiet or not one or one in seen:
            return
        seen.add(one)
        print(f"lipro: warning: {one}", file=stream or sys.stderr, flush=True)

    with warnings.catch_warnings():
        warnings.simplefilter("always", UserWarning)  # dedup is ours: once per job, by text
        warnings.showwarning = show
        yield seen
