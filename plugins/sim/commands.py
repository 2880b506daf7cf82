"""The sim plugin's sub-commands: ``lipro sim-printer`` and ``lipro view``."""

from __future__ import annotations

from typing import Any


def add(subparsers) -> None:
    from lipro_sim import viewer

    add_sim_printer(subparsers)
    viewer.add_command(subparsers)


def add_sim_printer(subparsers: Any) -> None:
    """``lipro sim-printer [--faults QUERY] [--log FILE]`` (the virtual printer loads when run)."""
    p = subparsers.add_parser(
        "sim-printer",
        help="run a virtual Marlin printer on a pseudo-terminal",
        description="Serve a virtual Marlin printer on a pseudo-terminal; prints its path "
        "(use it as --port) and runs until Ctrl-C.",
    )
    p.add_argument(
        "--faults",
        default="",
        metavar="QUERY",
        help="faults to inject, e.g. 'checksum_error=120&lost_ok=500'",
    )
    p.add_argument("--log", metavar="FILE", help="write the executed commands here on exit")
    p.set_defaults(func=_sim_printer)


def _sim_printer(args: Any) -> int:
    from lipro_sim.ports import run_command

    return run_command(args)
