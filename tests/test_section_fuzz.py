"""Hypothesis fuzz: random meshes and planes never raise and give valid polygons."""

import warnings

import meshes as M
import numpy as np
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import box as sbox

from lipro_core.geometry.mesh import Mesh
from lipro_core.section import OpenMeshWarning, Section, dissect, signed_area, xsect

GRID = st.integers(0, 8).map(lambda i: i * 0.5)  # coordinates and planes on a shared grid


@st.composite
def boxes(draw):
    x0, x1 = sorted(draw(st.lists(GRID, min_size=2, max_size=2, unique=True)))
    y0, y1 = sorted(draw(st.lists(GRID, min_size=2, max_size=2, unique=True)))
    z0, z1 = sorted(draw(st.lists(GRID, min_size=2, max_size=2, unique=True)))
    return x0, y0, z0, x1, y1, z1


def assert_valid(sec: Section) -> None:
    g = sec.to_shapely()
    assert g.is_valid, shapely.is_valid_reason(g)
    for e in sec.expolygons:
        assert e.contour.ndim == 2 and e.contour.shape[1] == 2
        assert signed_area(e.contour) > 0
        assert all(signed_area(h) < 0 for h in e.holes)
    assert g.area == sec.area or abs(g.area - sec.area) < 1e-9 * max(1.0, g.area)
    assert len(sec.depth) == len(sec.parent) == len(sec.expolygons)


@settings(max_examples=150, deadline=None)
@given(st.lists(st.tuples(boxes(), st.sampled_from([1, -1, 2])), min_size=1, max_size=5), GRID)
def test_random_boxes_match_shapely_booleans(items, z):
    items[0] = (items[0][0], 1)
    meshes = [M.box(*b) for b, _ in items]
    sec = xsect(meshes, [op for _, op in items], z)
    assert_valid(sec)
    ref = shapely.Polygon()
    for (x0, y0, z0, x1, y1, z1), op in items:  # the plane z cuts a box iff z0 < z <= z1
        r = sbox(x0, y0, x1, y1) if z0 < z <= z1 else shapely.Polygon()
        ref = {1: ref.union, -1: ref.difference, 2: ref.intersection}[op](r)
        ref = ref.buffer(0)  # boxes that only touch meet in a line: keep the polygonal part
    assert abs(sec.area - ref.area) < 1e-9


@st.composite
def prisms(draw):
    n = draw(st.integers(3, 9))
    radii = np.array(draw(st.lists(st.floats(0.2, 3.0), min_size=n, max_size=n)))
    ang = np.sort(np.array(draw(st.lists(st.floats(0, 2 * np.pi), min_size=n, max_size=n))))
    cx, cy = draw(st.floats(-2, 2)), draw(st.floats(-2, 2))
    ring = np.c_[cx + radii * np.cos(ang), cy + radii * np.sin(ang)]
    twist = draw(st.sampled_from([0, 45, 400]))
    steps = draw(st.integers(1, 4))
    return M.twisted(ring, draw(st.floats(0.5, 3.0)), twist, steps)


@settings(max_examples=150, deadline=None)
@given(
    st.lists(prisms(), min_size=1, max_size=4),
    st.lists(st.sampled_from([1, -1, 2]), min_size=4, max_size=4),
    st.one_of(st.floats(-0.5, 3.5), st.sampled_from([0.0, 0.5, 1.0])),
)
def test_random_prisms_never_raise(meshes, ops, z):
    ops = [1] + ops[1 : len(meshes)]
    with warnings.catch_warnings():
        warnings.simplefilter("error", OpenMeshWarning)  # closed meshes never warn
        sec = xsect(meshes, ops, z)
    assert_valid(sec)


@settings(max_examples=100, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from([0.0, 0.25, 0.5, 0.7]))
def test_garbage_meshes_never_raise(seed, z):
    rng = np.random.default_rng(seed)
    nv = int(rng.integers(3, 30))
    v = np.round(rng.random((nv, 3)) * 4) / 4  # many vertices on the planes
    m = Mesh(v, rng.integers(0, nv, (int(rng.integers(1, 60)), 3)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OpenMeshWarning)
        rings = dissect(m, z)
        sec = xsect([m, M.box(0, 0, 0, 1, 1, 1)], [1, -1], z)
    assert all(r.shape[1] == 2 and len(r) >= 3 for r in rings)
    assert_valid(sec)
