"""dissect: plane cuts of single meshes, including on-plane vertices and bad meshes."""

import warnings

import meshes as M
import numpy as np
import pytest

from lipro_core.geometry.mesh import Mesh
from lipro_core.section import OpenMeshWarning, dissect, signed_area


def _quiet(mesh, z):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a closed mesh must not warn
        return dissect(mesh, z)


def test_cube_mid_height_is_the_unit_square_ccw():
    rings = _quiet(M.box(0, 0, 0, 1, 1, 1), 0.5)
    assert len(rings) == 1
    r = rings[0]
    assert r.shape[1] == 2
    assert signed_area(r) == pytest.approx(1.0)
    assert {tuple(p) for p in r} >= {(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)}
    assert np.all((r == 0) | (r == 1) | (r == 0.5))


def test_plane_on_top_face_gives_section_just_below_and_bottom_face_nothing():
    cube = M.box(0, 0, 0, 1, 1, 1)
    (top,) = _quiet(cube, 1.0)
    assert signed_area(top) == pytest.approx(1.0)
    assert len(top) == 4  # repeated on-plane corners are removed
    assert _quiet(cube, 0.0) == []
    assert _quiet(cube, 1.0 + 1e-6) == []
    assert _quiet(cube, -3.0) == []


def test_single_mesh_tube_gives_ccw_outer_and_cw_hole():
    rings = _quiet(M.tube(2.0, 1.0, 3.0, n=16), 1.3)
    areas = sorted(signed_area(r) for r in rings)
    assert areas == pytest.approx([-M.ngon_area(1.0, 16), M.ngon_area(2.0, 16)])


def _octahedron():
    v = np.array([[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
    faces = [[i, (i + 1) % 4, 4] for i in range(4)] + [[(i + 1) % 4, i, 5] for i in range(4)]
    return Mesh(v, np.array(faces))


def test_vertices_on_the_plane_octahedron():
    octa = _octahedron()
    assert octa.is_closed and octa.volume == pytest.approx(4 / 3)
    (eq,) = _quiet(octa, 0.0)  # all four equator vertices on the plane
    assert signed_area(eq) == pytest.approx(2.0)
    assert len(eq) == 4
    assert _quiet(octa, 1.0) == []  # the apex alone: no spike, no ring
    (r,) = _quiet(octa, 0.5)
    assert signed_area(r) == pytest.approx(0.5)


def test_horizontal_step_face_in_the_plane():
    # an L profile in xz extruded along y: a step face lies in z = 1
    ell = np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]], float)
    step = M.swap_yz(M.prism(ell, 0.0, 1.0))
    step = Mesh(step.vertices * [1, -1, 1], step.faces[:, ::-1])  # y from 0..-1 to 0..1
    assert step.is_closed and step.volume == pytest.approx(3.0)
    assert sum(signed_area(r) for r in _quiet(step, 1.0)) == pytest.approx(2.0)
    assert sum(signed_area(r) for r in _quiet(step, 1.5)) == pytest.approx(1.0)
    assert sum(signed_area(r) for r in _quiet(step, 2.0)) == pytest.approx(1.0)


def test_degenerate_sliver_triangle_makes_no_gap_or_spike():
    box = M.box(0, 0, 0, 1, 1, 1)
    v, f = box.vertices, box.faces
    a, b, c = f[0]  # first wall triangle; its edge a-c is the quad diagonal
    e = len(v)
    v2 = np.vstack([v, (v[a] + v[c]) / 2])
    f2 = np.vstack([[[a, b, e], [e, b, c], [a, e, c]], f[1:]])  # (a, e, c) has zero area
    m = Mesh(v2, f2)
    assert m.is_closed
    for z in (0.25, 0.5, 0.75):
        (r,) = _quiet(m, z)
        assert signed_area(r) == pytest.approx(1.0)
        assert np.all((r >= 0) & (r <= 1))


def test_open_mesh_keeps_closed_loops_and_warns():
    a = M.box(0, 0, 0, 1, 1, 1)
    b = M.box(3, 0, 0, 4, 1, 1)
    holed = Mesh(b.vertices, b.faces[1:])  # one wall triangle missing
    m = M.concat(a, holed)
    with pytest.warns(OpenMeshWarning, match="open"):
        rings = dissect(m, 0.5)
    assert len(rings) == 1
    assert signed_area(rings[0]) == pytest.approx(1.0)


def test_empty_and_garbage_meshes_do_not_raise():
    assert dissect(Mesh(np.zeros((0, 3)), np.zeros((0, 3), int)), 0.0) == []
    rng = np.random.default_rng(1)
    soup = Mesh(rng.random((30, 3)), rng.integers(0, 30, (40, 3)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OpenMeshWarning)
        rings = dissect(soup, 0.5)
    assert all(r.ndim == 2 and r.shape[1] == 2 and len(r) >= 3 for r in rings)


def test_orientation_follows_the_mesh():
    cube = M.box(0, 0, 0, 1, 1, 1)
    inside_out = Mesh(cube.vertices, cube.faces[:, ::-1])
    (r,) = _quiet(inside_out, 0.5)
    assert signed_area(r) == pytest.approx(-1.0)
