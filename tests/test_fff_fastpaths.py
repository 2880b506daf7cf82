"""The fast paths of infill, skins and ordering give what the plain computations give."""

import numpy as np
import pytest
import shapely
from lipro_fff.clip import Region, intersect_all, to_region
from lipro_fff.infill import fill
from lipro_fff.ordering import SMALL, nearest_order
from lipro_fff.planner import part_geometry
from lipro_fff.skins import Window, classify
from test_fff_gcode import _greedy


def square(x0, y0, a):
    return np.array([[x0, y0], [x0 + a, y0], [x0 + a, y0 + a], [x0, y0 + a]], float)


def test_window_value_does_not_depend_on_which_steps_asked():
    regions = [to_region([square(10 + i % 3, 10 + i % 2, 20 - i % 4)]) for i in range(30)]
    every, sometimes = Window(), Window()
    for r in regions[:7]:
        every.push(r)
        sometimes.push(r)
    for k in range(7, 30):
        want = every.value()
        assert want.area == pytest.approx(intersect_all(regions[k - 7 : k]).area)
        if k % 5 == 0:
            assert sometimes.value() == want  # the same Booleans in the same order
        for w in (every, sometimes):
            w.pop()
            w.push(regions[k])
    assert sometimes.value() == every.value()
    with pytest.raises(IndexError):
        Window().pop()


def test_window_covers_only_when_every_region_does():
    big, small = to_region([square(0, 0, 30)]), to_region([square(5, 5, 10)])
    win = Window()
    for r in (big, big, to_region([square(2, 2, 20)])):
        win.push(r)
    assert win.covers(small) and win.covers(to_region([square(2, 2, 20)]))
    assert not win.covers(to_region([square(1, 1, 20)]))
    win.push([])  # beyond the part: nothing is covered
    assert not win.covers(small)
    assert not Window().covers(small) and not win.covers([])


def test_window_parts_are_the_islands_kept_while_in_the_window():
    two = to_region([square(0, 0, 10), square(20, 0, 5), square(2, 2, 4)[::-1]])
    other = to_region([square(0, 0, 30)])
    win = Window()
    win.push(two)
    win.push(other)
    parts = win.parts(two)
    assert [p.equals(q) for p, q in zip(parts, part_geometry(two), strict=True)] == [True, True]
    assert win.parts(two)[0] is parts[0]  # built once
    win.pop()  # out of the window: the Region itself still keeps the polygons of its rings
    assert win.parts(two)[0] is parts[0] and two.polygons()[0] is parts[0]
    same = type(two)(two)  # another Region with the same rings builds its own
    assert same.polygons()[0] is not parts[0] and same.polygons()[0].equals(parts[0])


@pytest.mark.parametrize("x0", [5.0, 25.0])
def test_classify_with_a_window_equals_classify_with_its_value(x0):
    block = to_region([square(0, 0, 40)])
    ledge = to_region([square(0, 0, 30)])
    win = Window()
    for r in (block, block, block, ledge):
        win.push(r)
    fill_region = to_region([square(x0, 5, 10)])
    got = classify(fill_region, win, ledge, block, radius=0.2)
    assert got == classify(fill_region, win.value(), ledge, block, radius=0.2)
    assert bool(got["top_skin"]) == (x0 > 20)


def test_polygons_of_islands_and_holes():
    outer, hole, island = square(0, 0, 30), square(5, 5, 20)[::-1], square(10, 10, 5)
    for rings in ([outer], [outer, hole], [outer, hole, island], [square(50, 0, 5), outer]):
        region = to_region(rings)
        polys = region.polygons()
        assert all(shapely.is_valid(polys))
        assert shapely.area(polys).sum() == pytest.approx(region.area)
    assert len(Region().polygons()) == 0


def test_short_infill_lines_are_dropped_by_their_length():
    region = to_region([np.array([[0, 0], [20, 0], [20, 1.2], [10, 12], [0, 1.2]], float)])
    lines = fill(region, 0.8, 30.0)
    for m in (0.5, 3.0, 12.0):
        long = [p for p in lines if np.linalg.norm(np.diff(p, axis=0), axis=1).sum() >= m]
        got = fill(region, 0.8, 30.0, min_length=m)
        assert len(got) == len(long) and all(
            np.array_equal(a, b) for a, b in zip(got, long, strict=True)
        )


@pytest.mark.parametrize("n", range(1, SMALL + 2))
def test_small_tours_match_the_plain_greedy_tour_ties_included(n):
    rng = np.random.default_rng(n)
    for _ in range(30):
        starts = rng.integers(0, 3, size=(n, 2)).astype(float)  # many equal distances
        ends = rng.integers(0, 3, size=(n, 2)).astype(float)
        pos = tuple(rng.integers(0, 3, size=2).astype(float))
        assert nearest_order(starts, None, pos) == _greedy(starts, None, pos)
        assert nearest_order(starts, ends, pos) == _greedy(starts, ends, pos)
