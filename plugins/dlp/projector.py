"""The ``projector`` sink: a DLP printer's Z stage over serial plus its projector display.

Per layer: send the Z moves, wait for M400's ``ok`` (the stage has stopped), wait
``settle_time``, show the image, keep it for the layer's exposure measured from the flip,
blank. The waits are the display's (``wait``/``clock``): real time on the pygame display,
simulated time on the sim plugin's virtual projector. On abort the projector goes dark
first, then the stage is stopped.
"""

from __future__ import annotations

import time
from collections.abc import Iterable
from typing import ClassVar

from lipro_dlp.display import image_size

from lipro_core.plugin import LayerPlan, MachineError, Sink
from lipro_core.printer.guard import check_templates


def open_display(target: str, settings):
    """The display for ``target`` from the ``lipro_open_display`` hook (sim, pygame, ...)."""
    from lipro_core.plugins import manager

    display = manager().hook.lipro_open_display(target=target, settings=settings)
    if display is None:
        raise MachineError(f"no plugin opens a projector display for {target!r}")
    return display


def open_stage(target: str, settings):
    """A connected Marlin line sender for the Z-stage board at ``target``."""
    from lipro_core.printer import LineSender, open_port

    sender = LineSender(open_port(target, settings), name=target)
    sender.connect()
    return sender


class ProjectorSink(Sink):
    """Expose each layer on the projector between Z-stage moves (``--port``)."""

    name: ClassVar[str] = "projector"
    description: ClassVar[str] = "DLP printer: Z stage over serial and a full-screen projector"
    suffixes: ClassVar[tuple[str, ...]] = ()
    needs: ClassVar[frozenset[str]] = frozenset({"image", "gcode"})

    display = None
    stage = None

    def open(self, prologue: list[str]) -> None:
        self.check = check_templates(self.technology, self.settings, self.model, prologue).check
        self.display = open_display(self.target, self.settings)
        wanted = image_size(self.settings)
        if tuple(self.display.size) != wanted:
            size = tuple(self.display.size)
            self.display.close()
            raise MachineError(
                f"projector display {self.target!r} is {size[0]}×{size[1]} px but the job's "
                f"images are {wanted[0]}×{wanted[1]} px (resolution_x, resolution_y, image_rotate)"
            )
        self.display.blank()
        self.stage = open_stage(self.target, self.settings)
        self.exposures: list[float] = []
        self._send(prologue)

    def _send(self, lines: Iterable[str]) -> None:
        for line in lines:
            self.check(line)
            self.stage.send(line)
        self.stage.wait_idle()

    def write(self, layer: LayerPlan) -> None:
        wait, clock = self._waits()
        self._send(layer.gcode)
        wait(float(self.settings.settle_time))
        shown = self.display.show(layer.image)
        wait(layer.exposure - (clock() - shown))  # timed from the flip
        self.display.blank()
        self.exposures.append(clock() - shown)

    def _waits(self):
        """The display's ``wait`` and ``clock``; real time for a display without them."""
        wait = getattr(self.display, "wait", None)
        clock = getattr(self.display, "clock", None)
        if wait is None or clock is None:
            return (lambda s: time.sleep(s) if s > 0 else None), time.monotonic
        return wait, clock

    def close(self, epilogue: list[str]) -> dict:
        try:
            self._send(epilogue)
        finally:
            self.display.close()
            self.stage.close()
        return {"layers": len(self.exposures), "exposure_s": round(sum(self.exposures), 2)}

    def abort(self, reason: str) -> None:
        """Blank the projector first, then stop the Z stage, then close both."""
        if self.display is not None:
            try:
                self.display.blank()
            finally:
                try:
                    self._stop_stage()
                finally:
                    self.display.close()
        else:
            self._stop_stage()

    def _stop_stage(self) -> None:
        if self.stage is None:
            return
        try:
            self.stage.send_now(self.technology.abort(self.settings))
        finally:
            self.stage.close()
