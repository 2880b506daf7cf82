"""Typed settings with units, defaults and ranges; profiles resolve into them."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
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
        return {"bool": "true or false", "list": "a list of numbers"}.get(
            self.type, f"any {self.type}"
        )

    def parse(self, text: str) -> Any:
        """Parse a command-line string (``--set key=value``) into this setting's type."""
        t = text.strip()
        try:
            if self.type == "bool":
                low = t.lower()
                if low in ("1", "true", "yes", "on"):
                    return True
                if low in ("0", "false", "no", "off"):
                    return False
                raise ValueError
            if self.type == "int":
                return int(t)
            if self.type == "float":
                return float(t)
            if self.type == "list":
                return [float(x) for x in t.strip("[]()").replace(",", " ").split()]
            return text.replace("\\n", "\n")
        except ValueError:
            raise SettingsError(
                f"setting {self.name!r}: {text!r} is not a valid {self.type}; "
                f"expected {self.range_text()}"
            ) from None

    def check(self, value: Any, origin: str = "") -> Any:
        """Return ``value`` checked against type and range, or raise SettingsError."""
        where = f" (from {origin})" if origin else ""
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
        if self.choices is not None and value not in self.choices:
            raise SettingsError(
                f"setting {self.name!r}{where}: {value!r} is not allowed; "
                f"valid: {self.range_text()}"
            )
        return value


class Schema(Mapping[str, Setting]):
    """An ordered collection of Settings, looked up by name."""

    def __init__(self, settings: Iterable[Setting]):
        self._by_name = {s.name: s for s in settings}

    def __getitem__(self, name: str) -> Setting:
        return self._by_name[name]

    def __iter__(self):
        return iter(self._by_name)

    def __len__(self) -> int:
        return len(self._by_name)

    def __add__(self, other: Iterable[Setting]) -> Schema:
        return Schema([*self.values(), *(other.values() if isinstance(other, Schema) else other)])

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
            key, sep, text = item.partition("=")
            key = key.strip()
            if not sep or not key:
                raise SettingsError(
                    f"--set {item!r}: expected key=value, for example layer_height=0.2"
                )
            s = self._lookup(key, "--set")
            values[key] = s.check(s.parse(text), "--set")
        return Settings(values, self)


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
        return Settings(vals, self.schema)

    def __repr__(self) -> str:
        return f"Settings({self._values!r})"
