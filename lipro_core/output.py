"""What ``lipro`` prints: aligned tables and the run summary with units."""

from __future__ import annotations

import sys
from collections.abc import Mapping, Sequence
from typing import Any


def table(rows: Sequence[Sequence[Any]], headers: Sequence[str], out: Any = None) -> None:
    """Print rows as aligned columns (the last column is not padded)."""
    out = out or sys.stdout
    cells = [list(map(str, headers))] + [[("" if c is None else str(c)) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(headers))]
    for r in cells:
        line = "  ".join(c.ljust(w) for c, w in zip(r[:-1], widths[:-1], strict=True))
        print((line + "  " + r[-1]).rstrip() if len(r) > 1 else r[0], file=out)


def _fmt_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        one = v.replace("\n", "\\n")
        return one if len(one) <= 40 else one[:37] + "..."
    return str(v)


def _fmt_seconds(s: float) -> str:
    m, sec = divmod(int(round(s)), 60)
    h, m = divmod(m, 60)
    return f"{h} h {m:02d} min {sec:02d} s" if h else f"{m} min {sec:02d} s"


def print_summary(summary: Mapping[str, Any], out: Any = None) -> None:
    """``key: value`` lines; a key's unit suffix (``_s``, ``_mm3``, ...) becomes its unit."""
    out = out or sys.stdout
    for key, value in summary.items():
        label, text = key, value if isinstance(value, str) else _fmt_value(value)
        if key.endswith("_s") and isinstance(value, (int, float)):
            label, text = key[:-2], _fmt_seconds(value)
        else:
            from lipro_core.technology import UNITS

            for suffix, unit in UNITS.items():
                if key.endswith(suffix) and isinstance(value, (int, float)):
                    label, text = key[: -len(suffix)], f"{value:g} {unit}"
                    break
        line = f"{label.replace('_', ' ')}: {text}"
        print("\n".join(part.rstrip() for part in line.split("\n")), file=out)
