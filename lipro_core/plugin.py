"""The plugin author's namespace: everything a LIPRO plugin needs, from one module.

Every built-in plugin (fff, dlp, sim) and the example ``lipro-hello`` import their LIPRO
names from here, explicitly::

    from lipro_core.plugin import Job, LayerPlan, Path, Technology, hookimpl

See docs/plugin-guide.md. The names and their modules are the contract of
docs/architecture.md; a plugin that needs another technology gets it at run time with
``technology("fff")``.
"""

from __future__ import annotations

from lipro_core.checks import ABSENT
from lipro_core.errors import Cancelled, LiproError, MachineError, ModelError, SettingsError
from lipro_core.hookspecs import hookimpl
from lipro_core.job import Job
from lipro_core.lifeline import die_with_parent, end_child, worker_command
from lipro_core.machine import MACHINE, machine_schema, machine_setting, with_machine_settings
from lipro_core.overhangs import Island, islands, overhang_distance, overhang_layers, overhangs
from lipro_core.plugins import has_hook, process_section, technology
from lipro_core.section import ExPolygon, Section
from lipro_core.settings import Schema, Setting, Settings
from lipro_core.slicing import Layers, Slicer, Zone
from lipro_core.technology import Sink, Technology, Totals
from lipro_core.templates import render
from lipro_core.toolpath import LayerPlan, Path

__all__ = [
    "ABSENT",
    "MACHINE",
    "Cancelled",
    "ExPolygon",
    "Island",
    "Job",
    "LayerPlan",
    "Layers",
    "LiproError",
    "MachineError",
    "ModelError",
    "Path",
    "Schema",
    "Section",
    "Setting",
    "Settings",
    "SettingsError",
    "Sink",
    "Slicer",
    "Technology",
    "Totals",
    "Zone",
    "die_with_parent",
    "end_child",
    "has_hook",
    "hookimpl",
    "islands",
    "machine_schema",
    "machine_setting",
    "overhang_distance",
    "overhang_layers",
    "overhangs",
    "process_section",
    "render",
    "technology",
    "with_machine_settings",
    "worker_command",
]
