"""The plugin manager: loads every plugin of the ``lipro`` entry-point group.

A plugin that fails to import, or whose hook raises, does not break the
others: the failure is recorded in ``problems()`` (``lipro plugins`` shows it)
and reported as a clear error only when its technology is asked for.
"""

from __future__ import annotations

import functools
import importlib
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from importlib import metadata
from typing import Any

import pluggy

from lipro_core import hookspecs
from lipro_core.errors import LiproError
from lipro_core.technology import Sink, Technology

GROUP = "lipro"

#: Plugins that are part of the core itself (registered like any other).
DEFAULT_PLUGINS = ("lipro_core.sinks",)


@dataclass(frozen=True)
class Origin:
    """Where a registered plugin comes from."""

    plugin: str  # the plugin's name in the manager (the entry-point name)
    distribution: str  # the installed distribution that declares it
    version: str
    entry_point: bool  # True when found through the ``lipro`` entry-point group


@dataclass(frozen=True)
class Registration:
    """One technology and the plugin that registered it."""

    technology: Technology
    origin: Origin


def _entry_points() -> Iterable[tuple[Any, str, str]]:
    """(entry point, distribution name, version) for every entry point of the group."""
    for ep in metadata.entry_points(group=GROUP):
        dist = getattr(ep, "dist", None)
        name = dist.metadata["Name"] if dist is not None else "?"
        yield ep, name, dist.version if dist is not None else "?"


def _core_version() -> str:
    try:
        return metadata.version("lipro")
    except metadata.PackageNotFoundError:
        return "?"


_origins: dict[str, Origin] = {}
_problems: dict[str, str] = {}


@functools.cache
def manager() -> pluggy.PluginManager:
    """The process-wide PluginManager with the core's and all installed plugins."""
    pm = pluggy.PluginManager(GROUP)
    pm.add_hookspecs(hookspecs)
    _origins.clear()
    _problems.clear()
    for name in DEFAULT_PLUGINS:
        pm.register(importlib.import_module(name), name=name)
        _origins[name] = Origin(name, "lipro", _core_version(), False)
    for ep, dist, version in _entry_points():
        if pm.has_plugin(ep.name) or ep.name in _problems:
            continue  # the same distribution found twice on sys.path
        try:
            plugin = ep.load()
        except Exception as exc:
            _problems[ep.name] = f"cannot import {ep.value} ({type(exc).__name__}: {exc})"
            continue
        try:
            pm.register(plugin, name=ep.name)
        except Exception as exc:  # pluggy refuses bad hook signatures and duplicates
            _problems[ep.name] = f"cannot register {ep.value} ({type(exc).__name__}: {exc})"
            continue
        _origins[ep.name] = Origin(ep.name, dist, version, True)
    return pm


def reset() -> None:
    """Forget the loaded plugins; the next call to ``manager()`` loads them again."""
    manager.cache_clear()


def problems() -> dict[str, str]:
    """Plugin name -> why it could not be loaded or its hooks failed."""
    manager()
    return dict(_problems)


def one_by_one(hook_name: str) -> list[tuple[str, Callable[..., list]]]:
    """(plugin name, caller) for each plugin implementing a hook, in pluggy's call order:
    each caller is pluggy's ``subset_hook_caller`` reaching that one plugin only."""
    pm = manager()
    hook = getattr(pm.hook, hook_name)
    if not hook.get_hookimpls():
        return []
    out = []
    for impl in reversed(hook.get_hookimpls()):
        if impl.hookwrapper or impl.wrapper:
            continue
        others = [p for p in pm.get_plugins() if p is not impl.plugin]
        out.append((impl.plugin_name, pm.subset_hook_caller(hook_name, others)))
    return out


def call_each(hook_name: str, **kwargs: Any) -> list[tuple[str, Any]]:
    """Call every plugin's implementation of a hook separately: [(plugin name, result)].

    Plugins are called in pluggy's order; one that raises is recorded in ``problems()``
    and skipped, so one broken plugin does not hide the others.
    """
    results = []
    for name, call in one_by_one(hook_name):
        try:
            answer = call(**kwargs)
        except Exception as exc:
            _problems[name] = f"{hook_name} failed ({type(exc).__name__}: {exc})"
            continue
        results.append((name, answer[0] if answer else None))
    return results


def chained(hook_name: str, key: str, value: Any, **kwargs: Any) -> Any:
    """``value`` passed through every plugin's implementation of a hook in pluggy's order,
    each getting the previous one's result as ``key`` (None leaves it)."""
    for _name, call in one_by_one(hook_name):
        answer = call(**{key: value}, **kwargs)
        if answer:
            value = answer[0]
    return value


def registrations() -> list[Registration]:
    """Every registered technology with its origin, in plugin order."""
    found: dict[str, Registration] = {}
    for plugin_name, batch in call_each("lipro_technologies"):
        for tech in batch or ():
            if tech.name in found:
                other = found[tech.name].origin.plugin
                raise LiproError(
                    f"two plugins register the technology {tech.name!r}: {other} and {plugin_name}"
                )
            found[tech.name] = Registration(tech, origin_of(plugin_name))
    return list(found.values())


def origin_of(plugin_name: str) -> Origin:
    """The Origin of a registered plugin, by its name in the manager."""
    manager()
    return _origins.get(plugin_name, Origin(plugin_name, "?", "?", False))


def technologies() -> dict[str, Technology]:
    """Every registered Technology by name."""
    return {r.technology.name: r.technology for r in registrations()}


def technology(name: str) -> Technology:
    """The Technology called ``name``, or a clear error listing the valid names."""
    techs = technologies()
    if name not in techs:
        broken = problems()
        if name in broken:
            raise LiproError(f"the plugin {name!r} is installed but broken: {broken[name]}")
        raise LiproError(
            f"unknown technology {name!r}; installed: {', '.join(sorted(techs)) or 'none'}"
        )
    return techs[name]


def sinks() -> dict[str, type[Sink]]:
    """Every registered Sink class by name (the first plugin to offer a name wins)."""
    found: dict[str, type[Sink]] = {}
    for _plugin, batch in call_each("lipro_sinks"):
        for sink in batch or ():
            found.setdefault(sink.name, sink)
    return found


def sink_origins() -> dict[str, Origin]:
    """Sink name -> Origin of the plugin that provides it."""
    found: dict[str, Origin] = {}
    for plugin_name, batch in call_each("lipro_sinks"):
        for sink in batch or ():
            found.setdefault(sink.name, origin_of(plugin_name))
    return found


def process_section(section: Any, technology: Technology, settings: Any) -> Any:
    """Pass a Section through every ``lipro_process_section`` implementation, in order.

    Technologies that plan from Sections call this for each layer.
    """
    return chained(
        "lipro_process_section", "section", section, technology=technology, settings=settings
    )


def process_layer(layer: Any, technology: Technology, settings: Any) -> Any:
    """Pass a LayerPlan through every ``lipro_process_layer`` implementation, in order
    (the runner calls it for every layer)."""
    return chained("lipro_process_layer", "layer", layer, technology=technology, settings=settings)


def has_hook(hook_name: str) -> bool:
    """Whether any plugin implements ``hook_name``."""
    return bool(getattr(manager().hook, hook_name).get_hookimpls())


def origin(plugin: object) -> tuple[str, str]:
    """(distribution name, version) a registered plugin comes from."""
    pm = manager()
    name = pm.get_name(plugin)
    if name is not None and name in _origins:
        o = _origins[name]
        return o.distribution, o.version
    return "lipro", _core_version()
