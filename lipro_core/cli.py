"""The ``lipro`` command.

Every error a person can fix ends as ONE line ``lipro: error: ...`` and a
non-zero exit status; a traceback is printed only with ``--debug``.
Plugins add sub-commands through the ``lipro_add_commands`` hook.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import sys
import traceback
from collections.abc import Sequence
from typing import Any

from lipro_core import __version__, notices
from lipro_core.commands import (
    cmd_params,
    cmd_plugins,
    cmd_profiles,
    cmd_resume,
    cmd_run,
    cmd_settings,
    cmd_stop,
)
from lipro_core.errors import LiproError, SettingsError
from lipro_core.lifeline import stopped_by, termination_stops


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
    from lipro_core.settings import parse_assignment

    name, value = parse_assignment(text, "-D", "-D teeth=12", UsageError)
    if not name.isidentifier():
        raise UsageError(f"-D {text!r}: {name!r} is not a parameter name, for example -D teeth=12")
    return name, value.strip()


def _layers_arg(text: str) -> slice:
    from lipro_core.runner import parse_layers

    try:
        return parse_layers(text)
    except SettingsError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix(f"--layers {text!r}: ")) from None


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
    p.add_argument(
        "--preset",
        metavar="NAME",
        help="use the parameter set NAME from MODEL.json beside the script (OpenSCAD format)",
    )
    p.add_argument("--preset-file", metavar="FILE", help="take --preset from FILE instead")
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
    preset, preset_file = getattr(args, "preset", None), getattr(args, "preset_file", None)
    if preset_file and not preset:
        raise UsageError("--preset-file needs --preset NAME, the parameter set to use")
    if preset:
        from lipro_core import presets

        params = presets.values(args.model, preset, preset_file) | params  # -D wins
    return {"params": params, "profile": args.profile, "overrides": args.set}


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

    p = command(
        "resume",
        cmd_resume,
        "continue a stopped machine job from its record",
        "Continue a job that stopped on a machine, from the record it left "
        "(MODEL-STEM.lipro-job.json): the same model, parameters, profile, settings and port, "
        "from the first layer the printer did not complete. Refused if the model file changed.",
    )
    p.add_argument("record", metavar="FILE", help="the job record (.lipro-job.json)")
    p.add_argument("--force", action="store_true", help="resume even if the model changed")
    p.add_argument("--port", metavar="PORT", help="another port than the record's")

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
    p.add_argument("--tech", required=True, metavar="TECH", help="technology (see `lipro plugins`)")
    p.add_argument(
        "--profile", metavar="NAME|FILE", help="show the values of this profile (name or .toml)"
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="show the values with this override; repeatable",
    )
    p.add_argument("--json", action="store_true", help="print JSON")

    p = command(
        "stop",
        cmd_stop,
        "emergency stop (M112) a printer",
        "Send M112 (emergency stop) to the printer on PORT.",
    )
    p.add_argument(
        "--port",
        required=True,
        metavar="PORT",
        help="the printer: serial device, pyserial URL, or `sim`",
    )

    from lipro_core import export, plugins

    export.add_command(command)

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
        with notices.shown(quiet=getattr(args, "quiet", False)), termination_stops():
            return int(args.func(args) or 0)
    except SystemExit as exc:  # --help and --version
        return exc.code if isinstance(exc.code, int) else 0
    except LiproError as exc:
        if debug:
            # a P3D script's own traceback (its file and line first), else LIPRO's
            shown = getattr(exc, "script_traceback", "") or traceback.format_exc()
            print(shown.rstrip("\n"), file=sys.stderr)
        print(f"lipro: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except BrokenPipeError:  # `lipro plugins | head`: the reader left; say nothing more
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 1
    except KeyboardInterrupt as exc:
        if debug:
            traceback.print_exc()
        print(f"lipro: error: interrupted ({stopped_by(exc)})", file=sys.stderr)
        return getattr(exc, "exit_code", 130)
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
