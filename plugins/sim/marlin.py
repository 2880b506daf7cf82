"""A virtual Marlin printer: strict serial protocol, a machine state, a log, injected faults.

``open_sim_port("sim:?checksum_error=120&lost_ok=500", settings)`` gives an in-process
serial-like object (``write``, ``readline``, ``in_waiting``, ``timeout``, ``close``);
``lipro sim-printer`` serves the same printer on a pseudo-terminal that pyserial and other
hosts open by path. The printer checks line numbers and checksums as Marlin does, answers
``ok`` / ``Resend:`` / ``busy:`` / temperature reports, simulates heating and motion time
(simulated, so nothing sleeps unless a fault asks for real delays), and logs every command
it executes, once, in order (``printer.job_log()``), for tests to compare with the job.

Faults (fields of ``Faults``, also URL query keys) are given as a period ``N`` (hits every
line number that is a multiple of N) or a list ``120,450`` of line numbers; each fires once
per line number.
"""

from __future__ import annotations

import contextlib
import math
import os
import threading
import time
from collections import deque
from dataclasses import dataclass, field, fields
from functools import reduce
from operator import xor
from typing import Any
from urllib.parse import parse_qsl, urlsplit

from lipro_core.plugin import SettingsError
from lipro_core.printer.gcode import GcodeError, parse
from lipro_core.settings import parse_bool

Spec = int | tuple[int, ...]

AMBIENT = 20.0
#: Simulated seconds between keep-alive reports while M109/M190 wait.
REPORT_INTERVAL = 2.0


#: ``sim:?...`` keys that are options of the virtual machine rather than faults
#: (``realtime=1``: the virtual projector really waits out each exposure).
PORT_OPTIONS = ("realtime",)


@dataclass
class Faults:
    """What goes wrong, and when (line numbers as a period or an explicit tuple)."""

    checksum_error: Spec = 0  # the line arrives corrupted: Error + Resend + ok
    resend_every: Spec = 0  # the printer asks again for a line it dropped: Resend + ok
    resend_no_ok: Spec = 0  # Error + Resend with no ok after it (other firmware)
    double_resend: Spec = 0  # Resend + ok sent twice for one line
    lost_ok: Spec = 0  # executed, but the ok never arrives
    no_line_number: Spec = 0  # "Error:No Line Number with checksum" + ok, no Resend
    busy: Spec = 0  # executing takes a while: busy_count "busy:" lines before the ok
    slow_ack: Spec = 0  # the ok comes after slow_ack_delay real seconds
    garbage: Spec = 0  # a line of noise before the ok
    fatal: Spec = 0  # the printer halts on this line with "Error:<fatal_message>"
    disconnect_after: int = 0  # the connection drops after this many numbered lines
    busy_count: int = 3
    busy_interval: float = 0.0  # real seconds between busy lines
    slow_ack_delay: float = 0.02
    short_writes: int = 0  # accept at most this many bytes per write() call (0 = all)
    ok_after_resend: bool = True  # False: firmware never sends ok after Resend
    heat_rate: float = 5.0  # °C per simulated second
    banner: bool = True
    fatal_message: str = "Thermal Runaway, system stopped! Heater_ID: 0"

    @classmethod
    def from_query(cls, query: str) -> Faults:
        """Faults from ``checksum_error=120&lost_ok=500,900&busy_interval=0.1``."""
        kinds = {f.name: f for f in fields(cls)}
        aliases = {"resend": "resend_every", "disconnect": "disconnect_after"}
        values: dict[str, Any] = {}
        for key, text in parse_qsl(query, keep_blank_values=True):
            if key in PORT_OPTIONS:
                continue  # read by the virtual projector, not a printer fault
            name = aliases.get(key, key)
            if name not in kinds:
                raise SettingsError(f"unknown sim printer fault {key!r}; valid: {', '.join(kinds)}")
            default = kinds[name].default
            try:
                if isinstance(default, str):
                    values[name] = text
                elif isinstance(default, bool):
                    values[name] = parse_bool(text)
                elif isinstance(default, float):
                    values[name] = float(text)
                elif name in _SPEC_FIELDS and "," in text:
                    values[name] = tuple(int(x) for x in text.split(",") if x.strip())
                else:
                    values[name] = int(text)
            except ValueError:
                kind = type(default).__name__
                raise SettingsError(
                    f"sim printer fault {key}={text!r}: expected {kind} (or a list of line numbers)"
                ) from None
        return cls(**values)


_SPEC_FIELDS = (
    "checksum_error",
    "resend_every",
    "resend_no_ok",
    "double_resend",
    "lost_ok",
    "no_line_number",
    "busy",
    "slow_ack",
    "garbage",
    "fatal",
)


def _hits(spec: Spec, n: int) -> bool:
    if isinstance(spec, tuple):
        return n in spec
    return spec > 0 and n > 0 and n % spec == 0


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
        self._active = {name for name in _SPEC_FIELDS if getattr(self.faults, name)}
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
        if _hits(spec, n) and (name, n) not in self._fired:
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


class VirtualPort:
    """In-process serial-like connection to a VirtualMarlin (what ``--port sim`` opens)."""

    simulated = True  # the printer sink leaves the wall-clock time out of the summary

    def __init__(self, printer: VirtualMarlin, timeout: float | None = 1.0):
        self.printer = printer
        self.timeout = timeout
        self.is_open = True
        self.written = 0

    def _check(self) -> None:
        if self.printer.disconnected:
            import serial

            raise serial.SerialException("device disconnected (virtual printer cable pulled)")
        if not self.is_open:
            import serial

            raise serial.PortNotOpenError()

    def write(self, data: bytes) -> int:
        self._check()
        data = bytes(data)
        limit = self.printer.faults.short_writes
        if limit and len(data) > limit:
            data = data[:limit]
        self.printer.receive(data)
        self.written += len(data)
        return len(data)

    def readline(self) -> bytes:
        printer = self.printer
        deadline = None if self.timeout is None else time.monotonic() + self.timeout
        with printer._lock:
            while True:
                self._check()
                now = time.monotonic()
                ready = printer._out[0][0] if printer._out else None
                if ready is not None and ready <= now:
                    return printer._out.popleft()[1]
                wake = ready if ready is not None else deadline
                if deadline is not None and (wake is None or wake > deadline):
                    wake = deadline
                if deadline is not None and now >= deadline:
                    return b""
                printer._lock.wait(None if wake is None else max(0.0, wake - now))

    @property
    def in_waiting(self) -> int:
        return self.printer.pending_bytes()

    def flush(self) -> None:
        pass

    def reset_input_buffer(self) -> None:
        with self.printer._lock:
            self.printer._out.clear()

    def close(self) -> None:
        self.is_open = False


_last: list[VirtualMarlin] = []


def last_printer() -> VirtualMarlin | None:
    """The virtual printer most recently opened with ``open_sim_port`` (for tests)."""
    return _last[-1] if _last else None


def open_sim_port(url: str, settings: Any = None) -> VirtualPort:
    """A VirtualPort for ``sim`` or ``sim:?fault=N&...``."""
    query = urlsplit(url).query if "?" in url else ""
    printer = VirtualMarlin(Faults.from_query(query))
    _last[:] = [printer]
    return VirtualPort(printer)


class PtyServer:
    """Serve a VirtualMarlin on a pseudo-terminal; ``path`` is what a host opens."""

    def __init__(self, printer: VirtualMarlin):
        import tty

        self.printer = printer
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        self.path = os.ttyname(self._slave)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> PtyServer:
        self._thread = threading.Thread(
            target=self.serve_forever, daemon=True, name="lipro-sim-printer"
        )
        self._thread.start()
        return self

    def serve_forever(self) -> None:
        import select

        printer = self.printer
        while not self._stop.is_set():
            nxt = printer.next_ready()
            wait = 0.05 if nxt is None else min(0.05, max(0.0, nxt - time.monotonic()))
            readable, _, _ = select.select([self._master], [], [], wait)
            if readable:
                try:
                    data = os.read(self._master, 65536)
                except OSError:
                    data = b""
                if data:
                    printer.receive(data)
            if printer.disconnected:
                self._close_master()
                return
            for chunk in printer.pop_ready():
                with contextlib.suppress(OSError):
                    os.write(self._master, chunk)

    def _close_master(self) -> None:
        if self._master >= 0:
            os.close(self._master)
            self._master = -1

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2)
        self._close_master()
        if self._slave >= 0:
            os.close(self._slave)
            self._slave = -1


def _stop_on_sigterm(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt


def run_command(args: Any) -> int:
    """``lipro sim-printer``: serve a virtual printer until Ctrl-C or SIGTERM."""
    import signal

    printer = VirtualMarlin(Faults.from_query(args.faults.lstrip("?")))
    server = PtyServer(printer).start()
    signal.signal(signal.SIGTERM, _stop_on_sigterm)  # `kill PID` stops it cleanly too
    # A shell starts a background job (`lipro sim-printer &`) with SIGINT ignored, and Python
    # keeps that: restore Ctrl-C / `kill -INT PID` (before the path is printed).
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        print(server.path, flush=True)
        while True:
            time.sleep(0.5)
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()
        if args.log:
            with open(args.log, "w", encoding="utf-8") as fh:
                fh.writelines(cmd + "\n" for _, cmd in printer.log)
    return 0
