"""Safety limits checked on every line before it reaches a machine.

``Limits.from_settings(technology, settings)`` reads the build volume from the technology
and ``max_nozzle_temperature``, ``max_bed_temperature`` and ``max_speed`` (mm/s) from the
settings: keys of the core's machine fragment (``lipro_core.machine``), which every
technology's settings have, so no check is skipped. ``check(line)`` follows the
machine state (G90/G91, G92 offsets, G28) so absolute positions are known, and raises
MachineError for a move outside the volume, a temperature or a feed rate above the limit.
Arcs (G2/G3) are checked at their end point.
"""

from __future__ import annotations

import io
import math
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lipro_core.errors import MachineError
from lipro_core.machine import limit
from lipro_core.printer.gcode import parse, strip_comment

AXES = ("X", "Y", "Z")
MOVES = frozenset({"G0", "G1", "G2", "G3"})
NOZZLE = frozenset({"M104", "M109"})
BED = frozenset({"M140", "M190"})
#: Tolerance on the build volume, mm (rounding in printed coordinates).
TOLERANCE = 1e-4

#: A run of plain moves as the planner writes them ("G1 X1.5 Y2 E0.03 F1800"), each line
#: ending in a newline: nothing that ``parse`` could read differently (no comment, no '*').
_RUN = re.compile(r"^(?:G[01](?: [XYZEF]-?[0-9]++(?:\.[0-9]++)?+)*+\n)++", re.MULTILINE)
#: The letters and newlines of such a run as spaces: what is left is one number per word.
_LETTERS = bytes.maketrans(b"GXYZEF\n", b"       ")


@dataclass
class Limits:
    """The machine's limits and the position state needed to check absolute moves."""

    volume: np.ndarray
    max_nozzle: float | None = None
    max_bed: float | None = None
    max_feed: float | None = None  # mm/min
    absolute: bool = True
    position: dict[str, float | None] = field(default_factory=lambda: dict.fromkeys(AXES))
    offset: dict[str, float] = field(default_factory=lambda: dict.fromkeys(AXES, 0.0))

    def __post_init__(self) -> None:
        # NaN compares false with everything: a NaN bound would let every move through
        if not np.isfinite(self.volume).all():
            raise MachineError(
                f"the build volume {np.asarray(self.volume).tolist()} is not finite; "
                "check the settings that size it (bed_size, max_height, ...)"
            )

    @classmethod
    def from_settings(cls, technology: Any, settings: Mapping[str, Any]) -> Limits:
        """The limits of ``lipro_core.machine``'s keys (the core's defaults where absent)."""
        volume = np.asarray(technology.build_volume(settings), dtype=float).reshape(2, 3)
        return cls(
            volume=volume,
            max_nozzle=float(limit(settings, "max_nozzle_temperature")),
            max_bed=float(limit(settings, "max_bed_temperature")),
            max_feed=float(limit(settings, "max_speed")) * 60.0,
        )

    def check_all(self, lines: Iterable[str], where: str = "") -> str:
        """Check every line in order (the state advances as it goes); return them as text.

        The text (each line followed by a newline) is what was checked, to be written as is.
        Runs of plain absolute G0/G1 moves (what a layer mostly is) are checked at once
        with numpy; anything else, and any run where something is out of bounds, goes
        line by line through ``check``, so the result and the message are the same.
        """
        lines = list(lines)
        text = "\n".join(lines) + "\n" if lines else ""
        if text.count("\n") != len(lines):  # a line holds a newline: no runs to find
            self._check_lines(lines, 0, where)
            return text
        done, pos = 0, 0  # lines checked, and where they end in the text
        for run in _RUN.finditer(text):
            start = done + text.count("\n", pos, run.start())
            self._check_lines(lines[done:start], done, where)
            done, pos = start + run.group().count("\n"), run.end()
            if not (self.absolute and self._plain_moves(run.group())):
                self._check_lines(lines[start:done], start, where)
        self._check_lines(lines[done:], done, where)
        return text

    def _check_lines(self, lines: list[str], first: int, where: str) -> None:
        """``check`` each of ``lines``, numbered from ``first`` (0-based) in the messages."""
        for k, line in enumerate(lines, first + 1):
            self.check(line, f"{where} line {k}" if where else "")

    def _plain_moves(self, run: str) -> bool:
        """Check a ``_RUN`` of absolute moves with numpy; False to have it checked line by line."""
        raw = run.encode("ascii")
        codes = np.frombuffer(raw, np.uint8)
        letters = codes[codes >= ord("A")]  # one letter per word, G included
        # read as one row: np.loadtxt rounds like float() and is fast
        values = np.loadtxt(io.BytesIO(raw.translate(_LETTERS)), ndmin=1)
        if len(values) != len(letters) or not np.isfinite(values).all():
            return False
        feed = values[letters == ord("F")]
        if len(feed) and (
            feed.min() <= 0
            or (self.max_feed is not None and feed.max() > self.max_feed + TOLERANCE)
        ):
            return False
        last: dict[str, float] = {}
        for i, axis in enumerate(AXES):
            v = values[letters == ord(axis)] + self.offset[axis]
            if not len(v):
                continue
            if v.min() < self.volume[0, i] - TOLERANCE or v.max() > self.volume[1, i] + TOLERANCE:
                return False
            last[axis] = float(v[-1])
        self.position.update(last)
        return True

    def check(self, line: str, where: str = "") -> None:
        """Raise MachineError if ``line`` would break a limit; otherwise update the state.

        A refused line leaves the state as it was (it never reaches the machine).
        """
        code, p = parse(line)
        if not code:
            return
        at = f"{where}: " if where else ""
        if "*" in strip_comment(line):
            raise MachineError(
                f"{at}refused {line.strip()!r}: Marlin reads '*' as the start of the checksum"
            )
        for letter, value in p.items():
            if not math.isnan(value) and not math.isfinite(value):
                raise MachineError(f"{at}refused {line.strip()!r}: {letter} is not a finite number")
        if code in MOVES:
            self._move(line, p, at)
        elif code == "G90":
            self.absolute = True
        elif code == "G91":
            self.absolute = False
        elif code == "G92":
            self._set_position(p)
        elif code == "G28":
            self._home(p)
        elif code == "G20":
            raise MachineError(f"{at}refused {line.strip()!r}: inch units (G20) are not supported")
        elif code in NOZZLE:
            self._temperature(line, p, self.max_nozzle, "max_nozzle_temperature", at)
        elif code in BED:
            self._temperature(line, p, self.max_bed, "max_bed_temperature", at)

    def _move(self, line: str, p: dict[str, float], at: str) -> None:
        feed = p.get("F")
        if feed is not None and (math.isnan(feed) or feed <= 0):
            raise MachineError(f"{at}refused {line.strip()!r}: F needs a positive feed rate")
        if feed is not None and self.max_feed is not None and feed > self.max_feed + TOLERANCE:
            raise MachineError(
                f"{at}refused {line.strip()!r}: feed rate F{feed:g} mm/min is above max_speed "
                f"{self.max_feed / 60:g} mm/s (F{self.max_feed:g})"
            )
        moved: dict[str, float | None] = {}
        for i, axis in enumerate(AXES):
            value = p.get(axis)
            if value is None:
                continue
            if math.isnan(value):
                raise MachineError(f"{at}refused {line.strip()!r}: {axis} has no number")
            if self.absolute:
                target = value + self.offset[axis]
            else:
                current = self.position[axis]
                target = None if current is None else current + value
            moved[axis] = target
            if target is None:
                continue
            lo, hi = self.volume[0, i], self.volume[1, i]
            if target < lo - TOLERANCE or target > hi + TOLERANCE:
                raise MachineError(
                    f"{at}refused {line.strip()!r}: {axis} would go to {target:g} mm, outside the "
                    f"build volume {axis} {lo:g}..{hi:g} mm"
                )
        self.position.update(moved)  # only a line that passed moves the tracked position

    def _set_position(self, p: dict[str, float]) -> None:
        for axis in AXES:
            value = p.get(axis)
            if value is None:
                continue
            current = self.position[axis]
            if current is None:
                # Not homed: the line declares where the machine is (e.g. a resume's G92 Z).
                self.offset[axis] = 0.0
                self.position[axis] = value
            else:
                self.offset[axis] = current - value

    def _home(self, p: dict[str, float]) -> None:
        axes = [a for a in AXES if a in p] or list(AXES)
        for axis in axes:
            self.position[axis] = 0.0
            self.offset[axis] = 0.0

    @staticmethod
    def _temperature(line: str, p: dict[str, float], limit: float | None, name: str, at: str):
        for letter in ("S", "R"):
            value = p.get(letter)
            if value is None:
                continue
            if math.isnan(value) or value < 0:
                raise MachineError(
                    f"{at}refused {line.strip()!r}: {letter} needs a temperature >= 0"
                )
            if limit is not None and value > limit:
                raise MachineError(
                    f"{at}refused {line.strip()!r}: {value:g} °C is above {name} {limit:g} °C"
                )


def check_templates(technology, settings, model, prologue: Iterable[str]) -> Limits:
    """Check a job's start and end templates before anything is sent; return the Limits.

    The start lines advance the returned state (the layers are checked from there).
    Positions after the last layer are not known yet, so the end template is checked
    on a fresh state here (absolute moves, temperatures, feed rates) and again, with
    the real state, when it is sent.
    """
    limits = Limits.from_settings(technology, settings)
    limits.check_all(prologue, "start G-code")
    if model is not None:
        end = technology.start(model, settings).epilogue()  # templates only: nothing sliced
        Limits.from_settings(technology, settings).check_all(end, "end G-code")
    return limits
