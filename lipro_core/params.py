"""Model parameters (the "mask"): ``param()`` in a P3D script, ``-D name=value`` overrides.

While a script runs (``lipro_core.script``), ``param(name, default, ...)`` declares a
parameter and returns its value: the override given for it, checked against its type,
range and choices, else the default.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from lipro_core.errors import ModelError
from lipro_core.settings import parse_assignment, parse_bool


class ParamError(ModelError):
    """A ``-D name=value`` override that the model's parameters do not accept."""


@dataclass(frozen=True)
class Param:
    """A declared model parameter: type "int", "float", "bool" or "str"; ``value`` is used."""

    name: str
    type: str
    default: Any
    value: Any
    minimum: float | int | None = None
    maximum: float | int | None = None
    choices: tuple | None = None
    help: str = ""

    def range_text(self) -> str:
        """What values are valid, e.g. ``an int from 3 to 24``."""
        if self.choices is not None:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        if self.type == "bool":
            return "true or false"
        kind = {"int": "an int", "float": "a number", "str": "a string"}[self.type]
        lo, hi = self.minimum, self.maximum
        if lo is not None and hi is not None:
            return f"{kind} from {lo:g} to {hi:g}"
        if lo is not None:
            return f"{kind} >= {lo:g}"
        if hi is not None:
            return f"{kind} <= {hi:g}"
        return kind

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (for ``lipro params --json``)."""
        return {
            "name": self.name,
            "type": self.type,
            "default": self.default,
            "value": self.value,
            "minimum": self.minimum,
            "maximum": self.maximum,
            "choices": list(self.choices) if self.choices is not None else None,
            "help": self.help,
        }


class _ParamContext:
    """The overrides for, and the parameters declared by, the script being run."""

    def __init__(self, overrides: Mapping[str, Any]):
        self.overrides = dict(overrides)
        self.declared: dict[str, Param] = {}


_context: _ParamContext | None = None


def collecting(overrides: Mapping[str, Any]) -> _ParamContext:
    """Start collecting the declarations of a script about to run, with its overrides."""
    global _context
    _context = _ParamContext(overrides)
    return _context


def _declare(name, default, minimum, maximum, choices, help_text) -> Param:
    """Check a param() declaration; raise ModelError (the script's mistake)."""
    if not isinstance(name, str) or not name.isidentifier():
        raise ModelError(f"param({name!r}): the name must be an identifier such as 'height'")
    if isinstance(default, (bool, np.bool_)):
        kind, default = "bool", bool(default)
    elif isinstance(default, (int, np.integer)):
        kind, default = "int", int(default)
    elif isinstance(default, (float, np.floating)) and math.isfinite(default):
        kind, default = "float", float(default)
    elif isinstance(default, str):
        kind = "str"
    else:
        raise ModelError(
            f"param({name!r}): the default {default!r} must be an int, a finite float, "
            f"a bool or a str"
        )
    for label, bound in (("min", minimum), ("max", maximum)):
        if bound is not None and (
            kind not in ("int", "float")
            or not isinstance(bound, (int, float, np.integer, np.floating))
            or isinstance(bound, bool)
        ):
            raise ModelError(
                f"param({name!r}): {label}={bound!r} needs a numeric default and bound"
            )
    if minimum is not None and maximum is not None and minimum > maximum:
        raise ModelError(f"param({name!r}): min={minimum!r} is larger than max={maximum!r}")
    if choices is not None:
        choices = tuple(choices)
        if not choices or not all(_type_ok(kind, c) for c in choices):
            raise ModelError(f"param({name!r}): choices must be a non-empty list of {kind} values")
    p = Param(
        name, kind, default, default, _bound(minimum), _bound(maximum), choices, str(help_text)
    )
    if not _in_range(p, default):
        raise ModelError(f"param({name!r}): the default {default!r} is not {p.range_text()}")
    return p


def _bound(b: Any) -> float | int | None:
    """A min/max as a plain int when it is whole (so ``lipro params --json`` shows 3, not 3.0)."""
    if b is None:
        return None
    b = float(b)
    return int(b) if b.is_integer() else b


def _type_ok(kind: str, value: Any) -> bool:
    if kind == "bool":
        return isinstance(value, bool)
    if kind == "str":
        return isinstance(value, str)
    if isinstance(value, bool):
        return False
    return isinstance(value, int) if kind == "int" else isinstance(value, (int, float))


def _in_range(p: Param, value: Any) -> bool:
    if p.choices is not None:
        return value in p.choices
    return not (
        (p.minimum is not None and value < p.minimum)
        or (p.maximum is not None and value > p.maximum)
    )


def _coerce(p: Param, raw: Any) -> Any:
    """The override ``raw`` (a string from -D, or a Python value) as a value of ``p``."""
    flag = f"-D {p.name}={raw}"
    value = raw
    if isinstance(raw, str) and p.type != "str":
        text = raw.strip().lower()
        try:
            if p.type == "bool":
                value = parse_bool(text)
            else:
                value = int(text) if p.type == "int" else float(text)
                if not math.isfinite(value):
                    raise ValueError
        except ValueError:
            raise ParamError(
                f"{flag}: {raw!r} is not a valid {p.type}; parameter {p.name!r} must be "
                f"{p.range_text()}"
            ) from None
    elif not _type_ok(p.type, raw):
        raise ParamError(
            f"{flag}: {raw!r} has type {type(raw).__name__}; parameter {p.name!r} must be "
            f"{p.range_text()}"
        )
    if p.type == "float":
        value = float(value)
    if not _in_range(p, value):
        why = "is not allowed" if p.choices is not None else "is out of range"
        raise ParamError(f"{flag}: {value!r} {why}; parameter {p.name!r} must be {p.range_text()}")
    return value


def param(name, default, min=None, max=None, choices=None, help=""):  # noqa: A002
    """Declare a model parameter and return the value to use.

    That is the ``-D name=value`` override when ``lipro`` runs the script with
    one (parsed to the default's type: int, float, bool or str, and checked
    against ``min``/``max``/``choices``), else ``default``.
    """
    p = _declare(name, default, min, max, choices, help)
    ctx = _context
    if ctx is None:
        return p.default
    if name in ctx.declared:
        old = ctx.declared[name]
        if replace(old, value=p.value) != p:
            raise ModelError(f"param({name!r}) is declared twice with different defaults or ranges")
        return old.value
    if name in ctx.overrides:
        p = replace(p, value=_coerce(p, ctx.overrides[name]))
    ctx.declared[name] = p
    return p.value


def parse_overrides(params: Mapping[str, Any] | Iterable[str] | str | None) -> dict[str, Any]:
    """``["height=20", ...]`` (the CLI's -D values) or a mapping → {name: value}."""
    if params is None:
        return {}
    if isinstance(params, Mapping):
        return dict(params)
    out: dict[str, Any] = {}
    for item in [params] if isinstance(params, str) else params:
        name, value = parse_assignment(item, "-D", "-D height=20", ParamError)
        out[name] = value.strip()
    return out


def _check_unknown(overrides: Mapping[str, Any], declared: Mapping[str, Param], label: str) -> None:
    for name in overrides:
        if name not in declared:
            close = difflib.get_close_matches(name, declared, n=1)
            if close:
                hint = f"; did you mean {close[0]!r}?"
            elif declared:
                hint = "; its parameters are " + ", ".join(declared)
            else:
                hint = "; it declares none"
            raise ParamError(
                f"-D {name}={overrides[name]}: {label} has no parameter {name!r}{hint} "
                f"(see `lipro params {label}`)"
            )
