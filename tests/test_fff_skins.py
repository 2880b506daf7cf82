"""Top and bottom skins on a box and above a step, through the real Slicer and plan()."""

from pathlib import Path

import numpy as np
import pytest
from lipro_fff.clip import Region, intersect_all, to_region
from lipro_fff.planner import layer_features
from lipro_fff.skins import Window, classify, small_to_solid, sparse_width
from meshes import box, loft, ngon

from lipro_core import model as model_mod
from lipro_core import plugins, profiles
from lipro_core.job import LayerStore
from lipro_core.model import Component, Model
from lipro_core.placement import place

WORM_GEAR = Path(__file__).resolve().parent.parent / "examples" / "worm_gear.p3d"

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


def test_sparse_islands_below_the_area_are_solid():
    """solid_infill_below_area: a 6 x 6 mm sparse island (36 mm²) goes solid at 70 mm², a
    10 x 10 one (100 mm²) stays sparse; solid areas are kept."""
    six, ten = ngon(6 / 2**0.5, 4, (50, 50), 45), ngon(10 / 2**0.5, 4, (70, 50), 45)
    small, big, fill = to_region([six]), to_region([ten]), to_region([six, ten])
    out = small_to_solid({"infill": fill, "solid_infill": Region(), "top_skin": Region()}, 70.0)
    assert out["infill"].area == pytest.approx(big.area) and out["top_skin"] == []
    assert out["solid_infill"].area == pytest.approx(small.area)
    assert small_to_solid(out, 0.0) is out
    regions = classify(fill, None, None, None, 0.2, 70.0)
    assert (regions["infill"].area, regions["solid_infill"].area) == pytest.approx((100, 36))


def test_a_sloped_wall_is_solid_where_its_neighbours_have_perimeters(fff, monkeypatch):
    """ensure_vertical_shell_thickness on a frustum whose radius shrinks 0.3 mm a layer (a
    wall 34° from the horizontal), layer 10 (cut at z 2.1: r 12.85, fill radius
    12.85 - 1.401 = 11.45 mm). Against the sections of the layers in reach its fill is covered:
    sparse. Against their interiors (inside the innermost perimeter's centre line, 1.039 mm in)
    layer 14's (cut at 2.9: r 11.65, interior 10.61) leaves a solid ring of
    π(11.45² - 10.61²) = 58.2 mm²."""
    from lipro_fff import planner, skins, zones

    seen = []
    monkeypatch.setattr(zones, "classify", lambda *a: seen.append(skins.classify(*a)) or seen[-1])
    base = ["solid_infill_below_area=0", "top_layers=4", "bottom_layers=3", "perimeters=3"]
    cone = loft([ngon(16, 256, (110, 110)), ngon(10, 256, (110, 110))], [0, 4])
    model = Model((Component(cone),))
    for flag in ("0", "1"):
        s = profiles.resolve(fff, overrides=[*base, f"ensure_vertical_shell_thickness={flag}"])
        ((_, _, work),) = planner.layer_features(fff.start(model, s).slicer, s, range(10, 11), fff)
        assert {k for k, *_ in work.lines} == (
            {"infill", "solid_infill"} if flag == "1" else {"infill"}
        )
    off, on = ({k: r.area for k, r in out.items()} for out in seen[:2])
    assert off == pytest.approx(
        {"infill": 411.59, "solid_infill": 0, "top_skin": 0, "bottom_skin": 0}, abs=0.01
    )
    assert on["solid_infill"] == pytest.approx(58.2, rel=0.01)
    assert on["infill"] + on["solid_infill"] == pytest.approx(off["infill"])


def _rect(x0, y0, x1, y1):
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], float)


def test_a_covered_strip_too_narrow_for_sparse_infill_is_solid():
    """A 20 mm fill strip whose two 0.25 mm edges are uncovered (slivers, each under a
    bead): its covered middle, 1.1 mm wide, is under 3/4 of a 20 % line distance
    (0.75 · 0.407 · 5 = 1.526 mm), so the whole strip is solid; 2.5 mm wide, it stays sparse
    and the slivers are dropped."""
    radius = 0.2035
    sparse = sparse_width({"infill_density": 20.0}, 2 * radius)
    assert sparse == pytest.approx(1.52625)
    assert sparse_width({"infill_density": 100.0}, 0.407) == 0.0
    for width, kind in ((1.6, "solid_infill"), (3.0, "infill")):
        fill = to_region([_rect(0, 0, 20, width)])
        covered = to_region([_rect(0, 0.25, 20, width - 0.25)])
        out = classify(fill, covered, None, None, radius, 0.0, sparse)
        assert out[kind].area == pytest.approx(20 * width)
        assert sum(r.area for r in out.values()) == pytest.approx(20 * width)
    narrow = classify(fill := to_region([_rect(0, 0, 20, 1.6)]), covered, None, None, radius)
    assert narrow["infill"].area == pytest.approx(32.0)  # without sparse_width: sparse


def test_a_component_with_its_own_skin_counts_compares_interiors(fff, monkeypatch):
    """The frustum of the sloped-wall test with the job at top_layers=1 and its one component
    asking top_layers=4: layer 10's fill gets the same 58.2 mm² solid ring from layer 14's
    interior as the job-wide rule gives (compared with sections it would be all sparse)."""
    from lipro_fff import planner, skins, zones

    seen = []
    monkeypatch.setattr(zones, "classify", lambda *a: seen.append(skins.classify(*a)) or seen[-1])
    base = ["solid_infill_below_area=0", "top_layers=1", "bottom_layers=3", "perimeters=3"]
    cone = loft([ngon(16, 256, (110, 110)), ngon(10, 256, (110, 110))], [0, 4])
    model = Model((Component(cone, settings={"top_layers": 4}),))
    for flag in ("0", "1"):
        s = profiles.resolve(fff, overrides=[*base, f"ensure_vertical_shell_thickness={flag}"])
        planner.layer_features(fff.start(model, s).slicer, s, range(10, 11), fff).__next__()
    off, on = ({k: r.area for k, r in out.items()} for out in seen)
    assert off["solid_infill"] == 0 and off["infill"] == pytest.approx(411.59, abs=0.01)
    assert on["solid_infill"] == pytest.approx(58.2, rel=0.01)


def same_features(a, b) -> None:
    """Two layers' features with the very same vertices, in the same order."""
    assert [d for d, _ in a.rings] == [d for d, _ in b.rings] and len(a.rings) > 0
    for (_, p), (_, q) in zip(a.rings, b.rings, strict=True):
        np.testing.assert_array_equal(p, q)
    assert [q[0] for q in a.lines] == [q[0] for q in b.lines]
    for x, y in zip(a.lines, b.lines, strict=True):
        np.testing.assert_array_equal(x[1], y[1])
        assert x[2:] == y[2:]


def test_a_window_slid_up_is_a_fresh_window_on_the_helical_worm_gear():
    """A preview's ``layer(k + 1)`` goes on from the Window ``layer(k)`` left; its skins
    are those of the file, whose Window was filled at layer 0 (or a worker's first layer).
    The worm gear's twisted teeth make the intersection's vertices hang on how its
    Booleans are grouped: layers 70, 94 and 95 differed when a Window's grouping hung on
    where it was filled (the same areas, other vertices)."""
    sim = plugins.technology("sim")
    settings = profiles.resolve(sim)
    job = sim.start(place(model_mod.load(WORM_GEAR), sim.build_volume(settings)), settings)
    kept = LayerStore()
    works = layer_features(job.slicer, settings, range(60, 101), kept=kept)
    slid = {k: work for k, _, work in works}
    assert ("window", True) in kept
    for k in (60, 61, 70, 80, 94, 95, 100):
        ((_, _, fresh),) = layer_features(job.slicer, settings, range(k, k + 1))
        same_features(slid[k], fresh)
    assert {q[0] for q in slid[70].lines} >= {"infill", "solid_infill"}


def square(x0, y0, a):
    return np.array([[x0, y0], [x0 + a, y0], [x0 + a, y0 + a], [x0, y0 + a]], float)


def test_a_window_moved_down_keeps_what_it_built_of_the_regions_it_holds_again(monkeypatch):
    """A preview's slider moved down: the Window holds the layers one lower, keeps the
    shapes and folds of those it held, and gives a fresh Window's value (the same Booleans)."""
    from lipro_fff import skins

    calls = []
    real = skins.boolean
    monkeypatch.setattr(skins, "boolean", lambda *a: calls.append(1) or real(*a))
    regions = [to_region([square(i, i % 3, 20)]) for i in range(30)]  # each window its own
    win = Window(7, first=12)
    for r in regions[12:19]:
        win.push(r)
    before, parts = win.value(), win.parts(regions[14])
    assert len(calls) == 6  # 13 down to 12, 14 up to 18, the two
    win.refill(11, regions[11:18])
    assert win.value() is not None and len(calls) == 8  # 12 down to 11, and the two
    assert len(win) == 7 and win.parts(regions[14])[0] is parts[0]  # kept, not built again
    assert set(win._shapes) == {id(r) for r in regions[14:15]}  # none of the one dropped
    fresh = Window(7, first=11)
    for r in regions[11:18]:
        fresh.push(r)
    assert win.value() == fresh.value() and win.value() != before
    win.refill(20, regions[20:27])  # far away: nothing kept
    assert not win._shapes and win.value() == intersect_all(regions[20:27])
