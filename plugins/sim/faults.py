"""What goes wrong on the virtual printer's line, and when: ``Faults`` (also ``sim:?`` keys).

A fault is given as a period ``N`` (hits every line number that is a multiple of N) or a list
``120,450`` of line numbers; each fires once per line number.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any
from urllib.parse import parse_qsl

from lipro_core.plugin import SettingsError
from lipro_core.settings import parse_bool

Spec = int | tuple[int, ...]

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
                elif name in SPEC_FIELDS and "," in text:
                    values[name] = tuple(int(x) for x in text.split(",") if x.strip())
                else:
                    values[name] = int(text)
            except ValueError:
                kind = type(default).__name__
                raise SettingsError(
                    f"sim printer fault {key}={text!r}: expected {kind} (or a list of line numbers)"
                ) from None
        return cls(**values)


SPEC_FIELDS = (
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


def hits(spec: Spec, n: int) -> bool:
    if isinstance(spec, tuple):
        return n in spec
    return spec > 0 and n > 0 and n % spec == 0
