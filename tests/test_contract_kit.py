"""The contract kit catches broken technologies: each flaw fails exactly the check meant for it."""

from __future__ import annotations

import re

import lipro_core.testing  # noqa: F401 - imported here, numpy stays loaded across pytester runs

pytest_plugins = ["pytester"]

BROKEN = """
import itertools
from dataclasses import replace

import numpy as np
import pytest

from lipro_core.hookspecs import hookimpl
from lipro_core.settings import Schema, Setting
from lipro_core.testing import HookSet, TechnologyContract, installed
from lipro_core.testing.box import BoxTechnology
from lipro_core.testing.helpers import RecordingSink


class Eager(BoxTechnology):
    name = "eager"

    def plan(self, job, layers=None):
        yield from list(super().plan(job, layers))


class Swapped(BoxTechnology):
    name = "swapped"

    def plan(self, job, layers=None):
        held = None
        for layer in super().plan(job, layers):
            if layer.index == 3:
                held = layer
                continue
            yield layer
            if held is not None:
                yield held
                held = None


class Noisy(BoxTechnology):
    name = "noisy"
    runs = itertools.count()

    def plan(self, job, layers=None):
        run = next(self.runs)
        for layer in super().plan(job, layers):
            yield replace(layer, gcode=(*layer.gcode, f"; run {run}"))


class Wandering(BoxTechnology):
    name = "wandering"

    def plan(self, job, layers=None):
        for layer in super().plan(job, layers):
            p = layer.paths[0]
            yield replace(layer, paths=(replace(p, points=p.points + [1000.0, 0.0]),))


class Undocumented(BoxTechnology):
    name = "undocumented"
    settings = BoxTechnology.settings + [Setting("flow", "float", 1.0, "", "", 0.1, 2.0)]


def plugin_for(tech):
    return HookSet(
        lipro_technologies=hookimpl(lambda: [tech()]),
        lipro_sinks=hookimpl(lambda: [RecordingSink]),
    )


def contract(tech):
    class Contract(TechnologyContract):
        technology_name = tech.name

        @pytest.fixture(autouse=True)
        def _installed(self):
            with installed(plugin_for(tech), tech.name, "broken", "0"):
                yield

    return Contract


TestEager = contract(Eager)
TestSwapped = contract(Swapped)
TestNoisy = contract(Noisy)
TestWandering = contract(Wandering)
TestUndocumented = contract(Undocumented)
"""


def test_each_flaw_fails_its_own_check(pytester):
    pytester.makepyfile(test_broken=BROKEN)
    result = pytester.runpytest_inprocess("-q", "-rf", "-p", "no:cacheprovider")
    failed = set(re.findall(r"^FAILED test_broken\.py::(\w+)::(\w+)", result.stdout.str(), re.M))
    assert failed == {
        ("TestEager", "test_plan_is_lazy"),
        ("TestSwapped", "test_layers_come_in_order"),
        ("TestSwapped", "test_one_slicer_per_run"),  # the runner refuses its run
        ("TestNoisy", "test_output_is_deterministic"),
        ("TestWandering", "test_everything_is_inside_the_build_volume"),
        ("TestUndocumented", "test_schema_is_valid"),
    }
    result.assert_outcomes(failed=6, passed=5 * 15 - 6)


THICK = """
import pytest

from lipro_core.hookspecs import hookimpl
from lipro_core.testing import HookSet, TechnologyContract, installed
from lipro_core.testing.box import BoxTechnology
from lipro_core.testing.helpers import RecordingSink


class Thick(BoxTechnology):
    name = "thick"
    settings = BoxTechnology.settings + [
        BoxTechnology.settings.tuned("layer_height", default=3.0, maximum=5.0)
    ]


class TestThick(TechnologyContract):
    technology_name = "thick"

    @pytest.fixture(autouse=True)
    def _installed(self):
        plugin = HookSet(
            lipro_technologies=hookimpl(lambda: [Thick()]),
            lipro_sinks=hookimpl(lambda: [RecordingSink]),
        )
        with installed(plugin, "thick", "thick", "0"):
            yield


class TestThickWithOverrides(TestThick):
    overrides = ("layer_height=1",)
"""


def test_a_thin_model_fails_saying_what_and_why(pytester):
    """A 3 mm default layer height on the kit's 4 mm cube: each check that needs layers says
    expected, got and the likely cause, not a bare assert or StopIteration; the overrides the
    message suggests make the same contract pass."""
    pytester.makepyfile(test_thick=THICK)
    result = pytester.runpytest_inprocess("-q", "-rf", "-p", "no:cacheprovider")
    text = result.stdout.str()
    failed = set(re.findall(r"^FAILED test_thick\.py::(\w+)::(\w+)", text, re.M))
    assert failed == {
        ("TestThick", "test_layers_come_in_order"),
        ("TestThick", "test_closing_the_plan_stops_it"),
        ("TestThick", "test_runner_stops_the_planner_on_a_fault"),
    }
    assert "StopIteration" not in text
    why = (
        "expected at least 3 layers, got 2: the kit's model (10 × 10 × 4 mm) gives only 2 "
        "layers at layer_height=3.0; likely cause: the default layer height of the technology "
        "or profile is larger than the model; set `model_size` or `overrides` on the contract "
        "class"
    )
    assert text.count(why) >= 3
    result.assert_outcomes(failed=3, passed=2 * 15 - 3)  # the overrides make it pass
