"""Start/end templates: a setting's text with ``{placeholders}`` filled, as machine lines."""

from __future__ import annotations

import difflib
import string
from collections.abc import Mapping

from lipro_core.errors import SettingsError


def render(name: str, text: str, values: Mapping[str, object]) -> list[str]:
    """The template ``text`` (setting ``name``) filled from ``values``, as stripped lines.

    An unknown placeholder is refused with the closest valid name and the list of them;
    ``{{`` and ``}}`` are literal braces. Blank lines are dropped.
    """
    try:
        fields = [f for _, f, _, _ in string.Formatter().parse(text) if f is not None]
    except ValueError as exc:
        msg = f"setting {name!r}: bad template ({exc}); write {{{{ and }}}} for literal braces"
        raise SettingsError(msg) from None
    for field in fields:
        key = field.split(".")[0].split("[")[0]
        if key not in values:
            close = difflib.get_close_matches(key, values, n=1)
            hint = f" (did you mean {{{close[0]}}}?)" if close else ""
            raise SettingsError(
                f"setting {name!r}: unknown placeholder {{{field}}}{hint}; valid: "
                + ", ".join(sorted(values))
            )
    try:
        out = text.format_map(values)
    except (ValueError, IndexError, KeyError) as exc:
        msg = f"setting {name!r}: bad template ({exc}); write {{{{ for a literal brace"
        raise SettingsError(msg) from None
    return [ln.strip() for ln in out.splitlines() if ln.strip()]
