"""xsect / modify / Section: Algorithm 1 with exact polygonal answers."""

import math

import meshes as M
import numpy as np
import pytest
from shapely.geometry import Polygon

import lipro_core
from lipro_core.errors import ModelError
from lipro_core.section import (
    DIFFERENCE,
    INTERSECTION,
    UNION,
    ExPolygon,
    Section,
    modify,
    signed_area,
    xsect,
)


def _check_orientation(sec: Section) -> None:
    for e in sec.expolygons:
        assert signed_area(e.contour) > 0
        assert all(signed_area(h) < 0 for h in e.holes)


def test_reexported_from_lipro_core():
    assert lipro_core.xsect is xsect and lipro_core.modify is modify
    assert lipro_core.dissect is lipro_core.section.dissect


def test_cube_section():
    s = xsect([M.box(0, 0, 0, 2, 3, 1)], [UNION], 0.5, index=7)
    assert (s.z, s.index) == (0.5, 7)
    assert s.area == pytest.approx(6.0)
    assert np.allclose(s.bounds, [[0, 0], [2, 3]])
    assert len(s.expolygons) == 1 and s.expolygons[0].holes == ()
    assert s.depth == (0,) and s.parent == (-1,)
    assert not s.is_empty
    _check_orientation(s)


def test_empty_section():
    s = xsect([M.box(0, 0, 0, 1, 1, 1)], [UNION], 5.0)
    assert s.is_empty and s.area == 0.0 and s.expolygons == ()
    assert s.to_shapely().is_empty


def test_cylinder_minus_coaxial_cylinder_has_one_hole():
    outer, inner = M.cylinder(10, 5, n=48), M.cylinder(6, 7, n=48, z0=-1)
    s = xsect([outer, inner], [UNION, DIFFERENCE], 2.5)
    assert s.area == pytest.approx(M.ngon_area(10, 48) - M.ngon_area(6, 48), rel=1e-6)
    (e,) = s.expolygons
    assert len(e.holes) == 1
    _check_orientation(s)


def test_two_overlapping_boxes_union():
    s = xsect([M.box(0, 0, 0, 2, 2, 1), M.box(1, 1, 0, 3, 3, 1)], [UNION, UNION], 0.5)
    assert s.area == pytest.approx(7.0)
    assert len(s.expolygons) == 1 and len(s.expolygons[0].contour) == 8


def test_order_of_operations_matters():
    box = M.box(-5, -5, 0, 5, 5, 2)
    big, small = M.cylinder(3, 2, n=32), M.cylinder(1, 2, n=32)
    hole = M.ngon_area(3, 32)
    s1 = xsect([box, big, small], [UNION, DIFFERENCE, UNION], 1.0)
    assert s1.area == pytest.approx(100 - hole + M.ngon_area(1, 32), rel=1e-6)
    assert s1.depth == (0, 1)  # the small cylinder is an island in the hole
    s2 = xsect([box, small, big], [UNION, UNION, DIFFERENCE], 1.0)
    assert s2.area == pytest.approx(100 - hole, rel=1e-6)
    assert s2.depth == (0,)


def test_intersection_op():
    s = xsect([M.box(0, 0, 0, 4, 4, 1), M.box(2, 1, 0, 6, 3, 1)], [UNION, INTERSECTION], 0.5)
    assert s.area == pytest.approx(4.0)
    missing = xsect([M.box(0, 0, 0, 4, 4, 1), M.box(2, 1, 5, 6, 3, 6)], [1, 2], 0.5)
    assert missing.is_empty


def _star_ring(r_out: float) -> np.ndarray:
    """The pentagram {5/2}: one self-intersecting ring that winds twice round its centre."""
    a = np.radians(90 + 144 * np.arange(5))
    return r_out * np.c_[np.cos(a), np.sin(a)]


def test_self_intersecting_mesh_non_zero_area():
    star = M.prism(_star_ring(2.0), 0.0, 1.0)
    assert star.is_closed
    r_in = 2.0 * math.cos(math.radians(72)) / math.cos(math.radians(36))
    star_area = 10 * 0.5 * 2.0 * r_in * math.sin(math.radians(36))
    s = xsect([star], [UNION], 0.5)
    assert s.area == pytest.approx(star_area, rel=1e-6)  # centre pentagon counted once
    assert len(s.expolygons) == 1 and s.expolygons[0].holes == ()


def test_overlapping_shells_in_one_mesh():
    m = M.concat(M.box(0, 0, 0, 2, 2, 1), M.box(1, 0, 0, 3, 2, 1), M.box(5, 5, 0, 6, 6, 1))
    s = xsect([m], [UNION], 0.5)
    assert s.area == pytest.approx(7.0)
    assert len(s.expolygons) == 2


def test_tree_of_depth_three_and_more():
    sq = [M.box(-w, -w, 0, w, w, 1) for w in (15, 10, 5, 3, 1)]
    s = xsect(sq[:3], [UNION, DIFFERENCE, UNION], 0.5)  # part, hole, island
    assert s.depth == (0, 1) and s.parent == (-1, 0)
    assert [len(e.holes) for e in s.expolygons] == [1, 0]
    assert s.area == pytest.approx(900 - 400 + 100)
    s = xsect(sq, [UNION, DIFFERENCE, UNION, DIFFERENCE, UNION], 0.5)
    assert s.depth == (0, 1, 2) and s.parent == (-1, 0, 1)
    assert s.area == pytest.approx(900 - 400 + 100 - 36 + 4)
    _check_orientation(s)


def test_xsect_validation():
    b = M.box(0, 0, 0, 1, 1, 1)
    with pytest.raises(ModelError, match="PL has 2 meshes but OL has 1"):
        xsect([b, b], [1], 0.5)
    with pytest.raises(ModelError, match=r"OL\[1\]: operation 3 is not allowed"):
        xsect([b, b], [1, 3], 0.5)
    with pytest.raises(ModelError, match="first component must be a union"):
        xsect([b, b], [-1, 1], 0.5)


def test_modify_keeps_disjoint_polygons_and_subtracts():
    a, b = M.ngon(1, 4), M.ngon(1, 4, center=(5, 0))
    both = modify([a], b, UNION)
    assert len(both) == 2 and sum(signed_area(r) for r in both) == pytest.approx(4.0)
    cut = modify(both, M.ngon(1, 4, center=(1, 0)), DIFFERENCE)
    assert sum(signed_area(r) for r in cut) == pytest.approx(3.5)
    with pytest.raises(ModelError, match="operation 0"):
        modify([a], b, 0)


def test_shapely_round_trip():
    poly = Polygon([(0, 0), (4, 0), (4, 4), (0, 4)], [[(1, 1), (1, 3), (3, 3), (3, 1)]])
    s = Section.from_shapely(poly, z=1.5, index=3)
    assert (s.z, s.index) == (1.5, 3)
    assert s.area == pytest.approx(12.0)
    _check_orientation(s)
    g = s.to_shapely()
    assert g.is_valid and g.area == pytest.approx(12.0)
    assert Section.from_shapely(g, 1.5).area == pytest.approx(12.0)


def test_expolygon_area():
    e = ExPolygon(M.ngon(2, 4), (M.ngon(1, 4)[::-1],))
    assert e.area == pytest.approx(8.0 - 2.0)


def test_clipper_micro_self_crossing_is_repaired():
    # Clipper 1 returns this ring unchanged although two of its edges cross 0.4 nm
    # from a vertex; the Section must still be shapely-valid with the same area.
    ring = (
        np.array(
            [
                [1583853, 909297],
                [2122327, 871111],
                [1167706, 1818595],
                [1908968, 198909],
                [3000000, 0],
            ]
        )
        / 1e6
    )
    s = Section.from_rings([ring], z=0.0)
    assert s.to_shapely().is_valid
    assert s.area == pytest.approx(0.5920647492785, abs=1e-9)
    assert s.depth == (0,) * len(s.expolygons)
    _check_orientation(s)


def test_hand_made_section_defaults_to_a_flat_tree():
    s = Section(0.3, 2, (ExPolygon([[0, 0], [2, 0], [2, 1]]), ExPolygon(M.ngon(1, 4, (5, 5)))))
    assert s.depth == (0, 0) and s.parent == (-1, -1)
    assert s.expolygons[0].contour.dtype == np.float64
    assert s.area == pytest.approx(1.0 + 2.0)
    with pytest.raises(ValueError, match="2 expolygons need 2 depth"):
        Section(0.0, 0, s.expolygons, depth=(0,))


def test_dissect_accepts_a_triangle_soup():
    soup = M.box(0, 0, 0, 3, 1, 1).triangles
    (r,) = lipro_core.dissect(soup, 0.5)
    assert signed_area(r) == pytest.approx(3.0)


def test_repair_fallback_rebuilds_the_tree_from_shapely():
    from shapely.geometry import box as sbox

    from lipro_core.section.repair import from_valid_polygons

    part = sbox(0, 0, 10, 10).difference(sbox(2, 2, 8, 8))
    ring = sbox(3, 3, 7, 7).difference(sbox(4, 4, 6, 6))
    s = from_valid_polygons([sbox(4.5, 4.5, 5.5, 5.5), ring, part], 1.0, 4)
    assert s.depth == (0, 1, 2) and s.parent == (-1, 0, 1)
    assert [len(e.holes) for e in s.expolygons] == [1, 1, 0]
    assert s.area == pytest.approx(64 + 12 + 1)
    _check_orientation(s)


def test_self_intersecting_sweep_non_zero_union():
    # a square tube along a guide that crosses itself: its volume counts the
    # crossing twice, the section counts it once and encloses a hole
    guide = np.array([[0, 0, 5], [20, 0, 5], [20, 10, 5], [10, 10, 5], [10, -10, 5]], float)
    try:
        mesh = lipro_core.sweep(lipro_core.rectangle(2, 2), lipro_core.rectangle(2, 2), guide)
    except NotImplementedError:
        pytest.skip("lipro_core.sweep is not implemented yet")
    assert mesh.volume == pytest.approx(4 * 60)
    s = xsect([mesh], [UNION], 5.0)
    assert s.area == pytest.approx(2 * 60 - 4, rel=1e-6)  # the crossing square once
    assert [len(e.holes) for e in s.expolygons] == [1]
    assert s.expolygons[0].holes[0].shape[1] == 2
    assert signed_area(s.expolygons[0].holes[0]) == pytest.approx(-(8 * 8), rel=1e-6)


def test_absurd_coordinates_are_a_clear_error_not_a_crash():
    with pytest.raises(ModelError, match=r"outside ±1e\+09 mm"):
        xsect([M.box(0, 0, 0, 1e13, 1, 1)], [UNION], 0.5)
