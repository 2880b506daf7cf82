"""A virtual Marlin printer: strict serial protocol, a machine state, a log, injected faults.

``VirtualMarlin`` is the firmware: feed it bytes with ``receive``, collect its answers with
``pop_ready``. It checks line numbers and checksums as Marlin does, answers ``ok`` /
``Resend:`` / ``busy:`` / temperature reports, simulates heating and motion time (simulated,
so nothing sleeps unless a fault asks for real delays), and logs every command it executes,
once, in order (``printer.job_log()``), for tests to compare with the job. What goes wrong
is ``lipro_sim.faults.Faults``; how a host reaches it (in process, or on a pseudo-terminal)
is ``lipro_sim.ports``.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from functools import reduce
from operator import xor
from typing import Any

from lipro_sim.faults import SPEC_FIELDS, Faults, hits

from lipro_core.printer.gcode import GcodeError, parse

AMBIENT = 20.0
#: Simulated seconds between keep-alive reports while M109/M190 wait.
REPORT_INTERVAL = 2.0


@dataclass
class MachineState:
    """What the virtual machine is doing: positions are logical (as M114 reports them)."""

    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    e: float = 0.0
    feed: float = 1500.0  # mm/min
    absolute: bool = True
    relative_e: bool = False
    offset: dict[str, float] = field(default_factory=lambda: {"x": 0.0, "y": 0.0, "z": 0.0})
    homed: bool = False
    nozzle: float = AMBIENT
    nozzle_target: float = 0.0
    bed: float = AMBIENT
    bed_target: float = 0.0
    fan: int = 0
    motors: bool = True
    extruded: float = 0.0  # mm of filament pushed (positive E moves)
    clock: float = 0.0  # simulated seconds
    halted: bool = False
    low: list[float] = field(default_factory=lambda: [math.inf] * 3)  # machine-coordinate
    high: list[float] = field(default_factory=lambda: [-math.inf] * 3)  # extents of moves

    def report(self) -> str:
        return (
            f"T:{self.nozzle:.1f} /{self.nozzle_target:.1f} B:{self.bed:.1f} "
            f"/{self.bed_target:.1f} @:0 B@:0"
        )


class VirtualMarlin:
    """The printer itself: feed it bytes with ``receive``, collect output with ``pop_ready``."""

    def __init__(self, faults: Faults | None = None):
        self.faults = faults or Faults()
        self.state = MachineState()
        self.log: list[tuple[int | None, str]] = []
        self.received = 0  # numbered lines received (good or bad)
        self.last_n = 0
        self.disconnected = False
        self.wire_in: deque[str] = deque(maxlen=2000)  # last lines received, as sent
        self.wire_out: deque[str] = deque(maxlen=2000)  # last lines answered
        self._fired: set[tuple[str, int]] = set()
        self._active = {name for name in SPEC_FIELDS if getattr(self.faults, name)}
        self._rx = b""
        self._out: deque[tuple[float, bytes]] = deque()
        self._out_time = 0.0
        self._lock = threading.Condition()
        if self.faults.banner:
            for line in (
                "start",
                "echo:Marlin 2.1.2 (LIPRO virtual printer)",
                "echo:Free Memory: 4096  PlannerBufferBytes: 1232",
            ):
                self._emit(line)

    # -- I/O ------------------------------------------------------------------------------

    def receive(self, data: bytes) -> None:
        """Bytes from the host; complete lines are processed at once."""
        with self._lock:
            if self.disconnected:
                return
            self._rx += data
            if b"\n" not in self._rx and b"\r" not in self._rx:
                return
            *lines, self._rx = self._rx.replace(b"\r", b"\n").split(b"\n")
            for raw in lines:
                if self.disconnected:
                    break
                self._line(raw.decode("ascii", "replace").strip())
            self._lock.notify_all()

    def pop_ready(self, now: float | None = None) -> list[bytes]:
        """Output lines whose (real) time has come."""
        now = time.monotonic() if now is None else now
        with self._lock:
            ready = []
            while self._out and self._out[0][0] <= now:
                ready.append(self._out.popleft()[1])
            return ready

    def next_ready(self) -> float | None:
        with self._lock:
            return self._out[0][0] if self._out else None

    def pending_bytes(self, now: float | None = None) -> int:
        now = time.monotonic() if now is None else now
        with self._lock:
            return sum(len(b) for t, b in self._out if t <= now)

    def job_log(self) -> list[str]:
        """The commands executed from numbered lines, except M110: the job as it ran."""
        return [cmd for n, cmd in self.log if n is not None and not cmd.startswith("M110")]

    def _emit(self, text: str, delay: float = 0.0) -> None:
        self._out_time = max(self._out_time, time.monotonic()) + delay
        self._out.append((self._out_time, (text + "\n").encode()))
        self.wire_out.append(text)

    # -- protocol -------------------------------------------------------------------------

    def _line(self, line: str) -> None:
        if not line or self.state.halted:
            return
        self.wire_in.append(line)
        star = line.rfind("*")
        if line[0] in "Nn":
            self._numbered(line, star)
        elif star >= 0:
            self._reject("No Line Number with checksum")
        else:
            self._execute(None, line)

    def _numbered(self, line: str, star: int) -> None:
        self.received += 1
        f = self.faults
        if f.disconnect_after and self.received > f.disconnect_after:
            self.disconnected = True
            return
        head, _, _ = line.partition(" ")
        try:
            n = int(head[1:].split("*")[0])
        except ValueError:
            self._reject("Line Number is not Last Line Number+1")
            return
        body = line[:star] if star >= 0 else line
        command = body[len(head) :].strip()
        is_m110 = command.upper().startswith("M110")
        if n != self.last_n + 1 and not is_m110:
            self._reject("Line Number is not Last Line Number+1")
            return
        if star < 0:
            self._reject("No Checksum with line number")
            return
        try:
            sent_sum = int(line[star + 1 :])
        except ValueError:
            sent_sum = -1
        if sent_sum != reduce(xor, body.encode("ascii", "replace"), 0):
            self._reject("checksum mismatch")
            return
        if not is_m110 and self._fault_rejects(n):
            return
        if self._once("fatal", n):
            self._halt({}, n, f"Error:{self.faults.fatal_message}")
            return
        self.last_n = n
        self._execute(n, command)

    def _once(self, name: str, n: int) -> bool:
        if name not in self._active:
            return False
        spec = getattr(self.faults, name)
        if hits(spec, n) and (name, n) not in self._fired:
            self._fired.add((name, n))
            return True
        return False

    def _fault_rejects(self, n: int) -> bool:
        expected = self.last_n + 1
        if self._once("checksum_error", n):
            self._reject("checksum mismatch")
        elif self._once("resend_every", n):
            self._emit(f"Resend: {expected}")
            self._emit("ok")
        elif self._once("resend_no_ok", n):
            self._emit(f"Error:checksum mismatch, Last Line: {self.last_n}")
            self._emit(f"Resend: {expected}")
        elif self._once("double_resend", n):
            for _ in range(2):
                self._emit(f"Resend: {expected}")
                self._emit("ok")
        elif self._once("no_line_number", n):
            self._emit(f"Error:No Line Number with checksum, Last Line: {self.last_n}")
            self._emit("ok")
        else:
            return False
        return True

    def _reject(self, why: str) -> None:
        self._emit(f"Error:{why}, Last Line: {self.last_n}")
        self._emit(f"Resend: {self.last_n + 1}")
        if self.faults.ok_after_resend:
            self._emit("ok")

    def _ack(self, n: int | None, extra: str = "") -> None:
        f = self.faults
        if n is not None:
            if self._once("garbage", n):
                self._emit("\x8f\x13~~ #\xff".encode("latin-1").decode("ascii", "replace"))
            if self._once("lost_ok", n):
                return
            if self._once("busy", n):
                for _ in range(f.busy_count):
                    self._emit("echo:busy: processing", f.busy_interval)
            if self._once("slow_ack", n):
                self._emit("ok" + extra, f.slow_ack_delay)
                return
        self._emit("ok" + extra)

    # -- the machine ----------------------------------------------------------------------

    def _execute(self, n: int | None, command: str) -> None:
        try:
            code, p = parse(command)
        except GcodeError:
            self.log.append((n, command))
            self._emit(f'echo:Unknown command: "{command}"')
            self._ack(n)
            return
        if not code:
            self._ack(n)
            return
        self.log.append((n, command))
        handler = _HANDLERS.get(code)
        if handler is None:
            self._emit(f'echo:Unknown command: "{command}"')
            self._ack(n)
            return
        extra = handler(self, p, n)
        if self.state.halted or extra is _SILENT:
            return
        self._ack(n, extra or "")

    def _advance(self, dt: float) -> None:
        s = self.state
        s.clock += dt
        step = self.faults.heat_rate * dt
        s.nozzle = _approach(s.nozzle, s.nozzle_target or AMBIENT, step)
        s.bed = _approach(s.bed, s.bed_target or AMBIENT, step / 5)

    def _move(self, p: dict[str, float], n: int | None) -> None:
        s = self.state
        if "F" in p and p["F"] > 0:
            s.feed = p["F"]
        old = (s.x, s.y, s.z)
        for axis in ("x", "y", "z"):
            v = p.get(axis.upper())
            if v is not None and not math.isnan(v):
                setattr(s, axis, v if s.absolute else getattr(s, axis) + v)
        v = p.get("E")
        if v is not None and not math.isnan(v):
            delta = v if (s.relative_e or not s.absolute) else v - s.e
            s.e += delta
            if delta > 0:
                s.extruded += delta
        dist = math.dist(old, (s.x, s.y, s.z))
        self._advance(dist / (s.feed / 60.0))
        for i, axis in enumerate(("x", "y", "z")):
            m = getattr(s, axis) + s.offset[axis]
            if m < s.low[i]:
                s.low[i] = m
            if m > s.high[i]:
                s.high[i] = m

    def _set_position(self, p: dict[str, float], n: int | None) -> None:
        s = self.state
        for axis in ("x", "y", "z"):
            v = p.get(axis.upper())
            if v is not None and not math.isnan(v):
                s.offset[axis] += getattr(s, axis) - v
                setattr(s, axis, v)
        if "E" in p and not math.isnan(p["E"]):
            s.e = p["E"]

    def _home(self, p: dict[str, float], n: int | None) -> None:
        s = self.state
        axes = [a for a in ("x", "y", "z") if a.upper() in p] or ["x", "y", "z"]
        for axis in axes:
            setattr(s, axis, 0.0)
            s.offset[axis] = 0.0
        s.homed = True
        self._advance(10.0)

    def _heat(self, p: dict[str, float], n: int | None, which: str, wait: bool) -> None:
        s = self.state
        target = p.get("S", p.get("R"))
        if target is not None and not math.isnan(target):
            setattr(s, which + "_target", target)
        if not wait:
            return
        goal = getattr(s, which + "_target") or AMBIENT
        waited = 0.0
        while abs(getattr(s, which) - goal) > 1.0 and waited < 3600:
            self._advance(1.0)
            waited += 1.0
            if waited % REPORT_INTERVAL == 0:
                self._emit(" " + s.report() + " W:?")
                self._emit("echo:busy: processing")

    def _halt(self, p: dict[str, float], n: int | None, why: str = ""):
        """M112 or a fatal fault: heaters, fan and motors off, one error line, then silence."""
        s = self.state
        s.halted = True
        s.nozzle_target = s.bed_target = 0.0
        s.fan = 0
        s.motors = False
        if why:
            self._emit(why)
        self._emit("Error:Printer halted. kill() called!")
        return _SILENT

    def _set_line(self, p: dict[str, float], n: int | None) -> None:
        v = p.get("N")
        if v is not None and not math.isnan(v):
            self.last_n = int(v)

    def _fan(self, p: dict[str, float], n: int | None) -> None:
        v = p.get("S", 255.0)
        self.state.fan = int(max(0.0, min(255.0, 255.0 if math.isnan(v) else v)))

    def _dwell(self, p: dict[str, float], n: int | None) -> None:
        ms = p.get("P", 0.0) if "P" in p else p.get("S", 0.0) * 1000.0
        self._advance(max(0.0, ms if not math.isnan(ms) else 0.0) / 1000.0)

    def _position(self, p: dict[str, float], n: int | None) -> None:
        s = self.state
        self._emit(f"X:{s.x:.2f} Y:{s.y:.2f} Z:{s.z:.2f} E:{s.e:.2f} Count X:0 Y:0 Z:0")


_SILENT = object()


def _approach(value: float, goal: float, step: float) -> float:
    if value < goal:
        return min(goal, value + step)
    return max(goal, value - step)


def _setter(attr: str, value: Any):
    def handler(printer: VirtualMarlin, p: dict[str, float], n: int | None) -> None:
        setattr(printer.state, attr, value)

    return handler


_HANDLERS: dict[str, Any] = {
    "G0": VirtualMarlin._move,
    "G1": VirtualMarlin._move,
    "G2": VirtualMarlin._move,
    "G3": VirtualMarlin._move,
    "G4": VirtualMarlin._dwell,
    "G28": VirtualMarlin._home,
    "G29": lambda printer, p, n: printer._advance(30.0),
    "G92": VirtualMarlin._set_position,
    "G90": _setter("absolute", True),
    "G91": _setter("absolute", False),
    "G21": lambda printer, p, n: None,
    "M82": _setter("relative_e", False),
    "M83": _setter("relative_e", True),
    "M104": lambda printer, p, n: printer._heat(p, n, "nozzle", False),
    "M109": lambda printer, p, n: printer._heat(p, n, "nozzle", True),
    "M140": lambda printer, p, n: printer._heat(p, n, "bed", False),
    "M190": lambda printer, p, n: printer._heat(p, n, "bed", True),
    "M105": lambda printer, p, n: " " + printer.state.report(),
    "M106": VirtualMarlin._fan,
    "M107": lambda printer, p, n: printer._fan({"S": 0.0}, n),
    "M84": _setter("motors", False),
    "M18": _setter("motors", False),
    "M17": _setter("motors", True),
    "M110": VirtualMarlin._set_line,
    "M112": VirtualMarlin._halt,
    "M114": VirtualMarlin._position,
    "M115": lambda printer, p, n: printer._emit(
        "FIRMWARE_NAME:Marlin 2.1.2 (LIPRO virtual printer) PROTOCOL_VERSION:1.0 "
        "MACHINE_TYPE:lipro-sim EXTRUDER_COUNT:1"
    ),
    "M400": lambda printer, p, n: None,
    "M117": lambda printer, p, n: None,
    "M118": lambda printer, p, n: None,
    "M220": lambda printer, p, n: None,
    "M221": lambda printer, p, n: None,
    "M201": lambda printer, p, n: None,
    "M203": lambda printer, p, n: None,
    "M204": lambda printer, p, n: None,
    "M205": lambda printer, p, n: None,
    "M900": lambda printer, p, n: None,
    "T0": lambda printer, p, n: None,
}
