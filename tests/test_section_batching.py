"""combine() batches runs of operations into one Clipper call: exactly Algorithm 1 still.

The reference applies Algorithm 1 literally, one component at a time, with shapely:
each component is first read with the non-zero rule on its own (``Section.from_rings``).
"""

import numpy as np
import pytest
import shapely

from lipro_core.geometry.polygons import clip, to_paths
from lipro_core.section import (
    DIFFERENCE,
    INTERSECTION,
    UNION,
    Section,
    combine,
)
from lipro_core.section.repair import fast_section, repeats_vertex, tree_section


def square(x0, y0, x1, y1, ccw=True):
    r = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], float)
    return r if ccw else r[::-1].copy()


def bowtie(cx, cy, r):
    """A self-crossing ring: one lobe wound +1, the other -1."""
    return np.array([[cx - r, cy - r], [cx + r, cy + r], [cx + r, cy - r], [cx - r, cy + r]])


def reference(cuts):
    """Algorithm 1 step by step: Q := Q op NZ(component)."""
    q = None
    for rings, op in cuts:
        c = Section.from_rings(rings, 0.0).to_shapely()
        if q is None:
            q = c
        elif op == UNION:
            q = q.union(c)
        elif op == DIFFERENCE:
            q = q.difference(c)
        else:
            q = q.intersection(c)
    return q


def check(cuts):
    got = combine(cuts, 0.0)
    want = reference(cuts)
    assert shapely.is_valid(got.to_shapely())
    assert got.area == pytest.approx(want.area, abs=1e-6)
    assert shapely.symmetric_difference(got.to_shapely(), want).area == pytest.approx(0, abs=1e-6)
    return got


def test_inside_out_component_is_not_cancelled_by_a_union_partner():
    # summing winding numbers would give 1 + (-1) = 0 in the overlap [1, 2]^2
    got = check([([square(0, 0, 2, 2)], UNION), ([square(1, 1, 3, 3, ccw=False)], UNION)])
    assert got.area == pytest.approx(7.0)
    assert len(got.expolygons) == 1 and got.expolygons[0].holes == ()


def test_same_square_twice_with_opposite_orientations_is_the_square():
    got = check([([square(0, 0, 2, 2)], UNION), ([square(0, 0, 2, 2, ccw=False)], UNION)])
    assert got.area == pytest.approx(4.0)


def test_self_crossing_component_in_a_union_run():
    # the bowtie's -1 lobe lies on the other square: the naive sum would open a hole there
    cuts = [
        ([square(-3, -3, 0, 3)], UNION),
        ([bowtie(0, 0, 2)], UNION),
        ([square(10, 10, 11, 11)], UNION),
    ]
    got = check(cuts)
    assert got.area == pytest.approx(18 + 4 + 1)  # 3x6 square, the bowtie's right lobe, 1x1


def test_double_wound_component_then_inside_out_one():
    # winding 2 (two copies) plus winding -1 elsewhere, overlapping a third component
    twice = [square(0, 0, 4, 4), square(0, 0, 4, 4)]
    cuts = [(twice, UNION), ([square(2, 2, 6, 6, ccw=False)], UNION), ([square(5, 0, 6, 1)], UNION)]
    got = check(cuts)
    assert got.area == pytest.approx(16 + 16 - 4 + 1)


def test_difference_run_with_an_inside_out_tool():
    cuts = [
        ([square(0, 0, 10, 10)], UNION),
        ([square(1, 1, 3, 3, ccw=False)], DIFFERENCE),
        ([square(2, 2, 4, 4)], DIFFERENCE),
    ]
    got = check(cuts)
    assert got.area == pytest.approx(100 - 7)
    assert len(got.expolygons) == 1 and len(got.expolygons[0].holes) == 1


def test_union_after_a_difference_refills_the_hole_and_intersections_chain():
    cuts = [
        ([square(0, 0, 10, 10)], UNION),
        ([square(2, 2, 8, 8)], DIFFERENCE),
        ([square(4, 4, 6, 6, ccw=False)], UNION),  # an island in the hole, inside out
        ([bowtie(5, 5, 1)], UNION),
        ([square(1, 1, 9, 9)], INTERSECTION),
        ([square(0.5, 0.5, 9.5, 9.5)], INTERSECTION),
    ]
    got = check(cuts)
    assert max(got.depth) == 1  # the island sits in the hole


def test_random_component_stacks_match_algorithm_1():
    rng = np.random.default_rng(7)
    for _ in range(60):
        cuts = []
        for k in range(int(rng.integers(1, 7))):
            rings = []
            for _ in range(int(rng.integers(1, 3))):
                x0, y0 = rng.uniform(0, 8, 2)
                w, h = rng.uniform(0.5, 5, 2)
                if rng.random() < 0.25:
                    rings.append(bowtie(x0, y0, w / 2))
                else:
                    rings.append(square(x0, y0, x0 + w, y0 + h, ccw=rng.random() < 0.7))
            op = UNION if k == 0 else int(rng.choice([UNION, UNION, DIFFERENCE, INTERSECTION]))
            cuts.append((rings, op))
        check(cuts)


def test_empty_components_and_empty_results():
    assert combine([], 0.0).is_empty
    assert combine([([], UNION), ([square(0, 0, 1, 1)], DIFFERENCE)], 0.0).is_empty
    got = combine([([], UNION), ([square(0, 0, 1, 1)], UNION), ([], INTERSECTION)], 0.0)
    assert got.is_empty
    got = combine([([square(0, 0, 1, 1)], UNION), ([], UNION), ([], DIFFERENCE)], 0.0)
    assert got.area == pytest.approx(1.0)


def test_fast_last_step_equals_the_strictly_simple_one_without_touching_vertices():
    subject = to_paths([square(0, 0, 4, 4), square(3, 1, 6, 2), square(10, 0, 11, 1)])
    hole = to_paths([square(1, 1, 2, 3)])
    fast = fast_section(subject, hole, DIFFERENCE, 0.0, 0)
    strict = tree_section(clip(subject, hole, DIFFERENCE, tree=True), 0.0, 0)
    assert not repeats_vertex(fast)
    assert fast.area == pytest.approx(strict.area) == pytest.approx(16 + 2 - 2 + 1)
    assert (fast.depth, fast.parent) == (strict.depth, strict.parent)
    for a, b in zip(fast.expolygons, strict.expolygons, strict=True):
        assert {tuple(p) for p in a.contour} == {tuple(p) for p in b.contour}
        assert len(a.holes) == len(b.holes)


def test_corner_touching_parts_take_the_strictly_simple_path():
    # two squares meeting at (1, 1) repeat a vertex: the StrictlySimple result is used
    subject = to_paths([square(0, 0, 1, 1), square(1, 1, 2, 2)])
    got = fast_section(subject, [], UNION, 0.0, 0)
    assert got.area == pytest.approx(2.0)
    assert shapely.is_valid(got.to_shapely())
    assert repeats_vertex(got)  # two valid pieces sharing the corner point
    assert len(got.expolygons) == 2


def test_only_components_that_may_wind_otherwise_than_once_are_normalised(monkeypatch):
    import lipro_core.section.booleans as section

    seen = []
    real = section._normalised
    monkeypatch.setattr(section, "_normalised", lambda p: seen.append(len(p)) or real(p))
    plain = [([square(i, 0, i + 2, 2)], UNION) for i in range(5)]  # one simple CCW ring each
    check(plain)
    assert seen == []
    odd = [
        ([square(0, 0, 2, 2, ccw=False)], UNION),  # inside out
        ([bowtie(5, 5, 1)], UNION),  # self-crossing
        ([square(0, 0, 4, 4), square(1, 1, 3, 3, ccw=False)], UNION),  # a ring with a hole
    ]
    check(plain + odd)
    assert seen == [1, 1, 2]
