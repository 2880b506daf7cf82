"""The ``lipro`` command.

Every error a person can fix ends as ONE line ``lipro: error: ...`` and a
non-zero exit status; a traceback is printed only with ``--debug``.
Plugins add sub-commands through the ``lipro_add_commands`` hook.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import logging
import os
import sys
import traceback
from collections.abc import Mapping, Sequence
from typing import Any

from lipro_core import __version__, notices
from lipro_core.errors import LiproError, SettingsError


class UsageError(LiproError):
    """Bad command-line arguments."""


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are LiproErrors (one line, no usage dump)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise UsageError(f"{message} (see `{self.prog} --help`)")


def _common() -> argparse.ArgumentParser:
    common = argparse.ArgumentParser(add_help=False)
    g = common.add_argument_group("output")
    g.add_argument(
        "-q",
        "--quiet",
        action="store_true",
        default=argparse.SUPPRESS,
        help="print nothing but errors",
    )
    g.add_argument(
        "-v",
        "--verbose",
        action="store_true",
        default=argparse.SUPPRESS,
        help="say more about what happens",
    )
    g.add_argument(
        "--debug",
        action="store_true",
        default=argparse.SUPPRESS,
        help="debug logging; show tracebacks",
    )
    return common


# -- helpers -----------------------------------------------------------------


def parse_define(text: str) -> tuple[str, str]:
    """``-D name=value`` -> (name, value); the model converts value to its parameter's type."""
    name, sep, value = text.partition("=")
    name = name.strip()
    if not sep or not name.isidentifier():
        raise UsageError(
            f"-D {text!r}: expected name=value with a parameter name, for example -D teeth=12"
        )
    return name, value.strip()


def _layers_arg(text: str) -> slice:
    from lipro_core.runner import parse_layers

    try:
        return parse_layers(text)
    except SettingsError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix(f"--layers {text!r}: ")) from None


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


_UNITS = {"_mm3": "mm³", "_mm": "mm", "_ml": "ml", "_g": "g", "_m": "m"}


def print_summary(summary: Mapping[str, Any], out: Any = None) -> None:
    """``key: value`` lines; a key's unit suffix (``_s``, ``_mm3``, ...) becomes its unit."""
    out = out or sys.stdout
    for key, value in summary.items():
        label, text = key, value if isinstance(value, str) else _fmt_value(value)
        if key.endswith("_s") and isinstance(value, (int, float)):
            label, text = key[:-2], _fmt_seconds(value)
        else:
            for suffix, unit in _UNITS.items():
                if key.endswith(suffix) and isinstance(value, (int, float)):
                    label, text = key[: -len(suffix)], f"{value:g} {unit}"
                    break
        print(f"{label.replace('_', ' ')}: {text}", file=out)


# -- options shared with plugin commands ------------------------------------


def add_job_options(p: argparse.ArgumentParser) -> None:
    """``-D NAME=VALUE``, ``--profile`` and ``--set KEY=VALUE``, as ``lipro run`` has them."""
    p.add_argument(
        "-D",
        dest="define",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="set a model parameter (see `lipro params MODEL`); repeatable",
    )
    p.add_argument("--profile", metavar="NAME|FILE", help="bundled profile name or .toml path")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override one setting (see `lipro settings --tech TECH`); repeatable",
    )


def job_options(args: argparse.Namespace) -> dict[str, Any]:
    """The ``params``, ``profile`` and ``overrides`` of ``add_job_options``, for the runner."""
    params = dict(parse_define(d) for d in args.define)
    return {"params": params, "profile": args.profile, "overrides": args.set}


# -- commands ----------------------------------------------------------------


def cmd_run(args: argparse.Namespace) -> int:
    from lipro_core import runner

    quiet, verbose = getattr(args, "quiet", False), getattr(args, "verbose", False)
    summary = runner.run(
        args.model,
        args.tech,
        **job_options(args),
        port=args.port,
        output=args.output,
        layers=args.layers,
        progress=runner.auto_progress(quiet, verbose),
        resume_from=args.resume_from,
    )
    if not quiet:
        print_summary(summary)
    return 0


def cmd_plugins(args: argparse.Namespace) -> int:
    from lipro_core import plugins

    regs = plugins.registrations()
    rows = [
        (
            r.technology.name,
            r.origin.plugin,
            r.origin.version,
            r.origin.distribution,
            r.technology.description,
        )
        for r in regs
    ]
    table(rows, ("technology", "plugin", "version", "origin", "description"))
    sinks = plugins.sinks()
    origins = plugins.sink_origins()
    print()
    table(
        [
            (name, " ".join(s.suffixes) or "(--port)", origins[name].plugin, s.description)
            for name, s in sinks.items()
        ],
        ("sink", "suffixes", "plugin", "description"),
    )
    broken = plugins.problems()
    if broken:
        print()
        for name, why in sorted(broken.items()):
            print(f"broken plugin {name}: {why}")
    return 0


def _as_dict(item: Any) -> dict:
    if hasattr(item, "to_dict"):
        return dict(item.to_dict())
    if dataclasses.is_dataclass(item) and not isinstance(item, type):
        return dataclasses.asdict(item)
    return dict(item) if isinstance(item, Mapping) else dict(vars(item))


def cmd_params(args: argparse.Namespace) -> int:
    from lipro_core import model

    found = list(model.describe_params(args.model))
    if args.json:
        print(json.dumps([_as_dict(p) for p in found], indent=2, default=str))
        return 0
    if not found:
        print(f"{args.model} has no parameters")
        return 0
    rows = []
    for p in found:
        d = _as_dict(p)
        valid = p.range_text() if hasattr(p, "range_text") else ""
        rows.append(
            (d.get("name"), d.get("type"), _fmt_value(d.get("default")), valid, d.get("help", ""))
        )
    table(rows, ("name", "type", "default", "valid", "help"))
    return 0


def cmd_profiles(args: argparse.Namespace) -> int:
    from lipro_core import plugins, profiles

    if args.tech is not None:
        plugins.technology(args.tech)  # an unknown name is an error, not an empty table
    rows = [
        (p.name, p.technology, p.description)
        for p in profiles.bundled()
        if args.tech is None or p.technology == args.tech
    ]
    table(rows, ("profile", "technology", "description"))
    return 0


def cmd_settings(args: argparse.Namespace) -> int:
    from lipro_core import plugins, profiles

    tech = plugins.technology(args.tech)
    schema = profiles.schema_for(tech)
    values = profiles.resolve(tech, args.profile, args.set) if (args.profile or args.set) else None
    if args.json:
        data = [dict(dataclasses.asdict(s), range=s.range_text()) for s in schema.values()]
        if values is not None:
            for d in data:
                d["value"] = values[d["name"]]
        print(json.dumps(data, indent=2, default=str))
        return 0
    rows = []
    for s in schema.values():
        row = [s.name, s.type, s.unit, _fmt_value(s.default)]
        if values is not None:
            row.append(_fmt_value(values[s.name]))
        rows.append((*row, s.range_text(), s.help))
    head = ["name", "type", "unit", "default"] + (["value"] if values is not None else [])
    table(rows, (*head, "range", "help"))
    return 0


def cmd_stop(args: argparse.Namespace) -> int:
    from lipro_core.printer import emergency_stop

    emergency_stop(args.port)
    if not getattr(args, "quiet", False):
        print(f"sent M112 (emergency stop) to {args.port}")
    return 0


# -- the parser --------------------------------------------------------------


def build_parser() -> Parser:
    """The full ``lipro`` parser, plugin sub-commands included."""
    common = _common()
    parser = Parser(
        prog="lipro", parents=[common], description="LIPRO: P3D scripts to layers to machine work."
    )
    parser.add_argument("--version", action="version", version=f"lipro {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)

    def command(name: str, func: Any, help: str, description: str) -> argparse.ArgumentParser:
        p = sub.add_parser(name, parents=[common], help=help, description=description)
        p.set_defaults(func=func)
        return p

    p = command(
        "run",
        cmd_run,
        "make a model with a technology",
        "Slice MODEL (.p3d or .stl) with a technology and write its output to a file (-o, "
        "default MODEL-STEM + the technology's suffix in the current directory) or drive a "
        "machine (--port).",
    )
    p.add_argument("model", metavar="MODEL", help="a .p3d script or an .stl file")
    p.add_argument("--tech", required=True, metavar="TECH", help="technology (see `lipro plugins`)")
    add_job_options(p)
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--port", metavar="PORT", help="drive a machine: serial device, pyserial URL, or `sim`"
    )
    where.add_argument(
        "-o", "--output", metavar="OUTPUT", help="output file; its suffix picks the format"
    )
    which = p.add_mutually_exclusive_group()
    which.add_argument(
        "--layers", type=_layers_arg, metavar="A:B", help="make only layers A to B-1"
    )
    which.add_argument(
        "--resume-from", type=int, metavar="N", help="restart a stopped job at layer N"
    )

    command(
        "plugins",
        cmd_plugins,
        "list technologies and sinks",
        "List every registered technology (with its plugin, version and origin), every sink, "
        "and plugins that failed to load.",
    )

    p = command(
        "params",
        cmd_params,
        "list a model's parameters",
        "List the parameters a P3D script declares (set them with -D).",
    )
    p.add_argument("model", metavar="MODEL")
    p.add_argument("--json", action="store_true", help="print JSON")

    p = command(
        "profiles",
        cmd_profiles,
        "list bundled printer profiles",
        "List the bundled printer profiles.",
    )
    p.add_argument("--tech", metavar="TECH", help="only profiles for this technology")

    p = command(
        "settings",
        cmd_settings,
        "list a technology's settings",
        "List a technology's settings: name, type, unit, default, range and help; with "
        "--profile/--set also the resolved values.",
    )
    p.add_argument("--tech", required=True, metavar="TECH")
    p.add_argument("--profile", metavar="NAME|FILE")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--json", action="store_true", help="print JSON")

    p = command(
        "stop",
        cmd_stop,
        "emergency stop (M112) a printer",
        "Send M112 (emergency stop) to the printer on PORT.",
    )
    p.add_argument("--port", required=True, metavar="PORT")

    from lipro_core import plugins

    before = set(sub.choices)
    plugins.call_each("lipro_add_commands", subparsers=sub)
    for name in set(sub.choices) - before:
        _add_common(sub.choices[name])
    return parser


def _add_common(p: argparse.ArgumentParser) -> None:
    """Give a plugin's sub-command the --quiet/--verbose/--debug options it lacks."""
    for flags, help_ in (
        (("-q", "--quiet"), "print nothing but errors"),
        (("-v", "--verbose"), "say more"),
        (("--debug",), "show tracebacks"),
    ):
        with contextlib.suppress(argparse.ArgumentError):  # the plugin has it already
            p.add_argument(*flags, action="store_true", default=argparse.SUPPRESS, help=help_)


def _configure_logging(args: argparse.Namespace) -> None:
    level = logging.WARNING
    if getattr(args, "verbose", False):
        level = logging.INFO
    if getattr(args, "debug", False):
        level = logging.DEBUG
    if getattr(args, "quiet", False):
        level = logging.ERROR
    logging.basicConfig(level=level, format="lipro: %(message)s", stream=sys.stderr, force=True)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``lipro`` console script; returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        debug = getattr(args, "debug", debug)
        _configure_logging(args)
        if getattr(args, "func", None) is None:
            raise UsageError("no command given; try `lipro --help`")
        with notices.shown(quiet=getattr(args, "quiet", False)):
            return int(args.func(args) or 0)
    except SystemExit as exc:  # --help and --version
        return exc.code if isinstance(exc.code, int) else 0
    except LiproError as exc:
        if debug:
            traceback.print_exc()
        print(f"lipro: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except BrokenPipeError:  # `lipro plugins | head`: the reader left; say nothing more
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 1
    except KeyboardInterrupt:
        if debug:
            traceback.print_exc()
        print("lipro: error: interrupted (Ctrl-C)", file=sys.stderr)
        return 130
    except Exception as exc:
        if debug:
            traceback.print_exc()
        print(
            f"lipro: error: internal error: {type(exc).__name__}: {exc} "
            "(run again with --debug for the traceback)",
            file=sys.stderr,
        )
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
