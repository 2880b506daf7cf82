"""A virtual projector: records every frame shown, when and for how long (``--port sim``).

Same interface as the dlp plugin's pygame display: ``size``, ``show(image) -> float``
(time.monotonic() after the "flip"), ``blank()``, ``close()``.
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass

import numpy as np

from lipro_core.errors import MachineError


@dataclass
class Frame:
    """One exposure: when it was shown, how long it stayed, and what it was."""

    number: int
    shown: float
    duration: float | None
    lit_pixels: int
    digest: str
    image: np.ndarray | None = None


class VirtualProjector:
    """Records frames instead of lighting resin; keeps the images when ``keep_images``."""

    def __init__(self, size: tuple[int, int], keep_images: bool = False):
        self.size = (int(size[0]), int(size[1]))
        self.keep_images = keep_images
        self.frames: list[Frame] = []
        self.blanks = 0
        self.closed = False
        self._lit: Frame | None = None

    @classmethod
    def for_settings(cls, settings, keep_images: bool = False) -> VirtualProjector:
        """Sized like the dlp images: resolution_x × resolution_y, swapped for rotate 90/270."""
        w, h = int(settings["resolution_x"]), int(settings["resolution_y"])
        if int(settings.get("rotate", 0)) in (90, 270):
            w, h = h, w
        return cls((w, h), keep_images)

    def show(self, image: np.ndarray) -> float:
        if self.closed:
            raise MachineError("the virtual projector is closed")
        if image.shape != (self.size[1], self.size[0]) or image.dtype != np.uint8:
            raise MachineError(
                f"image of shape {image.shape} {image.dtype} does not fit the "
                f"{self.size[0]}×{self.size[1]} virtual projector"
            )
        self._end_frame()
        data = np.ascontiguousarray(image)
        frame = Frame(
            number=len(self.frames),
            shown=time.monotonic(),
            duration=None,
            lit_pixels=int(np.count_nonzero(data)),
            digest=hashlib.sha1(data.data).hexdigest(),
            image=data.copy() if self.keep_images else None,
        )
        self.frames.append(frame)
        self._lit = frame
        return frame.shown

    def blank(self) -> None:
        self._end_frame()
        self.blanks += 1

    def close(self) -> None:
        self._end_frame()
        self.closed = True

    @property
    def is_lit(self) -> bool:
        return self._lit is not None

    def _end_frame(self) -> None:
        if self._lit is not None:
            self._lit.duration = time.monotonic() - self._lit.shown
            self._lit = None

    def summary(self) -> dict:
        """Frames shown and their total light time in seconds."""
        return {"frames": len(self.frames), "exposure": sum(f.duration or 0.0 for f in self.frames)}
