"""Opening a printer connection: a plugin's ``lipro_open_port`` first, else pyserial."""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Mapping
from typing import Any

from lipro_core.errors import MachineError


def open_port(url: str, settings: Mapping[str, Any] | None = None) -> Any:
    """A serial-like object for ``url`` (/dev/ttyUSB0, socket://host:port, sim, ...).

    The baud rate is the setting ``baudrate`` (default 115200). A port that cannot be
    opened raises MachineError naming it and what to check.
    """
    settings = settings if settings is not None else {}
    from lipro_core.plugins import manager

    port = manager().hook.lipro_open_port(url=url, settings=settings)
    if port is not None:
        return port
    import serial

    from lipro_core.machine import limit

    baud = limit(settings, "baudrate")
    try:
        return serial.serial_for_url(url, baudrate=int(baud), timeout=0.1, write_timeout=5)
    except (serial.SerialException, OSError, ValueError) as e:
        raise MachineError(_explain(url, e)) from None


def _explain(url: str, error: Exception) -> str:
    text = str(error)
    if "://" not in url and not os.path.exists(url):
        return (
            f"cannot open the printer port {url!r}: it does not exist; plug the printer in "
            "and list the ports with `python -m serial.tools.list_ports`"
        )
    if "ermission" in text:
        return (
            f"cannot open the printer port {url!r}: permission denied; add yourself to the "
            "dialout group (`sudo usermod -aG dialout $USER`, then log in again)"
        )
    return f"cannot open the printer port {url!r}: {text}"


def emergency_stop(url: str, settings: Mapping[str, Any] | None = None) -> None:
    """Send M112 (emergency stop: Marlin halts, heaters and motors off) and close the port."""
    port = open_port(url, settings)
    try:
        for _ in range(2):  # a fresh line first, in case a job left half a line behind
            port.write(b"\nM112\n")
            time.sleep(0.05)
        flush = getattr(port, "flush", None)
        if flush is not None:
            flush()
    except OSError as e:
        raise MachineError(f"could not send M112 to {url!r}: {e}") from None
    finally:
        with contextlib.suppress(OSError):
            port.close()
