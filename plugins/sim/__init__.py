"""LIPRO sim plugin: a virtual Marlin printer and projector, a deposition check, previews.

The hooks import their modules lazily, so ``lipro plugins`` stays fast.
"""

from __future__ import annotations

from lipro_core.plugin import hookimpl


def _is_sim(target: str) -> bool:
    return target == "sim" or target.startswith("sim:")


@hookimpl
def lipro_technologies():
    from lipro_sim.technology import SimTechnology

    return [SimTechnology()]


@hookimpl
def lipro_sinks():
    from lipro_sim.report import ReportSink

    return [ReportSink]


@hookimpl
def lipro_open_port(url, settings):
    if not _is_sim(url):
        return None
    from lipro_sim.ports import open_sim_port

    return open_sim_port(url, settings)


@hookimpl
def lipro_open_display(target, settings):
    if not _is_sim(target):
        return None
    from lipro_sim.projector import VirtualProjector

    return VirtualProjector.for_target(target, settings)


@hookimpl
def lipro_add_commands(subparsers):
    from lipro_sim import commands

    commands.add(subparsers)
