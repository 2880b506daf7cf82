"""The polygon kernel: Regions on an integer grid, one op vocabulary, one area function."""

import pickle

import numpy as np
import pytest
import shapely
from lipro_fff.clip import Region as PlanRegion

from lipro_core.errors import ModelError
from lipro_core.geometry.polygons import (
    DIFFERENCE,
    EVENODD,
    INTERSECTION,
    MAX_COORD,
    UNION,
    Region,
    boolean,
    clip,
    intersect_all,
    offset,
    on_grid,
    opening,
    signed_area,
    signed_areas,
    stack,
    to_paths,
    to_rings,
)


def square(x0, y0, x1, y1, ccw=True):
    r = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], float)
    return r if ccw else r[::-1].copy()


def test_signed_areas_of_float_and_integer_rings_in_one_pass():
    rings = [square(0, 0, 2, 3), square(0, 0, 1, 1, ccw=False), np.array([[0, 0], [4, 0], [0, 1]])]
    assert signed_areas(rings).tolist() == [6.0, -1.0, 2.0]
    assert signed_area(rings[0]) == 6.0
    # integer Clipper paths: a 200 mm square on FFF's 10 nm grid is 4e14 units², exactly
    paths = to_paths([square(0, 0, 200, 200), square(0, 0, 0.00003, 0.00002)], 1e5)
    assert signed_areas(paths).tolist() == [4e14, 6.0]
    assert signed_areas([]).shape == (0,)


def test_to_paths_rounds_once_and_drops_degenerate_rings():
    paths = to_paths([square(0, 0, 1.0000004, 2), np.zeros((2, 2))])
    assert paths == [[[0, 0], [1000000, 0], [1000000, 2000000], [0, 2000000]]]
    assert to_rings(paths)[0].tolist() == [[0, 0], [1, 0], [1, 2], [0, 2]]
    with pytest.raises(ModelError, match=r"outside ±1e\+09 mm"):
        to_paths([square(0, 0, 2 * MAX_COORD, 1)])


def test_region_area_islands_and_polygons():
    r = Region.from_rings(
        [square(0, 0, 10, 10), square(2, 2, 8, 8, ccw=False), square(20, 0, 21, 1)]
    )
    assert type(r) is Region and r.area == pytest.approx(100 - 36 + 1, abs=1e-12)
    isl = r.islands()
    assert sorted(len(i) for i in isl) == [1, 2] and all(type(i) is Region for i in isl)
    polys = r.polygons()
    assert sorted(shapely.area(polys).tolist()) == pytest.approx([1.0, 64.0])
    assert Region().polygons().shape == (0,)


def test_booleans_use_the_core_op_codes_and_keep_the_grid():
    a = PlanRegion.from_rings([square(0, 0, 4, 4)])
    b = PlanRegion.from_rings([square(2, 0, 6, 4)])
    assert a[0][1] == [400000, 0] or [400000, 0] in a[0]  # 1e5 units per mm
    got = {op: boolean(a, b, op) for op in (UNION, DIFFERENCE, INTERSECTION)}
    assert {op: g.area for op, g in got.items()} == {
        UNION: 24.0,
        DIFFERENCE: 8.0,
        INTERSECTION: 8.0,
    }
    assert all(type(g) is PlanRegion for g in got.values())
    assert intersect_all([a, b, PlanRegion.from_rings([square(3, 0, 9, 9)])]).area == 4.0
    with pytest.raises(ValueError, match="grids 100000 and 1e"):
        boolean(a, Region.from_rings([square(1, 1, 2, 2)]), DIFFERENCE)


def test_empty_operands_take_the_shortcuts_of_normalised_sets():
    a, none = PlanRegion.from_rings([square(0, 0, 1, 1)]), PlanRegion()
    assert boolean(none, a, UNION) is a  # ∅ ∪ A = A, no Clipper call
    assert boolean(a, none, DIFFERENCE) is a
    assert boolean(a, none, INTERSECTION) == [] and boolean(none, a, DIFFERENCE) == []
    assert intersect_all([]) == []


def test_offset_and_opening_in_mm_whatever_the_grid():
    for cls in (Region, PlanRegion):
        r = cls.from_rings([square(0, 0, 10, 10), square(20, 0, 20.5, 10)])
        assert offset(r, -1).area == pytest.approx(64, abs=1e-9)  # the thin bar vanishes
        assert offset(r, 1).area == pytest.approx(144 + 2.5 * 12, abs=1e-9)  # mitred corners
        assert opening(r, 0.5).area == pytest.approx(100, abs=1e-9)


def test_clip_on_raw_rings_reads_them_non_zero_or_even_odd():
    twice = to_paths([square(0, 0, 2, 2), square(1, 0, 3, 2)])
    assert signed_areas(clip(twice, [], UNION)).sum() / 1e12 == pytest.approx(6.0)
    nested = to_paths([square(0, 0, 4, 4), square(1, 1, 3, 3)])  # both CCW
    assert Region(clip(nested, [], UNION)).area == 16.0
    assert Region.from_rings(to_rings(nested), fill=EVENODD).area == 12.0


def test_region_to_and_from_section_and_shapely():
    poly = shapely.box(0, 0, 10, 10).difference(shapely.box(2, 2, 8, 8))
    r = Region.from_shapely(shapely.MultiPolygon([poly, shapely.box(3, 3, 7, 7)]))
    assert r.area == pytest.approx(100 - 36 + 16)
    s = r.section(0.5, 3)
    assert (s.z, s.index, s.depth, s.parent) == (0.5, 3, (0, 1), (-1, 0))
    assert s.area == pytest.approx(r.area)


def test_polygons_are_built_once_for_the_rings_a_region_holds():
    region = Region.from_rings(
        [square(0, 0, 10, 10), square(20, 0, 25, 5), square(2, 2, 6, 6, ccw=False)]
    )
    polys = region.polygons()
    assert region.polygons() is polys and not polys.flags.writeable
    assert sorted(float(p.area) for p in polys) == [25.0, 84.0]
    copy = pickle.loads(pickle.dumps(region))  # the rings travel, the polygons do not
    assert copy == region and not hasattr(copy, "_shapes")
    assert [p.equals(q) for p, q in zip(copy.polygons(), polys, strict=True)] == [True, True]
    region.append(Region.from_rings([square(40, 0, 42, 2)])[0])  # other rings: built again
    assert region.polygons() is not polys
    assert sorted(float(p.area) for p in region.polygons()) == [4.0, 25.0, 84.0]


def test_integer_paths_and_float_rings_stack_to_the_same_floats():
    rings = [square(0, 0, 2.5, 3), square(-1e-5, 7, 1, 9.75, ccw=False)]
    paths, mm = on_grid(rings, 1e5)
    assert paths == to_paths(rings, 1e5)
    back = to_rings(paths, 1e5)  # the integers read back: the same floats, bit for bit
    assert [a.tobytes() for a in mm] == [b.tobytes() for b in back]
    pts, counts = stack(paths)
    assert pts.dtype == np.float64 and counts.tolist() == [4, 4]
    assert pts[4].tolist() == [-1.0, 975000.0]  # the hole runs clockwise from (x0, y1)
    floats = [[[0.5, 1.25], [2.0, 0.0], [1.0, 3.0]]]  # float lists (not arrays) stay floats
    assert stack(floats)[0].tolist() == [[0.5, 1.25], [2.0, 0.0], [1.0, 3.0]]
    assert on_grid([], 1e5) == ([], []) and stack([[], []])[0].shape == (0, 2)
