"""How a host reaches the virtual printer: in process (``--port sim``) or on a pseudo-terminal.

``open_sim_port("sim:?checksum_error=120&lost_ok=500", settings)`` gives an in-process
serial-like object (``write``, ``readline``, ``in_waiting``, ``timeout``, ``close``);
``lipro sim-printer`` serves the same printer on a pseudo-terminal that pyserial and other
hosts open by path (``PtyServer``).
"""

from __future__ import annotations

import contextlib
import os
import threading
import time
from typing import Any
from urllib.parse import urlsplit

from lipro_sim.faults import Faults
from lipro_sim.marlin import VirtualMarlin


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
    # keeps that: restore Ctrl-C / `kill -INT PID` (before the path is printed), also when
    # the command runs outside `lipro`'s own termination_stops block.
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
