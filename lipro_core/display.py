"""Is this SDL video driver a real screen? Shared by every plugin that opens a window.

SDL's ``dummy`` and ``offscreen`` drivers draw into memory only: a projector or a viewer
on them would show nothing while the job goes on, so they are refused unless
LIPRO_ALLOW_DUMMY_DISPLAY=1 (the tests set it and read the frames back). pygame is
passed in by the caller, so importing this module imports no SDL.
"""

from __future__ import annotations

import os
import tempfile
from typing import Any

HEADLESS_DRIVERS = ("dummy", "offscreen")
ALLOW_ENV = "LIPRO_ALLOW_DUMMY_DISPLAY"


def shows_nothing(driver: str) -> bool:
    """True for SDL drivers that draw into memory only (dummy, offscreen), unless ALLOW_ENV=1."""
    return driver in HEADLESS_DRIVERS and os.environ.get(ALLOW_ENV) != "1"


def init_video(pygame: Any) -> str:
    """``pygame.display.init()``; the SDL video driver's name.

    With no valid XDG_RUNTIME_DIR, libwayland prints "error: XDG_RUNTIME_DIR is invalid"
    while SDL probes for a wayland compositor (there can be none); the probe then runs with
    an empty private directory there, so lipro's own error stays the only line on stderr.
    """
    runtime = os.environ.get("XDG_RUNTIME_DIR")
    if runtime and os.path.isdir(runtime):
        pygame.display.init()
        return pygame.display.get_driver()
    with tempfile.TemporaryDirectory(prefix="lipro-xdg-") as empty:
        os.environ["XDG_RUNTIME_DIR"] = empty
        try:
            pygame.display.init()
        finally:
            if runtime is None:
                del os.environ["XDG_RUNTIME_DIR"]
            else:
                os.environ["XDG_RUNTIME_DIR"] = runtime
    return pygame.display.get_driver()
