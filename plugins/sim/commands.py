"""The sim plugin's sub-commands: ``lipro sim-printer`` and ``lipro view``."""

from __future__ import annotations


def add(subparsers) -> None:
    from lipro_sim import marlin, viewer

    marlin.add_command(subparsers)
    viewer.add_command(subparsers)
