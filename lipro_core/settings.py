"""Typed settings with units, defaults and ranges; profiles resolve into them."""

from __future__ import annotations

import contextlib
import dataclasses
import math
import re
import warnings
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from lipro_core.errors import SettingsError

_TYPES: dict[str, type | tuple[type, ...]] = {
    "int": int,
    "float": (int, float),
    "bool": bool,
    "str": str,
    "list": (list, tuple),
}


#: The words a bool setting, a ``-D`` bool parameter or a URL flag accepts.
TRUE_WORDS = ("1", "true", "yes", "on")
FALSE_WORDS = ("0", "false", "no", "off")


def parse_bool(text: str) -> bool:
    """``1/true/yes/on`` -> True, ``0/false/no/off`` -> False (any case); ValueError otherwise."""
    low = text.strip().lower()
    if low in TRUE_WORDS:
        return True
    if low in FALSE_WORDS:
        return False
    raise ValueError(f"{text!r} is not a bool")


class SettingsWarning(UserWarning):
    """A value that is valid but probably not what was meant (0.5 % infill)."""


#: A number with an optional unit after it: ``0.2``, ``0.2mm``, ``60 mm/s``.
_NUMBER_UNIT = re.compile(r"\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(.*?)\s*")


#: What a unit looks like: letters and ° % / ² ³ µ, no digits (``x200`` is not one).
_UNIT = re.compile(r"°?[^\W\d_]+(?:[/·]?[^\W\d_²³]+)*[²³]?|%|°")


def parse_assignment(
    text: str, option: str, example: str, error: type[Exception] = SettingsError, left="name"
) -> tuple[str, str]:
    """``name=value`` (``--set``, ``-D``) -> (name, value text); otherwise ``error``
    naming the option, the form (``left=value``) and an ``example``."""
    name, sep, value = str(text).partition("=")
    name = name.strip()
    if not sep or not name:
        raise error(f"{option} {text!r}: expected {left}=value, for example {example}")
    return name, value


@dataclass(frozen=True)
class Setting:
    """One setting of a technology.

    type is one of "int", "float", "bool", "str", "list" (a list of floats,
    e.g. bed_size); ``minimum``/``maximum`` bound numbers (and each list item);
    ``choices`` restricts the value to a set.
    """

    name: str
    type: str
    default: Any
    unit: str = ""
    help: str = ""
    minimum: float | None = None
    maximum: float | None = None
    choices: tuple | None = None

    def range_text(self) -> str:
        if self.choices is not None:
            return "one of " + ", ".join(map(str, self.choices))
        if self.minimum is not None and self.maximum is not None:
            return f"{self.minimum} to {self.maximum}"
        if self.minimum is not None:
            return f">= {self.minimum}"
        if self.maximum is not None:
            return f"<= {self.maximum}"
        return {"bool": "yes/no, on/off, true/false or 1/0", "list": "a list of numbers"}.get(
            self.type, f"any {self.type}"
        )

    def parse(self, text: str) -> Any:
        """Parse a command-line string (``--set key=value``) into this setting's type.

        A number may carry the setting's own unit (``0.2mm``, ``60 mm/s``); another unit is
        refused naming the expected one. A list is numbers separated by commas (``200,200``).
        """
        t = text.strip()
        try:
            if self.type == "bool":
                return parse_bool(t)
            if self.type == "int":
                return int(self._number(t, text))
            if self.type == "float":
                return float(self._number(t, text))
            if self.type == "list":
                items = t.strip("[]()").replace(",", " ").split()
                return [float(self._number(x, text)) for x in items]
            return text.replace("\\n", "\n")
        except ValueError:
            example = ""
            if self.type == "list":
                example = "; write numbers separated by commas, for example " + ",".join(
                    f"{x:g}" for x in (self.default or [200, 200])
                )
            raise SettingsError(
                f"setting {self.name!r}: {text!r} is not a valid {self.type}; "
                f"expected {self.range_text()}{example}"
            ) from None

    def _number(self, item: str, text: str) -> str:
        """The number of ``item`` without the setting's unit; SettingsError for another unit."""
        m = _NUMBER_UNIT.fullmatch(item)
        if m is None or not m.group(2):
            return item
        number, unit = m.groups()
        if self.unit and unit.lower() in {self.unit.lower(), self.unit.lstrip("°").lower()}:
            return number
        if not _UNIT.fullmatch(unit):
            return item  # not a unit: fails as a number (200x200, 1.5.2)
        want = (
            f"this setting is in {self.unit}: write {number} or {number}{self.unit}"
            if self.unit
            else f"this setting has no unit: write {number}"
        )
        raise SettingsError(f"setting {self.name!r}: {text!r} is in {unit}; {want}")

    def check(self, value: Any, origin: str = "") -> Any:
        """Return ``value`` checked against type and range, or raise SettingsError."""
        where = f" (from {origin})" if origin else ""
        if self.type == "bool" and isinstance(value, str):
            with contextlib.suppress(ValueError):
                value = parse_bool(value)  # "yes" in a profile or a component's settings
        want = _TYPES[self.type]
        ok = isinstance(value, want) and not (
            self.type in ("int", "float") and isinstance(value, bool)
        )
        if not ok:
            raise SettingsError(
                f"setting {self.name!r}{where}: {value!r} is a {type(value).__name__}, "
                f"expected {self.type} ({self.range_text()})"
            )
        if self.type == "float":
            value = float(value)
            if not math.isfinite(value):
                raise SettingsError(
                    f"setting {self.name!r}{where}: {value!r} is not a finite number"
                )
        items = list(value) if self.type == "list" else [value]
        if self.type == "list":
            for x in items:
                if not isinstance(x, (int, float)) or isinstance(x, bool):
                    raise SettingsError(
                        f"setting {self.name!r}{where}: {value!r} must be a list of numbers"
                    )
                if not math.isfinite(x):
                    raise SettingsError(
                        f"setting {self.name!r}{where}: {value!r} has {x!r}; every item "
                        "must be a finite number"
                    )
            value = [float(x) for x in items]
        for x in items if self.type in ("int", "float", "list") else []:
            if (self.minimum is not None and x < self.minimum) or (
                self.maximum is not None and x > self.maximum
            ):
                unit = f" {self.unit}" if self.unit else ""
                raise SettingsError(
                    f"setting {self.name!r}{where}: {x!r}{unit} is out of range; "
                    f"valid: {self.range_text()}{unit}"
                )
        if self.unit == "%" and 0 < value < 1:
            warnings.warn(
                f"setting {self.name!r}{where}: {value:g} % {self.name.replace('_', ' ')}; "
                f"did you mean {value * 100:g}?",
                SettingsWarning,
                stacklevel=2,
            )
        if self.choices is not None and value not in self.choices:
            raise SettingsError(
                f"setting {self.name!r}{where}: {value!r} is not allowed; "
                f"valid: {self.range_text()}"
            )
        return value


#: A cross-setting check: raises SettingsError for a combination the ranges cannot catch.
Check = Callable[["Settings"], None]


class Schema(Mapping[str, Setting]):
    """An ordered collection of Settings, looked up by name, with the cross-setting
    ``checks`` that ``resolve`` runs once on the resolved values."""

    def __init__(self, settings: Iterable[Setting], checks: Iterable[Check] = ()):
        self._by_name = {s.name: s for s in settings}
        self.checks = tuple(checks)

    def __getitem__(self, name: str) -> Setting:
        return self._by_name[name]

    def __iter__(self):
        return iter(self._by_name)

    def __len__(self) -> int:
        return len(self._by_name)

    def __add__(self, other: Iterable[Setting]) -> Schema:
        more = other.checks if isinstance(other, Schema) else ()
        items = other.values() if isinstance(other, Schema) else other
        return Schema([*self.values(), *items], (*self.checks, *more))

    def tuned(self, name: str, **changes: Any) -> Setting:
        """The setting ``name`` with some fields changed (a technology's own default/range)."""
        return dataclasses.replace(self[name], **changes)

    def defaults(self) -> dict[str, Any]:
        return {s.name: s.default for s in self.values()}

    def _lookup(self, key: str, origin: str) -> Setting:
        if key not in self._by_name:
            import difflib

            close = difflib.get_close_matches(key, self._by_name, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            where = f" in {origin}" if origin else ""
            raise SettingsError(f"unknown setting {key!r}{where}{hint} (see `lipro settings`)")
        return self._by_name[key]

    def resolve(
        self,
        *layers: tuple[str, Mapping[str, Any]],
        overrides: Iterable[str] = (),
    ) -> Settings:
        """Defaults, then each (origin, mapping) layer in order, then ``key=value`` overrides."""
        values = self.defaults()
        for origin, mapping in layers:
            for key, value in mapping.items():
                values[key] = self._lookup(key, origin).check(value, origin)
        for item in overrides:
            key, text = parse_assignment(item, "--set", "layer_height=0.2", left="key")
            s = self._lookup(key, "--set")
            values[key] = s.check(s.parse(text), "--set")
        return self.checked(values)

    def checked(self, values: Mapping[str, Any]) -> Settings:
        """Settings of ``values`` after the schema's cross-setting checks."""
        settings = Settings(values, self)
        for check in self.checks:
            check(settings)
        return settings


class Settings(Mapping[str, Any]):
    """Resolved, validated setting values: read as ``s["layer_height"]`` or ``s.layer_height``."""

    def __init__(self, values: Mapping[str, Any], schema: Schema):
        self._values = dict(values)
        self.schema = schema

    def __getitem__(self, key: str) -> Any:
        return self._values[key]

    def __getattr__(self, key: str) -> Any:
        try:
            return self.__dict__["_values"][key]
        except KeyError:
            raise AttributeError(key) from None

    def __iter__(self):
        return iter(self._values)

    def __len__(self) -> int:
        return len(self._values)

    def replace(self, **changes: Any) -> Settings:
        """A copy with some values changed (each checked)."""
        vals = dict(self._values)
        for k, v in changes.items():
            vals[k] = self.schema._lookup(k, "").check(v)
        return self.schema.checked(vals)

    def __repr__(self) -> str:
        return f"Settings({self._values!r})"
