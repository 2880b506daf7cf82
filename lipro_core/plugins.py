"""The plugin manager: loads every plugin of the ``lipro`` entry-point group."""

from __future__ import annotations

import functools
from importlib import metadata

import pluggy

from lipro_core import hookspecs
from lipro_core.errors import LiproError
from lipro_core.technology import Sink, Technology

GROUP = "lipro"

#: Plugins that are part of the core itself (registered like any other).
DEFAULT_PLUGINS = ("lipro_core.sinks",)


@functools.cache
def manager() -> pluggy.PluginManager:
    """The process-wide PluginManager with the core's and all installed plugins."""
    pm = pluggy.PluginManager(GROUP)
    pm.add_hookspecs(hookspecs)
    import importlib

    for name in DEFAULT_PLUGINS:
        pm.register(importlib.import_module(name), name=name)
    pm.load_setuptools_entrypoints(GROUP)
    return pm


def technologies() -> dict[str, Technology]:
    """Every registered Technology by name."""
    found: dict[str, Technology] = {}
    for batch in manager().hook.lipro_technologies():
        for tech in batch or ():
            if tech.name in found:
                raise LiproError(f"two plugins register the technology {tech.name!r}")
            found[tech.name] = tech
    return found


def technology(name: str) -> Technology:
    """The Technology called ``name``, or a clear error listing the valid names."""
    techs = technologies()
    if name not in techs:
        raise LiproError(f"unknown technology {name!r}; installed: {', '.join(sorted(techs)) or 'none'}")
    return techs[name]


def sinks() -> dict[str, type[Sink]]:
    """Every registered Sink class by name."""
    found: dict[str, type[Sink]] = {}
    for batch in manager().hook.lipro_sinks():
        for sink in batch or ():
            found.setdefault(sink.name, sink)
    return found


def origin(plugin: object) -> tuple[str, str]:
    """(distribution name, version) a registered plugin comes from."""
    pm = manager()
    for dist_plugin, dist in pm.list_plugin_distinfo():
        if dist_plugin is plugin:
            return dist.project_name, dist.version
    try:
        return "lipro", metadata.version("lipro")
    except metadata.PackageNotFoundError:
        return "lipro", "?"
