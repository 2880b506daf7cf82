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
_RUN = re.compile(rb"^(?:G[01](?: [XYZEF]-?[0-9]++(?:\.[0-9]++)?+)*+\n)++", re.MULTILINE)
#: Powers of ten a word's digits are scaled by: a number of up to 15 digits is an exact
#: integer in a float, and so is its power of ten, so their quotient is rounded once, to
#: the float nearest the decimal: what ``float()`` reads.
_DIGITS = 15
_POW10 = 10.0 ** np.arange(_DIGITS + 1)


class _Runs:
    """The words of ``_RUN`` matches in ``raw`` read at once: per run, for each of F, X, Y,
    Z, its smallest, largest and last value (NaN where the run has none), and whether every
    number could be read exactly (``readable``; one of more than 15 digits could not)."""

    def __init__(self, raw: bytes, spans: list[tuple[int, int]]):
        text = b"".join(raw[a:b] for a, b in spans)
        ends = np.cumsum([b - a for a, b in spans])
        codes = np.frombuffer(text, np.uint8)
        letter = codes >= ord("A")  # each word starts with its letter, G included
        at = np.flatnonzero(letter)
        word = np.cumsum(letter) - 1  # the word of each byte
        digit = np.flatnonzero((codes >= ord("0")) & (codes <= ord("9")))
        owner = word[digit]
        count = np.bincount(owner, minlength=len(at))  # digits per word
        rank = np.cumsum(count)[owner] - 1 - np.arange(len(digit))  # digits after it in its word
        run = np.searchsorted(ends, at, "right")  # the run of each word
        self.readable = np.ones(len(spans), bool)
        self.readable[run[count > _DIGITS]] = False
        scaled = (codes[digit] - ord("0")) * _POW10[np.minimum(rank, _DIGITS)]
        whole = np.bincount(owner, weights=scaled, minlength=len(at))
        point = np.full(len(at), len(codes))
        dots = np.flatnonzero(codes == ord("."))
        point[word[dots]] = dots
        places = np.bincount(owner[digit > point[owner]], minlength=len(at))
        value = whole / _POW10[np.minimum(places, _DIGITS)]
        value[word[codes == ord("-")]] *= -1.0
        self.low: dict[str, list[float]] = {}
        self.high: dict[str, list[float]] = {}
        self.last: dict[str, list[float]] = {}
        letters = codes[at]
        for axis in ("F", *AXES):
            mine = letters == ord(axis)
            v, r = value[mine], run[mine]
            low, high, last = (np.full(len(spans), np.nan) for _ in range(3))
            if len(v):
                first = np.flatnonzero(np.diff(r, prepend=-1))  # each run's first word
                low[r[first]] = np.minimum.reduceat(v, first)
                high[r[first]] = np.maximum.reduceat(v, first)
                last[r[first]] = v[np.append(first[1:], len(v)) - 1]
            self.low[axis], self.high[axis], self.last[axis] = (
                low.tolist(),
                high.tolist(),
                last.tolist(),
            )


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
        Runs of plain absolute G0/G1 moves (what a layer mostly is) are read all at once
        with numpy (``_Runs``) and checked a run at a time; anything else, and any run where
        something is out of bounds, goes line by line through ``check``, so the result and
        the message are the same.
        """
        lines = list(lines)
        text = "\n".join(lines) + "\n" if lines else ""
        if text.count("\n") != len(lines):  # a line holds a newline: no runs to find
            self._check_lines(lines, 0, where)
            return text
        raw = text.encode("utf-8")
        spans = [m.span() for m in _RUN.finditer(raw)]
        runs = _Runs(raw, spans) if spans else None
        done, pos = 0, 0  # lines checked, and where they end in the text
        for r, (a, b) in enumerate(spans):
            start = done + raw.count(b"\n", pos, a)
            self._check_lines(lines[done:start], done, where)
            done, pos = start + raw.count(b"\n", a, b), b
            if not (self.absolute and self._plain_moves(runs, r)):
                self._check_lines(lines[start:done], start, where)
        self._check_lines(lines[done:], done, where)
        return text

    def _check_lines(self, lines: list[str], first: int, where: str) -> None:
        """``check`` each of ``lines``, numbered from ``first`` (0-based) in the messages."""
        for k, line in enumerate(lines, first + 1):
            self.check(line, f"{where} line {k}" if where else "")

    def _plain_moves(self, runs: _Runs, r: int) -> bool:
        """Check run ``r`` of absolute moves; False to have it checked line by line."""
        if not runs.readable[r]:
            return False
        lo, hi = runs.low["F"][r], runs.high["F"][r]
        if lo == lo and (lo <= 0 or (self.max_feed is not None and hi > self.max_feed + TOLERANCE)):
            return False  # (lo == lo: the run has an F word, not NaN)
        last: dict[str, float] = {}
        for i, axis in enumerate(AXES):
            lo, hi, end = runs.low[axis][r], runs.high[axis][r], runs.last[axis][r]
            if lo != lo:
                continue
            off = self.offset[axis]  # min(v + off) is min(v) + off: rounding is monotonic
            if lo + off < self.volume[0, i] - TOLERANCE or hi + off > self.volume[1, i] + TOLERANCE:
                return False
            last[axis] = end + off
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
