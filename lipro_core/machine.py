"""The machine settings every technology has: declared once here, tuned by each technology.

The core reads these keys itself: the Slicer the layer heights, the printer guard the
speed and temperature limits, the port the baud rate, the template renderer the start
and end templates. A technology places them in its own Schema with ``MACHINE.tuned(name,
default=..., maximum=...)`` (its own defaults and ranges, the same meaning), or adds the
whole fragment with ``machine_schema(...)``; ``lipro_core.profiles`` appends any it left
out, so no guard check is ever skipped because a plugin forgot a key.

The build volume's height is ``max_height``; its x/y extent is the technology's own
(FFF's ``bed_size``, DLP's pixels times ``pixel_size``), read through
``Technology.build_volume``.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

from lipro_core.settings import Schema, Setting

#: The settings a Job cannot change while it goes on (``Job.with_settings``): the layers
#: already made fix them. A technology adds its own (``Technology.fixed_settings``).
FIXED = ("layer_height", "first_layer_height")

MACHINE = Schema(
    [
        Setting("layer_height", "float", 0.2, "mm", "layer thickness (paper: Δz)", 0.001, 10.0),
        Setting(
            "first_layer_height",
            "float",
            0.0,
            "mm",
            "thickness of the first layer (0 = layer_height)",
            0.0,
            10.0,
        ),
        Setting("max_height", "float", 200.0, "mm", "highest reachable z", 1.0, 10000.0),
        Setting(
            "max_speed",
            "float",
            300.0,
            "mm/s",
            "the printer guard refuses faster moves",
            0.01,
            10000.0,
        ),
        Setting(
            "max_nozzle_temperature",
            "float",
            260.0,
            "°C",
            "the printer guard refuses hotter M104/M109",
            0.0,
            500.0,
        ),
        Setting(
            "max_bed_temperature",
            "float",
            110.0,
            "°C",
            "the printer guard refuses hotter M140/M190",
            0.0,
            200.0,
        ),
        Setting("baudrate", "int", 115200, "baud", "serial speed with --port", 300, 4000000),
        Setting("start_gcode", "str", "", "", "sent before the first layer ({placeholders})"),
        Setting("end_gcode", "str", "", "", "sent after the last layer ({placeholders})"),
    ]
)


def machine_setting(name: str, default: Any, minimum: Any, maximum: Any, help: str) -> Setting:  # noqa: A002
    """The machine setting ``name`` with a technology's own default, range and help line."""
    return MACHINE.tuned(name, default=default, minimum=minimum, maximum=maximum, help=help)


def machine_schema(
    own: Iterable[Setting] = (),
    tuning: Mapping[str, Mapping[str, Any]] | None = None,
    checks: Iterable[Any] = (),
) -> Schema:
    """The machine fragment (each setting tuned by ``tuning[name]``), then ``own`` settings."""
    tuning = tuning or {}
    unknown = sorted(set(tuning) - set(MACHINE))
    if unknown:
        raise KeyError(f"not a machine setting: {unknown[0]!r}; machine settings: {list(MACHINE)}")
    fragment = [MACHINE.tuned(name, **tuning.get(name, {})) for name in MACHINE]
    return Schema([*fragment, *own], checks)


def with_machine_settings(schema: Schema) -> Schema:
    """``schema`` with every machine setting it lacks appended (at the core's defaults)."""
    missing = [s for name, s in MACHINE.items() if name not in schema]
    return schema + missing if missing else schema


def limit(settings: Mapping[str, Any], name: str) -> Any:
    """A machine setting's value, or the core's default when ``settings`` lacks it."""
    return settings[name] if name in settings else MACHINE[name].default
