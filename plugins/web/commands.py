"""``lipro serve``: the command line of the print server (the server loads when it runs)."""

from __future__ import annotations

import argparse
from pathlib import Path


def _size(text: str) -> int:
    """``200MB``, ``1.5GB``, ``512KB`` or a number of bytes."""
    from lipro_core.errors import SettingsError

    units = {"kb": 1e3, "mb": 1e6, "gb": 1e9, "b": 1}
    low = text.strip().lower()
    unit = next((u for u in units if low.endswith(u)), "")
    number, factor = (low[: -len(unit)], units[unit]) if unit else (low, 1)
    try:
        value = int(float(number) * factor)
    except ValueError:
        value = -1
    if value <= 0:
        raise SettingsError(f"--max-upload {text!r}: expected a size such as 200MB or 5000000")
    return value


def add(subparsers) -> None:
    p = subparsers.add_parser(
        "serve",
        help="run the print server (HTTP API, jobs, several printers)",
        description="Serve the printers over HTTP: jobs that outlive the terminal, pause / "
        "change / continue at a layer, history, an OctoPrint-compatible subset. See "
        "docs/server.md.",
    )
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=5000, help="TCP port (default 5000; 0 = any)")
    p.add_argument("--root", type=Path, help="the folder of your files (default ./lipro-files)")
    p.add_argument(
        "--data", type=Path, help="database, API key, logs (default ~/.local/share/lipro)"
    )
    p.add_argument("--printers", type=Path, metavar="FILE.toml", help="the printers (TOML)")
    p.add_argument("--new-key", action="store_true", help="replace the API key with a new one")
    p.add_argument(
        "--max-upload", type=_size, default="200MB", help="largest upload (default 200MB)"
    )
    p.add_argument(
        "--octoprint-printer", metavar="NAME", help="the OctoPrint routes' printer (default first)"
    )
    p.set_defaults(func=_serve)


def _serve(args: argparse.Namespace) -> int:
    from lipro_web.server import Server, serve

    server = Server.from_options(
        args.root, args.data, args.printers, args.new_key, args.max_upload, args.octoprint_printer
    )
    return serve(server, args.host, args.port)
