"""The projector as a pygame (SDL2) full-screen window at its native resolution.

On a Raspberry Pi console SDL uses its ``kmsdrm`` driver, on a desktop x11 or wayland
(docs/pi-projector.md). SDL's ``dummy`` and ``offscreen`` drivers show nothing, so they are
refused unless LIPRO_ALLOW_DUMMY_DISPLAY=1 (tests set it and read the frames back).

The test of "is this SDL driver a real screen" is the core's (``lipro_core.display``).
"""

from __future__ import annotations

import os
import time

import numpy as np

from lipro_core.display import HEADLESS_DRIVERS, init_video, shows_nothing
from lipro_core.plugin import MachineError, Settings


def image_size(settings: Settings) -> tuple[int, int]:
    """(width, height) in pixels of the images a dlp job shows, after ``image_rotate``."""
    w, h = int(settings.resolution_x), int(settings.resolution_y)
    return (h, w) if int(settings.image_rotate) in (90, 270) else (w, h)


def check_mode(native: tuple[int, int], wanted: tuple[int, int], index: int) -> None:
    """Refuse a display whose native mode is not the projector's resolution."""
    if tuple(native) != tuple(wanted):
        raise MachineError(
            f"display {index} runs at {native[0]}×{native[1]} px but the job's images are "
            f"{wanted[0]}×{wanted[1]} px (resolution_x, resolution_y, image_rotate); set the "
            f"projector's mode (HDMI mode on a Raspberry Pi) or fix the settings"
        )


class PygameDisplay:
    """Full-screen, cursor hidden, black between exposures; ``show`` returns the flip time.

    The display interface (also the sim plugin's VirtualProjector): ``size``,
    ``show(image) -> float`` (``clock()`` right after the flip), ``blank()``, ``clock()``,
    ``wait(seconds)`` and ``close()``.
    """

    def __init__(self, size: tuple[int, int], index: int = 0):
        os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
        import pygame

        self._pg = pygame
        try:
            driver = init_video(pygame)
        except pygame.error as exc:
            raise MachineError(
                f"cannot open a display for the projector ({exc}); see docs/pi-projector.md"
            ) from None
        headless = driver in HEADLESS_DRIVERS
        if shows_nothing(driver):
            pygame.display.quit()
            raise MachineError(
                f"SDL video driver {driver!r} shows nothing; run on the projector's console "
                f"(kmsdrm) or desktop (x11/wayland), see docs/pi-projector.md"
            )
        sizes = pygame.display.get_desktop_sizes()
        if index >= len(sizes):
            pygame.display.quit()
            raise MachineError(
                f"setting 'display': {index} is not a display; this machine has "
                f"{len(sizes)} (0 to {len(sizes) - 1})"
            )
        if not headless:
            try:
                check_mode(sizes[index], size, index)
            except MachineError:
                pygame.display.quit()
                raise
        self.size = (int(size[0]), int(size[1]))
        # headless drivers make a FULLSCREEN surface their own fixed size: use a plain window
        flags = pygame.NOFRAME if headless else pygame.FULLSCREEN | pygame.NOFRAME
        self.screen = pygame.display.set_mode(self.size, flags, display=index)
        if self.screen.get_size() != self.size:
            got = self.screen.get_size()
            pygame.display.quit()
            check_mode(got, self.size, index)
        pygame.mouse.set_visible(False)
        self._grey = [(v, v, v) for v in range(256)]
        self.blank()

    @classmethod
    def for_settings(cls, settings: Settings) -> PygameDisplay:
        return cls(image_size(settings), int(settings.display))

    def show(self, image: np.ndarray) -> float:
        """Put the (H, W) uint8 image on screen; return time.monotonic() right after the flip."""
        pg = self._pg
        if image.shape != (self.size[1], self.size[0]) or image.dtype != np.uint8:
            raise MachineError(
                f"image of shape {image.shape} {image.dtype} does not fit the "
                f"{self.size[0]}×{self.size[1]} projector"
            )
        frame = pg.image.frombuffer(np.ascontiguousarray(image).data, self.size, "P")
        frame.set_palette(self._grey)
        self.screen.blit(frame, (0, 0))
        pg.display.flip()
        shown = time.monotonic()
        pg.event.pump()
        return shown

    @staticmethod
    def clock() -> float:
        """The display's time base (``show`` returns it): time.monotonic()."""
        return time.monotonic()

    @staticmethod
    def wait(seconds: float) -> None:
        """Really wait: the resin is exposed, the stage settles."""
        if seconds > 0:
            time.sleep(seconds)

    def blank(self) -> None:
        self.screen.fill((0, 0, 0))
        self._pg.display.flip()
        self._pg.event.pump()

    def close(self) -> None:
        if self._pg.display.get_init():
            self.screen.fill((0, 0, 0))
            self._pg.display.flip()
            self._pg.display.quit()
