"""fff geometry on hand-made regions: shells, infill spacing, zig-zags, thin parts."""

import math

import numpy as np
import pytest
import shapely
from lipro_fff import flow
from lipro_fff.clip import Region, simplified, simplified_rings, to_region
from lipro_fff.infill import fill, scan
from lipro_fff.perimeters import perimeters, shells

from lipro_core.geometry.polygons import signed_areas

W, H = 0.45, 0.2
SP = flow.spacing(W, H)


def square(x0, y0, a):
    return np.array([[x0, y0], [x0 + a, y0], [x0 + a, y0 + a], [x0, y0 + a]], float)


def test_flow_model_tiles_the_layer():
    assert flow.bead_area(W, H) == pytest.approx((W - H) * H + math.pi * (H / 2) ** 2)
    assert flow.spacing(W, H) * H == pytest.approx(flow.bead_area(W, H), abs=1e-15)
    assert flow.e_per_mm(W, H, 1.75) == pytest.approx(flow.bead_area(W, H) / (math.pi * 0.875**2))


def test_cube_shells_sit_half_a_width_inside_then_one_spacing_apart():
    loops, inner = perimeters(to_region([square(100, 100, 20)]), 5, W, SP)
    assert len(loops) == 5
    for i, rings in enumerate(loops):
        assert len(rings) == 1
        ring = rings[0]
        d = W / 2 + i * SP
        # every vertex of loop i is a corner of the square shrunk by d (within 1 µm)
        for c in (ring[:, 0], ring[:, 1]):
            assert np.minimum(abs(c - (100 + d)), abs(c - (120 - d))).max() < 1e-3  # 1 µm
        assert len(ring) == 4
    assert inner.area == pytest.approx((20 - 2 * (W / 2 + 5 * SP)) ** 2, abs=1e-3)


def test_holes_get_their_own_shells():
    hole = square(105, 105, 10)[::-1]  # clockwise
    loops, inner = perimeters(to_region([square(100, 100, 20), hole]), 2, W, SP)
    assert [len(r) for r in loops] == [2, 2]
    ring_areas = sorted(abs(shapely.Polygon(r).area) for r in loops[1])
    d = W / 2 + SP
    # within 1 µm of offset: |Δarea| < perimeter × 1e-3 mm
    assert ring_areas == pytest.approx([(10 + 2 * d) ** 2, (20 - 2 * d) ** 2], abs=1e-4)


def test_thin_part_gets_no_crossing_loop():
    strip = to_region([np.array([[0, 0], [30, 0], [30, 0.5], [0, 0.5]], float)])
    loops, inner = perimeters(strip, 3, W, SP)
    assert loops == [] and inner == []
    wide = to_region([np.array([[0, 0], [30, 0], [30, 1.2], [0, 1.2]], float)])
    loops, _ = perimeters(wide, 3, W, SP)
    assert len(loops) == 1 and shapely.Polygon(loops[0][0]).is_valid


@pytest.mark.parametrize("density", [20.0, 30.0, 50.0, 100.0])
def test_infill_line_spacing_follows_density(density):
    spacing = SP * 100 / density
    j, seg = scan([square(0, 0, 20)], spacing, 0.0)
    ys = np.unique(np.round(seg[:, 2], 9))
    assert np.diff(ys) == pytest.approx(np.full(len(ys) - 1, spacing), abs=1e-9)
    assert len(ys) == int(20 // spacing) + (1 if (20 / spacing) % 1 > 0.5 else 0)
    # each horizontal line spans the square exactly
    assert seg[:, 0] == pytest.approx(0.0) and seg[:, 1] == pytest.approx(20.0)


def test_infill_at_45_degrees_covers_the_area_and_stays_inside():
    region = to_region([square(10, 10, 20)])
    lines = fill(region, SP, 45.0)
    length = sum(np.linalg.norm(np.diff(p, axis=0), axis=1).sum() for p in lines)
    assert len(lines) == 1  # a convex square joins into one zig-zag
    # lines + connectors cover the square: length × spacing ≈ area (+ half the boundary)
    assert length * SP == pytest.approx(400 + 0.5 * 80 * SP, rel=0.02)
    sq = shapely.Polygon(square(10, 10, 20)).buffer(1e-6)
    assert all(sq.covers(shapely.LineString(p)) for p in lines)


def test_zigzag_is_not_joined_across_a_notch():
    # a U shape: the two arms must not be joined straight across the gap
    u = np.array([[0, 0], [20, 0], [20, 20], [14, 20], [14, 6], [6, 6], [6, 20], [0, 20]], float)
    lines = fill(to_region([u]), 1.0, 0.0)
    geom = shapely.Polygon(u).buffer(1e-6)
    assert all(geom.covers(shapely.LineString(p)) for p in lines)
    assert len(lines) >= 2


def test_no_infill_at_zero_density_region_and_empty_region():
    assert fill([], SP, 45.0) == []
    assert scan([], 1.0, 0.0)[0].size == 0


def test_region_scale_round_trip():
    r = to_region([square(0.123456, 1, 2)])
    assert r.rings()[0].min(axis=0) == pytest.approx([0.123456, 1], abs=1 / Region.scale)


@pytest.mark.parametrize("n", [300, 4000, 20000])
def test_a_finely_faceted_circle_keeps_its_shape(n):
    # Clipper's CleanPolygons (used before) turned a 10,000-gon into a square: it drops
    # vertices one after another, each within the distance of its current neighbours' line.
    # Douglas-Peucker bounds every point's move by the resolution.
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    region = to_region([20 * np.c_[np.cos(t), np.sin(t)]], resolution=0.0125)
    ring = region.rings()[0]
    assert np.hypot(*ring.T) == pytest.approx(20, abs=1e-5)  # vertices stay on the circle
    mid = (ring + np.roll(ring, -1, axis=0)) / 2
    assert np.hypot(*mid.T).min() > 20 - 0.0125 - 1e-5  # chords stray at most 12.5 µm
    assert 100 <= len(ring) <= min(n, 130)  # 2π / acos(1 - 0.0125 / 20) = 126 chords suffice
    loops, _ = perimeters(region, 2, W, SP)
    outer = loops[0][0]
    assert np.hypot(*outer.T).max() < 20 - W / 2 + 1e-5
    assert np.hypot(*outer.T).min() > 20 - W / 2 - 0.0125 - 1e-4


def test_a_neck_that_loop_1_cannot_pass_opens_it_into_two_loops():
    # two 10 mm squares joined by a 1.35 mm neck: loop 0 runs round both; 1.35 - 0.45 - 0.8
    # leaves loop 1 a 0.1 mm neck, under half a spacing: the opening cuts it in two
    a = [[0, 0], [10, 0], [10, 4.325], [14, 4.325], [14, 0], [24, 0], [24, 10], [14, 10]]
    a += [[14, 5.675], [10, 5.675], [10, 10], [0, 10]]
    sh = shells(to_region([np.array(a, float)]), 3, 0.45, 0.4, 0.1)
    areas = [signed_areas(loop).tolist() for loop in sh.loops]
    assert areas == [[186.41], [76.5625, 76.5625], [63.2025, 63.20249999999999]]
    assert [len(r) for loop in sh.loops for r in loop] == [12, 4, 4, 4, 4]
    assert sh.loops[1][0].min(axis=0).tolist() == [14.625, 0.625]  # 0.225 + 0.4 inside
    assert (sh.fill.area, sh.gaps.area, len(sh.gaps), sh.thin.area) == (108.045, 2.425, 1, 0.0)


def test_simplified_rings_are_the_rings_of_simplified():
    circle = [np.column_stack([np.cos(t), np.sin(t)]) * 5 for t in [np.linspace(0, 6.28, 300)]]
    region, mm = simplified_rings(circle, 0.01)
    assert region == simplified(circle, 0.01) and len(region[0]) < 300
    assert [r.tobytes() for r in mm] == [r.tobytes() for r in region.rings()]
    assert simplified_rings(circle, 0.01, mm=False)[1] == []
