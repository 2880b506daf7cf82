"""THE G-code line parser: comments, words, and Marlin's line framing (N ... *checksum).

``parse("G1 X10 Y-2.5 F1800 ; travel") -> ("G1", {"X": 10.0, "Y": -2.5, "F": 1800.0})``.
Codes are upper case without leading zeros (``G01`` -> ``G1``); a letter without a number
(``G28 X``) maps to ``nan``; commands that take free text (M117 ...) keep no parameters.
"""

from __future__ import annotations

import math
import re
from functools import reduce

from lipro_core.errors import MachineError

#: Commands whose argument is free text, not letter/number words.
TEXT_COMMANDS = frozenset({"M23", "M28", "M30", "M32", "M117", "M118", "M808", "M16", "M929"})

_COMMENT = re.compile(r"\([^)]*\)|;.*")
_CODE = re.compile(r"\s*([GMT])\s*(\d+(?:\.\d+)?)", re.IGNORECASE)
_WORD = re.compile(r"\s*([A-Za-z])\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)?")
_FRAME = re.compile(r"^\s*N\s*-?\d+\s*|\*\s*\d*\s*$", re.IGNORECASE)


class GcodeError(MachineError):
    """A G-code line that cannot be read."""


def strip_comment(line: str) -> str:
    """The command part of ``line``: ``;`` and ``( )`` comments removed, whitespace trimmed."""
    if ";" in line or "(" in line:
        line = _COMMENT.sub("", line)
    return line.strip()


def checksum(text: str) -> int:
    """Marlin's checksum: XOR of every byte of ``text`` (everything before the ``*``)."""
    return reduce(int.__xor__, text.encode("ascii", "replace"), 0)


def frame(number: int, command: str) -> str:
    """``N<number> <command>*<checksum>`` as sent on the wire (without the newline)."""
    body = f"N{number} {command}"
    return f"{body}*{checksum(body)}"


def unframe(line: str) -> str:
    """The command of a framed line: leading ``N<n>`` and trailing ``*<checksum>`` removed."""
    return _FRAME.sub("", line).strip()


def _number(text: str) -> str:
    whole, _, frac = text.partition(".")
    whole = whole.lstrip("0") or "0"
    frac = frac.rstrip("0")
    return f"{whole}.{frac}" if frac else whole


def _parse_simple(text: str) -> tuple[str, dict[str, float]] | None:
    """The common case, space-separated words such as ``G1 X1.5 E0.02``; None otherwise."""
    words = text.split()
    head = words[0]
    letter = head[:1].upper()
    if letter not in "GMT" or not head[1:].isdigit():
        return None
    code = letter + (head[1:].lstrip("0") or "0")
    if code in TEXT_COMMANDS:
        return code, {}
    params: dict[str, float] = {}
    for w in words[1:]:
        if len(w) < 2 or not w[0].isalpha() or "_" in w:
            return None
        try:
            value = float(w[1:])
        except ValueError:
            return None
        if not math.isfinite(value) and w[1:].lower().lstrip("+-") in ("inf", "infinity", "nan"):
            return None  # words like "Xinf" are not numbers in G-code
        params[w[0].upper()] = value
    return code, params


def parse(line: str) -> tuple[str, dict[str, float]]:
    """``(code, {letter: value})`` of one G-code line; ``("", {})`` for blank/comment lines.

    Raises GcodeError for text that is not G-code words (naming the line), and for a
    line break inside the line: the printer would run each piece as its own command.
    """
    body = line.rstrip("\r\n")
    if "\n" in body or "\r" in body:
        raise GcodeError(
            f"G-code line {line.strip()!r} has a line break inside it; send one command a line"
        )
    text = unframe(strip_comment(line))
    if not text:
        return "", {}
    fast = _parse_simple(text)
    if fast is not None:
        return fast
    m = _CODE.match(text)
    if m is None:
        raise GcodeError(f"G-code line {line.strip()!r} does not start with a G, M or T code")
    code = m.group(1).upper() + _number(m.group(2))
    rest = text[m.end() :]
    if code in TEXT_COMMANDS:
        return code, {}
    params: dict[str, float] = {}
    pos = 0
    end = len(rest)
    while pos < end:
        w = _WORD.match(rest, pos)
        if w is None or w.end() == pos:
            if rest[pos:].strip():
                raise GcodeError(
                    f"G-code line {line.strip()!r}: cannot read {rest[pos:].strip()!r}"
                )
            break
        letter, value = w.group(1).upper(), w.group(2)
        params[letter] = float(value) if value is not None else math.nan
        pos = w.end()
    return code, params
