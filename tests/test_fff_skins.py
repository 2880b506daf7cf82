"""Top and bottom skins on a box and above a step, through the real Slicer and plan()."""

import numpy as np
import pytest
from meshes import box

from lipro_core import plugins, profiles
from lipro_core.model import Component, Model

SOLID = {"top_skin", "bottom_skin", "solid_infill"}


@pytest.fixture(scope="module")
def fff():
    return plugins.technology("fff")


def kinds(plan):
    return {p.kind for p in plan.paths}


def test_skins_on_exactly_the_first_and_last_layers_of_a_box(fff):
    s = profiles.resolve(fff, overrides=["top_layers=4", "bottom_layers=3", "perimeters=2"])
    model = Model((Component(box(100, 100, 0, 120, 120, 20)),))
    plans = list(fff.start(model, s).plan())
    assert len(plans) == 100
    solid = [p.index for p in plans if kinds(p) & SOLID]
    assert solid == [0, 1, 2, 96, 97, 98, 99]
    assert "bottom_skin" in kinds(plans[0]) and "top_skin" in kinds(plans[99])
    assert kinds(plans[1]) & SOLID == {"solid_infill"}
    assert kinds(plans[50]) & SOLID == set() and "infill" in kinds(plans[50])
    assert all("infill" not in kinds(plans[k]) for k in solid)


def test_skin_above_a_step(fff):
    s = profiles.resolve(fff, overrides=["top_layers=3", "bottom_layers=2", "perimeters=2"])
    lower = Component(box(100, 100, 0, 120, 120, 10))
    upper = Component(box(100, 100, 10, 110, 120, 20))
    plans = {p.index: p for p in fff.start(Model((lower, upper)), s).plan(range(44, 53))}
    assert [k for k in range(44, 53) if kinds(plans[k]) & SOLID] == [47, 48, 49]
    ledge = [p for p in plans[49].paths if p.kind == "top_skin"]
    assert ledge
    pts = np.concatenate([p.points for p in ledge])
    assert pts[:, 0].min() >= 110 - 0.1 and pts[:, 0].max() <= 120
    # the layer on top of the step rests on the lower box: no bottom skin there
    assert not kinds(plans[50]) & SOLID
