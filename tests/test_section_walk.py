"""The PolyTree walk and the fast path's checks: the same Section, validity and repeats as
the ring-by-ring forms they replace (docs/slicing.md, "What made it fast")."""

import gc

import numpy as np
import pytest
import shapely

from lipro_core.geometry.polygons import UNION, clip, signed_area, to_paths, to_rings
from lipro_core.section import DIFFERENCE, Section
from lipro_core.section.repair import _Walk, fast_section, repeats_vertex


def square(x0, y0, x1, y1, ccw=True):
    r = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], float)
    return r if ccw else r[::-1].copy()


def nested_tree(strict=True):
    """A 10 mm square with a 6 mm hole holding a 2 mm island, and a 1 mm square beside it."""
    rings = [square(0, 0, 10, 10), square(2, 2, 8, 8, ccw=False), square(4, 4, 6, 6)]
    rings.append(square(12, 0, 13, 1, ccw=False))  # inside out: the union turns it round
    return clip(to_paths(rings), [], UNION, tree=True, strict=strict)


def test_the_walk_orients_and_nests_every_ring_as_the_tree_says():
    tree = nested_tree()
    sec = _Walk(tree, 1.5, 7).section
    assert (sec.z, sec.index) == (1.5, 7)
    assert sec.depth == (0, 0, 1) and sec.parent == (-1, -1, 0)
    outer = [e.contour for e in sec.expolygons]
    assert [signed_area(c) for c in outer] == [100.0, 1.0, 4.0]
    (hole,) = sec.expolygons[0].holes
    assert signed_area(hole) == -36.0 and sec.expolygons[1].holes == ()
    # each ring is Clipper's own contour, turned round only where its orientation is wrong
    contours = [tree.Childs[0].Contour, tree.Childs[0].Childs[0].Contour]
    for got, path, ccw in zip([outer[0], hole], contours, [True, False], strict=True):
        (want,) = to_rings([path])
        if (signed_area(want) > 0) != ccw:
            want = want[::-1]
        np.testing.assert_array_equal(got, want)
    assert sec.area == pytest.approx(100 - 36 + 4 + 1)


def test_validity_read_from_wkb_is_shapelys_validity_of_the_section():
    valid = _Walk(nested_tree(), 0.0, 0)
    assert valid.valid() is True and shapely.is_valid(valid.section.to_shapely())
    # a diamond hole touching both sides of its square cuts the part in two: invalid
    diamond = np.array([[0, 2], [2, 1], [4, 2], [2, 3]], float)
    cut_in_two = clip(
        to_paths([square(0, 0, 4, 4)]), to_paths([diamond]), DIFFERENCE, tree=True, strict=False
    )
    walk = _Walk(cut_in_two, 0.0, 0)
    assert [(len(e.contour), len(e.holes)) for e in walk.section.expolygons] == [(4, 1)]
    assert walk.valid() is False and not shapely.is_valid(walk.section.to_shapely())
    assert walk.repeats() is False
    # without StrictlySimple, a triangle on a notch's tip comes back as one ring through
    # the tip twice: it touches itself (invalid) and repeats a vertex
    notch = np.array([[0, 0], [4, 0], [4, 4], [2, 2], [0, 4]], float)
    tip = np.array([[2, 2], [3, 5], [1, 5]], float)
    once = clip(to_paths([notch, tip]), [], UNION, tree=True, strict=False)
    walk = _Walk(once, 0.0, 0)
    assert [len(e.contour) for e in walk.section.expolygons] == [8]
    assert walk.valid() is False and not shapely.is_valid(walk.section.to_shapely())
    assert walk.repeats() is True and repeats_vertex(walk.section)
    assert _Walk(None, 0.0, 0).valid() is True and _Walk(None, 0.0, 0).repeats() is False


def test_repeated_vertices_are_found_in_any_ring_and_only_when_equal():
    a, b = square(0, 0, 1, 1), square(3, 0, 4, 1)
    assert not repeats_vertex(Section.from_rings([a, b], 0.0))
    near = Section.from_rings([a, square(1 + 1e-6, 1, 2, 2)], 0.0)  # 1 nm apart: not equal
    assert len(near.expolygons) == 2 and not repeats_vertex(near)
    shared = fast_section(to_paths([a, square(1, 1, 2, 2)]), [], UNION, 0.0, 0)
    assert len(shared.expolygons) == 2 and repeats_vertex(shared)  # (1, 1) in both


def test_a_walked_tree_leaves_no_reference_cycles_to_the_collector():
    subject, hole = (
        to_paths([square(0, 0, 10, 10), square(20, 0, 30, 10)]),
        to_paths([square(2, 2, 8, 8)]),
    )
    gc.collect()
    gc.disable()
    try:
        for _ in range(20):
            sec = fast_section(subject, hole, DIFFERENCE, 0.0, 0)
        found = gc.collect()
    finally:
        gc.enable()
    assert found == 0
    assert sec.area == pytest.approx(100 - 36 + 100) and len(sec.expolygons) == 2
