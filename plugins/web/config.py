"""The server's configuration: printers (a TOML file or the two virtual ones), the API key,
the folders."""

from __future__ import annotations

import os
import secrets
import shutil
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lipro_core.errors import SettingsError

#: Without --printers: a virtual FFF printer and a virtual DLP printer.
DEFAULT_PRINTERS = {
    "sim-fff": {"technology": "fff", "profile": "generic-marlin", "port": "sim"},
    "sim-dlp": {"technology": "dlp", "profile": "generic-dlp", "port": "sim"},
}
_PRINTER_KEYS = {"technology", "profile", "port", "settings"}
#: File kinds by suffix, as the files API reports them.
KINDS = {".p3d": "p3d", ".stl": "stl", ".gcode": "gcode", ".sl1": "sl1", ".toml": "profile"}


@dataclass(frozen=True)
class Printer:
    """A configured printer: ``port`` is a serial device, a pyserial URL or ``sim``."""

    name: str
    technology: str
    profile: str | None
    port: str
    settings: dict[str, Any] = field(default_factory=dict)


def load_printers(path: Path | None) -> dict[str, Printer]:
    """``[printers.NAME]`` tables of ``path`` (technology, profile, port, [settings]), checked."""
    if path is None:
        tables = DEFAULT_PRINTERS
        where = "the default printers"
    else:
        try:
            data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
        except OSError as e:
            raise SettingsError(f"--printers {path}: cannot be read ({e.strerror})") from None
        except tomllib.TOMLDecodeError as e:
            raise SettingsError(f"--printers {path}: not valid TOML: {e}") from None
        tables = data.get("printers")
        if not isinstance(tables, dict) or not tables:
            raise SettingsError(
                f"--printers {path}: no [printers.NAME] table; write one per printer with "
                "technology, profile and port"
            )
        where = f"--printers {path}"
    printers = {}
    for name, table in tables.items():
        printers[name] = _printer(name, table, where)
    return printers


def _printer(name: str, table: Any, where: str) -> Printer:
    from lipro_core import plugins, profiles

    at = f"{where}: printer {name!r}"
    if not isinstance(table, dict):
        raise SettingsError(f"{at}: must be a table ([printers.{name}])")
    unknown = sorted(set(table) - _PRINTER_KEYS)
    if unknown:
        raise SettingsError(
            f"{at}: unknown key {unknown[0]!r}; valid: {', '.join(sorted(_PRINTER_KEYS))}"
        )
    for key in ("technology", "port"):
        if not isinstance(table.get(key), str) or not table[key]:
            raise SettingsError(f'{at}: missing {key} = "..."')
    settings = table.get("settings", {})
    if not isinstance(settings, dict):
        raise SettingsError(f"{at}: settings must be a table ([printers.{name}.settings])")
    profile = table.get("profile")
    tech = plugins.technology(table["technology"])
    base = profiles.resolve(tech, profile)
    base.schema.resolve((f"{at} settings", settings))  # every key and value checked now
    if tech.port_sink is None:
        raise SettingsError(f"{at}: technology {tech.name!r} cannot drive a machine")
    return Printer(name, tech.name, profile, table["port"], dict(settings))


def load_key(data: Path, new: bool = False) -> str:
    """The API key in ``data/api-key`` (mode 0600), made on first use or when ``new``."""
    path = data / "api-key"
    if path.exists() and not new:
        key = path.read_text(encoding="ascii").strip()
        if key:
            return key
    key = secrets.token_urlsafe(24)
    tmp = path.with_suffix(".tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w", encoding="ascii") as fh:
        fh.write(key + "\n")
    os.chmod(tmp, 0o600)
    os.replace(tmp, path)
    return key


def default_data() -> Path:
    """``$XDG_DATA_HOME/lipro``, else ``~/.local/share/lipro``."""
    base = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(base) / "lipro"


def prepare_root(root: Path) -> None:
    """Create the files folder; on first start, copy the bundled examples in."""
    if root.exists():
        if not root.is_dir():
            raise SettingsError(f"--root {root}: exists and is not a folder")
        return
    root.mkdir(parents=True)
    examples = Path(__file__).resolve().parent.parent.parent / "examples"
    if examples.is_dir():
        for item in sorted(examples.iterdir()):
            if item.is_file() and item.suffix.lower() in (".p3d", ".csv", ".stl"):
                shutil.copy2(item, root / item.name)
