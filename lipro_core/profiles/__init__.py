"""Printer profiles: TOML files that set a technology's settings.

A profile is a file like::

    technology = "fff"
    description = "Ultimaker 2 Go: 2.85 mm filament, 0.4 mm nozzle"

    [settings]
    filament_diameter = 2.85
    bed_size = [120, 120]

Bundled profiles live next to this module and are named by their file stem
(``--profile ultimaker2go``); any other profile is given by its path.
``resolve()`` turns a technology, a profile and ``--set`` overrides into
validated Settings, plus the core's ``COMMON`` settings.
"""

from __future__ import annotations

import tomllib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from lipro_core import checks
from lipro_core.errors import SettingsError
from lipro_core.settings import Schema, Setting, Settings

if TYPE_CHECKING:
    from lipro_core.technology import Technology

#: Where the bundled profiles are.
BUNDLED_DIR = Path(__file__).resolve().parent

#: Settings the core itself reads, added to every technology's schema.
COMMON = Schema(
    [
        Setting(
            "center",
            "bool",
            True,
            "",
            "centre the part in the XY of the build volume; false keeps the script's own x/y",
        ),
        Setting(
            "on_empty_layers",
            "str",
            "warn",
            "",
            "layers above the first that make nothing (the part above prints in mid-air): "
            "warn once, or error to stop the job",
            choices=checks.POLICIES,
        ),
        Setting(
            "scale",
            "list",
            [1.0],
            "",
            "scale the part before placing it: one factor, or x,y,z factors",
            0.001,
            1000.0,
        ),
        Setting(
            "rotate",
            "list",
            [0.0],
            "°",
            "turn the part before placing it: degrees about z, or x,y,z (x first: lay it down)",
            -360.0,
            360.0,
        ),
        Setting(
            "mirror",
            "str",
            "none",
            "",
            "mirror the part before placing it: none, x, y or z (the axis that flips)",
            choices=("none", "x", "y", "z"),
        ),
    ]
)

_TOP_KEYS = {"technology", "description", "settings"}


@dataclass(frozen=True)
class Profile:
    """A parsed profile file (not yet checked against a schema)."""

    name: str
    path: Path
    technology: str
    description: str = ""
    settings: Mapping[str, Any] = field(default_factory=dict)


def bundled_names() -> list[str]:
    """Names of the bundled profiles, sorted."""
    return sorted(p.stem for p in BUNDLED_DIR.glob("*.toml"))


def find(ref: str | Path) -> Path:
    """The file a ``--profile`` value names: a bundled profile name or a path."""
    text = str(ref)
    path = Path(text).expanduser()
    looks_like_path = path.suffix == ".toml" or "/" in text or "\\" in text
    if looks_like_path or path.is_file():
        if not path.exists():
            raise SettingsError(f"profile {text}: no such file")
        if path.is_dir():
            raise SettingsError(f"profile {text}: is a directory, expected a .toml file")
        return path
    candidate = BUNDLED_DIR / f"{text}.toml"
    if candidate.is_file():
        return candidate
    names = ", ".join(bundled_names()) or "none"
    raise SettingsError(
        f"unknown profile {text!r}; bundled profiles: {names} (or give the path of a .toml file)"
    )


def load(ref: str | Path) -> Profile:
    """Read and parse a profile (bundled name or path); structural errors name the file."""
    path = find(ref)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise SettingsError(f"profile {path}: not valid TOML: {exc}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SettingsError(f"profile {path}: cannot be read ({exc})") from None
    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        raise SettingsError(
            f"profile {path}: unknown top-level key {unknown[0]!r}; a profile has "
            f"'technology', 'description' and a [settings] table (settings go in [settings])"
        )
    tech = data.get("technology")
    if not isinstance(tech, str) or not tech:
        raise SettingsError(f'profile {path}: missing \'technology = "NAME"\' (for example "fff")')
    settings = data.get("settings", {})
    if not isinstance(settings, dict):
        raise SettingsError(f"profile {path}: 'settings' must be a table ([settings])")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise SettingsError(f"profile {path}: 'description' must be a string")
    name = path.stem if path.parent == BUNDLED_DIR else str(path)
    return Profile(name, path, tech, description, settings)


def bundled() -> list[Profile]:
    """Every bundled profile, parsed, sorted by name."""
    return [load(name) for name in bundled_names()]


def schema_for(tech: Technology) -> Schema:
    """The technology's settings, any machine setting it lacks (``lipro_core.machine``),
    then the core's COMMON settings."""
    from lipro_core.machine import with_machine_settings

    schema = with_machine_settings(tech.settings)
    for name, s in COMMON.items():
        if name in schema and schema[name] != s:
            raise SettingsError(
                f"technology {tech.name!r} defines a setting {name!r} of its own; that name is "
                f"the core's ({s.help}), for every technology: give the plugin's another name"
            )
    extra = [s for name, s in COMMON.items() if name not in schema]
    return schema + extra


def accepted_technologies(tech: Technology) -> set[str]:
    """The ``technology`` values of the profiles ``tech`` accepts: its own name, and that of
    its default profile (the sim technology plans with fff settings and fff profiles)."""
    names = {tech.name}
    if tech.default_profile is not None:
        names.add(load(tech.default_profile).technology)
    return names


def resolve(
    tech: Technology, profile: str | Path | None = None, overrides: Iterable[str] = ()
) -> Settings:
    """Validated Settings for ``tech``: schema defaults, then the profile, then ``key=value``s.

    ``profile`` is a bundled name or a path; None means ``tech.default_profile``
    (and when that is None too, the schema defaults alone). A profile must be written
    for one of ``accepted_technologies(tech)``.
    """
    schema = schema_for(tech)
    ref = profile if profile is not None else tech.default_profile
    layers: list[tuple[str, Mapping[str, Any]]] = []
    if ref is not None:
        prof = load(ref)
        if prof.technology not in accepted_technologies(tech):
            raise SettingsError(
                f"profile {prof.path} is for technology {prof.technology!r}, not {tech.name!r}; "
                f"choose a {tech.name} profile (see `lipro profiles`)"
            )
        for old in sorted(set(prof.settings) & set(tech.renamed_settings)):
            new = tech.renamed_settings[old]
            raise SettingsError(
                f"profile {prof.path}: setting {old!r} of a {tech.name} profile is now "
                f"{new!r} ({schema[new].help}); rename it there ({old!r}: {schema[old].help})"
            )
        layers.append((f"profile {prof.path}", prof.settings))
    return schema.resolve(*layers, overrides=overrides)
