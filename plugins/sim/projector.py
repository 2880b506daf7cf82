"""A virtual projector: records every frame shown, when and for how long (``--port sim``).

Same interface as the dlp plugin's pygame display: ``size``, ``show(image) -> float``
(``clock()`` after the "flip"), ``blank()``, ``clock()``, ``wait(seconds)``, ``close()``.
Time is simulated by default: ``wait`` advances the projector's own clock at once and
records the wait, so a job's exposures and settle times cost nothing; ``realtime=True``
(``--port "sim:?realtime=1"``) waits for real, on time.monotonic().
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass
from urllib.parse import parse_qsl, urlsplit

import numpy as np

from lipro_core.plugin import MachineError, SettingsError
from lipro_core.settings import parse_bool

_last: list[VirtualProjector] = []


def last_projector() -> VirtualProjector | None:
    """The virtual projector most recently made (for tests of ``--port sim`` runs)."""
    return _last[-1] if _last else None


def realtime_option(target: str) -> bool:
    """The ``realtime`` flag of a ``sim:?realtime=1`` target (false when absent)."""
    query = urlsplit(target).query if "?" in target else ""
    for key, text in parse_qsl(query, keep_blank_values=True):
        if key == "realtime":
            try:
                return parse_bool(text)
            except ValueError:
                raise SettingsError(
                    f"port {target!r}: realtime={text!r}; use realtime=1 or 0"
                ) from None
    return False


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
    """Records frames instead of lighting resin; keeps the images when ``keep_images``.

    ``waits`` lists every ``wait(seconds)`` asked for; ``now`` is the simulated clock.
    """

    def __init__(self, size: tuple[int, int], keep_images: bool = False, realtime: bool = False):
        self.size = (int(size[0]), int(size[1]))
        self.keep_images = keep_images
        self.realtime = realtime
        self.frames: list[Frame] = []
        self.waits: list[float] = []
        self.blanks = 0
        self.closed = False
        self.now = 0.0
        self._lit: Frame | None = None
        self._lit_for = 0.0  # simulated seconds waited since the lit frame was shown
        _last[:] = [self]

    @classmethod
    def for_settings(
        cls, settings, keep_images: bool = False, realtime: bool = False
    ) -> VirtualProjector:
        """Sized like the dlp images: resolution_x × resolution_y, turned by image_rotate 90|270."""
        w, h = int(settings["resolution_x"]), int(settings["resolution_y"])
        if int(settings.get("image_rotate", 0)) in (90, 270):
            w, h = h, w
        return cls((w, h), keep_images, realtime)

    @classmethod
    def for_target(cls, target: str, settings) -> VirtualProjector:
        """The projector for a ``sim`` / ``sim:?realtime=1`` port."""
        return cls.for_settings(settings, realtime=realtime_option(target))

    def clock(self) -> float:
        """Seconds on the projector's clock: simulated, or time.monotonic() when realtime."""
        return time.monotonic() if self.realtime else self.now

    def wait(self, seconds: float) -> None:
        """Let ``seconds`` pass: at once on the simulated clock, for real when realtime."""
        seconds = max(float(seconds), 0.0)
        self.waits.append(seconds)
        if self.realtime:
            time.sleep(seconds)
        else:
            self.now += seconds
            self._lit_for += seconds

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
            shown=self.clock(),
            duration=None,
            lit_pixels=int(np.count_nonzero(data)),
            digest=hashlib.sha1(data.data).hexdigest(),
            image=data.copy() if self.keep_images else None,
        )
        self.frames.append(frame)
        self._lit = frame
        self._lit_for = 0.0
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
            # simulated: the waits themselves, so a planned exposure is recorded exactly
            lit = self._lit
            lit.duration = self.clock() - lit.shown if self.realtime else self._lit_for
            self._lit = None

    def summary(self) -> dict:
        """Frames shown and their total light time in seconds."""
        return {"frames": len(self.frames), "exposure": sum(f.duration or 0.0 for f in self.frames)}
