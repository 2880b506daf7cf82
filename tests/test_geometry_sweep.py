"""The general sweep: the paper's cases with exact volumes, closedness and orientation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from lipro_core.errors import ModelError
from lipro_core.geometry import Mesh, circle, polygon, rectangle, sweep
from lipro_core.geometry.profiles import signed_area
from lipro_core.geometry.sweep import initial_frame, match_profiles

SQ = polygon(10, 4)  # the paper's square: side 10*sqrt(2), area 200


def star(n_tips: int = 5, r_out: float = 10.0, r_in: float = 4.0) -> np.ndarray:
    a = np.pi / 2 + np.pi * np.arange(2 * n_tips) / n_tips
    r = np.where(np.arange(2 * n_tips) % 2 == 0, r_out, r_in)
    return np.column_stack([r * np.cos(a), r * np.sin(a)])


def face_normals(m: Mesh) -> np.ndarray:
    t = m.triangles
    return np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])


def assert_solid(m: Mesh) -> None:
    assert m.is_closed
    assert m.volume > 0


def test_paper_cube_volume_and_position():
    h = 10 * math.sqrt(2)
    m = sweep(SQ, SQ, [[0, 0, 0], [0, 0, h]])
    assert_solid(m)
    assert abs(m.volume - 200 * h) / (200 * h) < 1e-9
    np.testing.assert_allclose(m.bounds, [[-10, -10, 0], [10, 10, h]], atol=1e-12)
    assert len(m.vertices) == 8 and len(m.faces) == 12


def test_guide_along_z_maps_profile_axes_to_world_axes():
    prof = np.array([[0.0, 0.0], [3.0, 0.0], [0.0, 1.0]])  # asymmetric: x long, y short
    m = sweep(prof, prof, [[0, 0, 0], [0, 0, 5]])
    np.testing.assert_allclose(m.vertices[:3], [[0, 0, 0], [3, 0, 0], [0, 1, 0]], atol=1e-12)


@pytest.mark.parametrize(
    ("t", "u"),
    [
        ((0, 0, 1), (1, 0, 0)),
        ((0, 0, -1), (1, 0, 0)),
        ((0, 1, 0), (-1, 0, 0)),  # horizontal guides: profile y up, profile x = y x t
        ((1, 0, 0), (0, 1, 0)),
        ((1, 0, 1), (0, 1, 0)),
    ],
)
def test_initial_frame_rule(t, u):
    t = np.array(t, float) / np.linalg.norm(t)
    np.testing.assert_allclose(initial_frame(t), u, atol=1e-12)


def test_twist_90_keeps_volume_within_2_percent():
    m = sweep(SQ, SQ, [[0, 0, 0], [0, 0, 10]], twist=90)
    assert_solid(m)
    assert abs(m.volume - 2000) / 2000 < 0.02
    top = m.vertices[np.isclose(m.vertices[:, 2], 10)]
    # the top square is the bottom one turned by 90 degrees: a corner sits on +y
    assert np.isclose(top[:, 1].max(), 10) and np.isclose(top[top[:, 1].argmax(), 0], 0, atol=1e-9)
    assert len(np.unique(np.round(m.vertices[:, 2], 9))) > 10  # intermediate rings


def test_morph_square_to_64gon_is_closed_with_both_ends_exact():
    m = sweep(SQ, circle(10, 64), [[0, 0, 0], [0, 0, 10]])
    assert_solid(m)
    bottom = m.vertices[m.vertices[:, 2] == 0][:, :2]
    top = m.vertices[np.isclose(m.vertices[:, 2], 10)][:, :2]
    assert len(bottom) == len(top) == 64
    assert np.isclose(abs(signed_area(bottom)), 200)
    assert np.isclose(abs(signed_area(top)), abs(signed_area(circle(10, 64))))


def test_match_profiles_keeps_corners_and_start():
    a, b = match_profiles(rectangle(2, 2), polygon(1, 6))
    assert len(a) == len(b)
    assert np.allclose(a[0], [-1, -1]) and np.allclose(b[0], [1, 0])
    for corner in rectangle(2, 2):
        assert np.isclose(np.linalg.norm(a - corner, axis=1).min(), 0)


def test_closed_circular_guide_gives_torus_without_caps():
    big_r, r, ng, npr = 30.0, 5.0, 64, 32
    guide = np.column_stack([polygon(big_r, ng), np.zeros(ng)])
    guide = np.vstack([guide, guide[:1]])  # first == last closes the 3D guide
    m = sweep(circle(r, npr), circle(r, npr), guide)
    assert_solid(m)
    assert len(m.vertices) == ng * npr and len(m.faces) == 2 * ng * npr  # no caps
    area = npr / 2 * r * r * math.sin(2 * math.pi / npr)
    centre_path = ng * 2 * big_r * math.sin(math.pi / ng)
    assert abs(m.volume - area * centre_path) / m.volume < 1e-9  # mitred polygonal Pappus
    exact = 2 * math.pi**2 * big_r * r * r
    assert abs(m.volume - exact) / exact < 0.008  # the faceting error for 32 x 64


def test_2d_ring_guide_revolves_like_the_papers_path1():
    box = np.array([[0, 0], [2, 0], [2, 4], [0, 4]], float)  # x: 0..2, y: 0..4
    m = sweep(box, box, polygon(10, 100))
    assert_solid(m)
    assert len(m.faces) == 2 * 4 * 100  # a ring: no gap, no caps
    # on a CCW ring profile y is world +z and profile x points to the centre
    np.testing.assert_allclose(m.bounds, [[-10, -10, 0], [10, 10, 4]], atol=1e-9)
    r = np.hypot(*m.vertices[:, :2].T)
    assert r.min() > 8 * np.cos(np.pi / 100) - 1e-9
    cw = sweep(box, box, polygon(10, 100)[::-1])  # clockwise: profile x points outwards
    assert cw.bounds[1, 2] == pytest.approx(4) and np.hypot(*cw.vertices[:, :2].T).max() > 12


def test_scale_list_gives_the_frustum_volume():
    m = sweep(SQ, SQ, [[0, 0, 0], [0, 0, 10]], scale=[1, 2])
    assert_solid(m)
    assert np.isclose(m.volume, 200 * 10 * (1 + 4 + 2) / 3, rtol=1e-12)
    m3 = sweep(SQ, SQ, [[0, 0, 0], [0, 0, 10]], scale=[1, 2, 1])
    assert np.isclose(m3.volume, 2 * 200 * 5 * 7 / 3, rtol=1e-12)  # two frusta


def test_scalar_scale():
    m = sweep(SQ, SQ, [[0, 0, 0], [0, 0, 10]], scale=0.5)
    assert np.isclose(m.volume, 50 * 10)


def _outward(m: Mesh, guide: np.ndarray) -> np.ndarray:
    """Dot of each face normal with the offset from the nearest guide point to its centroid."""
    c = m.triangles.mean(axis=1)
    n = face_normals(m)
    best = np.full(len(c), np.inf)
    out = np.zeros(len(c))
    for p, q in zip(guide[:-1], guide[1:], strict=True):
        d = q - p
        t = np.clip((c - p) @ d / (d @ d), 0, 1)
        near = p + t[:, None] * d
        off = c - near
        dist = np.linalg.norm(off, axis=1)
        # caps: centroid lies in the end plane, use the guide direction instead
        cap = (t == 0) & (guide[0] == p).all() | (t == 1) & (guide[-1] == q).all()
        end_dir = np.where((t == 0)[:, None], -d, d)
        dots = np.where(
            cap & (np.abs(off @ d) < 1e-9 * (d @ d)), (n * end_dir).sum(1), (n * off).sum(1)
        )
        better = dist < best
        best[better], out[better] = dist[better], dots[better]
    return out


def test_guide_with_90_degree_corner_is_closed_and_not_inverted():
    guide = np.array([[0, 0, 0], [0, 0, 20], [20, 0, 20]], float)
    m = sweep(rectangle(4, 4), rectangle(4, 4), guide)
    assert_solid(m)
    assert np.isclose(m.volume, 16 * 40)  # the centroid path is 40 long
    assert (_outward(m, guide) > 0).all()
    # the corner ring lies in the mitre plane x = z - 20 ... stretched by sqrt(2)
    corner = m.vertices[4:8]
    np.testing.assert_allclose(corner[:, 0], -(corner[:, 2] - 20), atol=1e-12)
    assert np.isclose(np.ptp(corner[:, 2]), 4)


def test_twisted_corner_stays_closed_and_positive():
    guide = np.array([[0, 0, 0], [0, 0, 20], [20, 0, 20], [20, 20, 30]], float)
    m = sweep(rectangle(4, 2), rectangle(3, 3), guide, twist=-120, scale=[1, 1.5, 1])
    assert_solid(m)


def test_concave_star_prism_is_exactly_area_times_height():
    s = star()
    area = signed_area(s)
    m = sweep(s, s, [[0, 0, 0], [0, 0, 7]])
    assert_solid(m)
    assert abs(m.volume - area * 7) / (area * 7) < 1e-12
    assert len(m.faces) == 2 * 10 + 2 * 8  # sides + two earcut caps of 8 triangles


def test_clockwise_profile_is_made_ccw():
    m = sweep(SQ[::-1], SQ[::-1], [[0, 0, 0], [0, 0, 10]])
    assert_solid(m)
    assert np.isclose(m.volume, 2000)


def test_closed_non_planar_guide_matches_its_seam():
    # a trefoil: rotation-minimising frames come back turned by about 128 degrees;
    # sweep spreads the correction so the last ring meets the first without a jump
    a = np.linspace(0, 2 * np.pi, 60, endpoint=False)
    g = 8 * np.column_stack(
        [np.sin(a) + 2 * np.sin(2 * a), np.cos(a) - 2 * np.cos(2 * a), -np.sin(3 * a)]
    )
    length = np.linalg.norm(np.roll(g, -1, axis=0) - g, axis=1).sum()
    m = sweep(rectangle(3, 2), rectangle(3, 2), np.vstack([g, g[:1]]))
    assert_solid(m)
    assert len(m.faces) == 2 * len(m.vertices)  # a torus: no caps (Euler characteristic 0)
    # uncorrected, the seam band's 128 degree twist would lose about 0.9 %
    assert abs(m.volume / (6 * length) - 1) < 5e-4


def test_self_intersecting_sweep_is_returned_not_raised():
    m = sweep(circle(10, 16), circle(10, 16), [[0, 0, 0], [0, 0, 5], [1, 0, 0]])
    assert isinstance(m, Mesh) and m.is_closed
    u = sweep(SQ, SQ, [[0, 0, 0], [0, 0, 5], [0, 0, 0.5]])  # a U-turn
    assert isinstance(u, Mesh) and u.is_closed


@pytest.mark.parametrize(
    ("args", "text"),
    [
        ((SQ[:2], SQ, [[0, 0, 0], [0, 0, 1]]), "at least 3"),
        ((SQ, SQ, [[0, 0, 0], [0, 0, 0]]), "guide has 1 distinct"),
        ((SQ, SQ, [[0, 0, 0], [0, 0, np.nan]]), "NaN"),
        ((np.zeros((4, 3)), SQ, [[0, 0, 0], [0, 0, 1]]), "(n, 2)"),
        ((SQ, [[0, 0], [1, 1], [2, 2]], [[0, 0, 0], [0, 0, 1]]), "no area"),
        ((SQ, SQ, [[0, 0, 0], [0, 0, 1]], "a lot"), "twist"),
    ],
)
def test_bad_input_is_one_clear_model_error(args, text):
    with pytest.raises(ModelError, match=text.replace("(", r"\(").replace(")", r"\)")):
        sweep(*args)


def test_bad_scale():
    with pytest.raises(ModelError, match="positive factors"):
        sweep(SQ, SQ, [[0, 0, 0], [0, 0, 1]], scale=[1, 0])


# -- property test --------------------------------------------------------------------------


@st.composite
def star_profiles(draw):
    n = draw(st.integers(3, 24))
    gaps = np.array(draw(st.lists(st.floats(0.2, 1.0), min_size=n, max_size=n)))
    # star-shaped about the origin: no gap of half a turn or more (three points at 0, 60
    # and 300 degrees make a triangle beside the origin, and a loft from a profile round
    # the origin to it crosses itself, which sweep returns as is)
    assume(gaps.max() < gaps.sum() / 2)
    ang = np.cumsum(gaps) / gaps.sum() * 2 * np.pi
    r = np.array(draw(st.lists(st.floats(0.3, 1.0), min_size=n, max_size=n)))
    p = np.column_stack([r * np.cos(ang), r * np.sin(ang)])
    return p if draw(st.booleans()) else p[::-1]  # either orientation


@st.composite
def gentle_guides(draw):
    """Polylines with segments >= 6 (profiles reach <= 1.5) turning <= 40 degrees per vertex."""
    n = draw(st.integers(1, 4))
    d = np.array(draw(st.lists(st.floats(-1, 1), min_size=3, max_size=3)))
    d = d / np.linalg.norm(d) if np.linalg.norm(d) > 0.1 else np.array([0.0, 0.0, 1.0])
    pts = [np.array(draw(st.lists(st.floats(-5, 5), min_size=3, max_size=3)))]
    for _ in range(n):
        pts.append(pts[-1] + draw(st.floats(6, 12)) * d)
        w = np.array(draw(st.lists(st.floats(-1, 1), min_size=3, max_size=3)))
        w -= (w @ d) * d
        if np.linalg.norm(w) > 1e-3:
            ang = math.radians(draw(st.floats(0, 40)))
            d = math.cos(ang) * d + math.sin(ang) * w / np.linalg.norm(w)
    return np.array(pts)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    star_profiles(),
    star_profiles(),
    gentle_guides(),
    st.floats(-90, 90),
    st.lists(st.floats(0.7, 1.5), min_size=1, max_size=4),
)
def test_random_sweeps_are_closed_and_outward(a, b, guide, twist, scale):
    m = sweep(a, b, guide, twist=twist, scale=scale)
    assert m.is_closed
    assert m.volume > 0
    if twist == 0 and len(scale) == 1 and len(guide) == 2:
        # a straight prism of one profile: exactly area x length x scale^2
        pr = sweep(a, a, guide, scale=scale)
        length = np.linalg.norm(guide[1] - guide[0])
        assert np.isclose(pr.volume, abs(signed_area(a)) * length * scale[0] ** 2, rtol=1e-9)


@st.composite
def rings(draw):
    """Closed guides round the z axis: radius 22..28, height -3..3, 8..30 points."""
    n = draw(st.integers(8, 30))
    a = (
        2
        * np.pi
        * (np.arange(n) + np.array(draw(st.lists(st.floats(0, 0.4), min_size=n, max_size=n))))
        / n
    )
    r = np.array(draw(st.lists(st.floats(22, 28), min_size=n, max_size=n)))
    z = np.array(draw(st.lists(st.floats(-3, 3), min_size=n, max_size=n)))
    g = np.column_stack([r * np.cos(a), r * np.sin(a), z])
    return np.vstack([g, g[:1]])


@settings(max_examples=40, deadline=None)
@given(star_profiles(), rings(), st.sampled_from([0.0, 360.0, -720.0]))
def test_random_ring_sweeps_are_closed_tori(a, guide, twist):
    m = sweep(a, a, guide, twist=twist)
    assert m.is_closed
    assert m.volume > 0
    assert len(m.faces) == 2 * len(m.vertices)  # no caps


def test_twisted_thin_blade_keeps_its_thickness():
    """A tall, thin profile twisted 20°: every horizontal chord stays near 1.2/cos(roll)."""
    import shapely

    from lipro_core import transform
    from lipro_core.section import xsect

    blade = sweep(
        rectangle(39, 1.2) + [19.5, 0], rectangle(39, 1.2) + [19.5, 0], [[0, 0, 0], [0, 0, 30]], -20
    )
    upright = transform(blade, 0, 270, 0, 40, 0, 0)  # guide -> radial -x, profile x -> z
    sec = xsect([upright], [1], 20).to_shapely()
    widths = [
        shapely.LineString([(x, -50), (x, 50)]).intersection(sec).length
        for x in np.linspace(11, 39, 15)
    ]
    # the exact ruled surface gives 1.2 / cos(roll) <= 1.2 / cos(20°) = 1.277; facets
    # may stray by TWIST_TOLERANCE on each side
    assert min(widths) > 1.2 - 0.02 and max(widths) < 1.2 / np.cos(np.radians(20)) + 0.02
