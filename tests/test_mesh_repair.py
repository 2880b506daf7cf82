"""Mesh repair (lipro_core.geometry.repair) on meshes damaged by code, as downloads are."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from meshes import box, concat, reversed_faces, sphere_patch, uv_sphere, without

from lipro_core.errors import ModelError
from lipro_core.geometry.mesh import Mesh, MeshWarning, load_stl
from lipro_core.geometry.repair import RepairReport, repair, repair_welded, welded
from lipro_core.testing import box_mesh

SPHERE = uv_sphere(10.0)  # 36 x 18: 1224 faces, as the sphere


def soup(mesh: Mesh) -> Mesh:
    """The mesh as an STL gives it: three vertices of its own per face."""
    return Mesh(mesh.triangles.reshape(-1, 3), np.arange(len(mesh.faces) * 3).reshape(-1, 3))


def same_triangles(a: Mesh, b: Mesh) -> bool:
    """The same oriented triangles (each rotated to start at its smallest corner), any order."""

    def canon(m: Mesh) -> list:
        rows = []
        for tri in (np.round(m.triangles, 9) + 0.0).tolist():
            k = tri.index(min(tri))
            rows.append(tuple(map(tuple, tri[k:] + tri[:k])))
        return sorted(rows)

    return canon(a) == canon(b)


def test_a_clean_mesh_comes_back_unchanged():
    fixed, report = repair(soup(SPHERE))
    assert report == RepairReport(welded=3 * 1224 - 614)
    assert not report.changed and report.summary() == ""
    assert len(fixed.vertices) == 614 and fixed.is_closed
    assert same_triangles(fixed, SPHERE)


@pytest.mark.parametrize("count", [1, 61, 367])  # 1 face, 5 % and 30 % of 1224
def test_reversed_faces_are_flipped_back(count):
    fixed, report = repair(soup(reversed_faces(SPHERE, count)))
    assert report.summary() == f"repaired: {count} face{'s' if count > 1 else ''} flipped"
    assert fixed.is_closed and fixed.volume == pytest.approx(SPHERE.volume, rel=1e-12)
    assert same_triangles(fixed, SPHERE)


def test_an_inside_out_mesh_is_turned_outward():
    fixed, report = repair(Mesh(SPHERE.vertices, SPHERE.faces[:, ::-1]))
    assert report.flipped == 1224 and fixed.volume == pytest.approx(SPHERE.volume)


def test_a_cavity_keeps_its_inward_faces_and_an_inverted_outer_shell_is_turned():
    inner = uv_sphere(4.0)
    hollow = concat(SPHERE, hollow_inner(inner))
    fixed, report = repair(hollow)
    assert not report.changed
    assert fixed.volume == pytest.approx(SPHERE.volume - inner.volume)
    both_in = concat(Mesh(SPHERE.vertices, SPHERE.faces[:, ::-1]), hollow_inner(inner))
    fixed, report = repair(both_in)
    assert report.summary() == "repaired: 1224 faces flipped"  # the outer shell only
    assert fixed.volume == pytest.approx(SPHERE.volume - inner.volume)
    # a positive shell inside another is kept positive: a body in a body, not a cavity
    fixed, report = repair(concat(SPHERE, inner))
    assert not report.changed and fixed.volume == pytest.approx(SPHERE.volume + inner.volume)


def hollow_inner(inner: Mesh) -> Mesh:
    return Mesh(inner.vertices, inner.faces[:, ::-1])


def test_two_overlapping_bodies_stay_two_positive_bodies():
    other = uv_sphere(10.0, center=(8.0, 0.0, 0.0))
    fixed, report = repair(concat(SPHERE, other))
    assert not report.changed and fixed.volume == pytest.approx(2 * SPHERE.volume)


def test_a_hole_in_the_side_is_closed_in_its_plane():
    patch = sphere_patch()
    assert len(patch) == 40
    fixed, report = repair(soup(without(SPHERE, patch)))
    assert report.summary() == "repaired: 1 hole closed (18 edges)"  # 2 x (4 + 5) edges
    assert fixed.is_closed and len(fixed.faces) == 1224 - 40 + 16  # 20 loop vertices - 2
    # the patch of the sphere is replaced by triangles between its edge vertices: 0.83 %
    # of the volume (how much depends on earcut's triangulation of the curved loop)
    assert 0.99 * SPHERE.volume < fixed.volume < SPHERE.volume


def test_a_hole_at_the_bottom_is_closed():
    fan = np.arange(1224 - 18, 1224)  # half of the south pole's fan
    fixed, report = repair(soup(without(SPHERE, fan)))
    assert report.summary() == "repaired: 1 hole closed (20 edges)"
    assert fixed.is_closed and fixed.bounds[0, 2] == pytest.approx(-10.0)


def test_a_fin_is_removed_single_or_double_sided():
    cube = box_mesh((20, 20, 20))
    tri = np.array([[0.0, 10, 20], [20, 10, 20], [10, 10, 35]])
    one = Mesh(np.vstack([cube.vertices, tri]), np.vstack([cube.faces, [[8, 9, 10]]]))
    fixed, report = repair(soup(one))
    assert report.summary() == "repaired: 1 zero-volume piece removed (2 faces)"
    assert fixed.bounds[1, 2] == 20.0 and fixed.is_closed and len(fixed.faces) == 12
    two = Mesh(one.vertices, np.vstack([one.faces, [[8, 10, 9]]]))
    fixed, report = repair(soup(two))
    assert (
        report.summary()
        == "repaired: 1 duplicate face dropped, 1 zero-volume piece removed (2 faces)"
    )
    assert fixed.bounds[1, 2] == 20.0 and len(fixed.faces) == 12


def test_a_fin_on_an_edge_of_the_part_is_removed():
    cube = box_mesh((20, 20, 20))
    top = [i for i in range(8) if cube.vertices[i, 2] == 20 and cube.vertices[i, 1] == 0]
    apex = len(cube.vertices)
    fin = Mesh(np.vstack([cube.vertices, [[10.0, 0, 35]]]), np.vstack([cube.faces, [[*top, apex]]]))
    assert fin.boundary_edges == 3  # the shared edge has three faces
    fixed, report = repair(fin)
    assert report.summary() == "repaired: 1 zero-volume piece removed (2 faces)"
    assert fixed.bounds[1, 2] == 20.0 and fixed.is_closed


def test_degenerate_and_duplicate_faces_are_counted():
    cube = box(0, 0, 0, 10, 10, 10)
    f = np.vstack([cube.faces, cube.faces[:2], cube.faces[3:4, ::-1], [[0, 0, 1], [0, 1, 1]]])
    fixed, report = repair(Mesh(cube.vertices, f))
    assert report.summary() == "repaired: 2 degenerate faces dropped, 3 duplicate faces dropped"
    assert fixed.is_closed and fixed.volume == pytest.approx(1000.0)


def test_shells_touching_at_an_edge_are_two_closed_shells():
    a = box_mesh((10, 10, 10))
    b = box_mesh((10, 10, 10), origin=(10, 10, 0))
    fixed, report = repair(soup(concat(a, b)))
    assert fixed.boundary_edges == 1  # four faces on the shared edge
    assert not report.changed and fixed.volume == pytest.approx(2000.0)


def test_what_cannot_be_closed_is_reported_open():
    # two holes meeting at one vertex: two boundary edges leave it, the loop is not followed
    around = [k for k, f in enumerate(SPHERE.faces.tolist()) if 180 in f]
    first = set(SPHERE.faces[around[0]].tolist())
    opposite = next(k for k in around if len(first & set(SPHERE.faces[k].tolist())) == 1)
    fixed, report = repair(without(SPHERE, [around[0], opposite]))
    assert report.summary() == "6 edges still open (sliced with the non-zero rule)"
    assert len(fixed.faces) == 1222


def test_load_stl_repairs_and_warns_once_with_the_file_name(tmp_path):
    path = tmp_path / "sphere.stl"
    reversed_faces(SPHERE, 61).save_stl(path)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        mesh = load_stl(path)
    assert [(w.category, str(w.message)) for w in caught] == [
        (MeshWarning, f"{path}: repaired: 61 faces flipped")
    ]
    assert mesh.is_closed and mesh.volume == pytest.approx(SPHERE.volume, rel=1e-6)
    SPHERE.save_stl(path)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert load_stl(path).is_closed  # a clean file: no warning


def test_load_stl_refuses_a_mesh_of_only_degenerate_faces(tmp_path):
    path = tmp_path / "flat.stl"
    Mesh([[0, 0, 0], [1, 0, 0], [2, 0, 0]], [[0, 1, 2]]).save_stl(path)
    with pytest.raises(ModelError, match=r"flat.stl: the mesh has no faces with a non-zero area"):
        load_stl(path)


def test_vertices_a_little_apart_are_welded_far_from_the_origin():
    far = Mesh(SPHERE.vertices + [1000.0, -2000.0, 500.0], SPHERE.faces)
    jittered = soup(far)
    # every copy of a vertex moved by up to 2 µm: copies up to 4 µm apart, below tol / 2
    noise = np.random.default_rng(3).uniform(-2e-6, 2e-6, jittered.vertices.shape)
    fixed, report = repair(Mesh(jittered.vertices + noise, jittered.faces), tolerance=1e-5)
    assert not report.changed and len(fixed.vertices) == 614 and fixed.is_closed
    assert fixed.volume == pytest.approx(SPHERE.volume, rel=1e-6)


def test_exact_copies_are_one_point_with_their_first_and_last_index():
    from lipro_core.geometry.weld import exact_copies

    v = np.array(
        [[1, 2, 3], [0.0, 0, 0], [1, 2, 3], [-0.0, 0, 0], [1, 2, 3 + 1e-12], [0.0, 0, 0]],
        dtype=float,
    )
    for points in (v, v.astype(np.float32)):  # 1e-12 apart is one point in float32
        first, last, copy = exact_copies(points)
        # points in the order of their first index; -0.0 is not 0.0 here (the weld joins them)
        if points.dtype == np.float64:
            assert first.tolist() == [0, 1, 3, 4] and last.tolist() == [2, 5, 3, 4]
            assert copy.tolist() == [0, 1, 0, 2, 3, 1]
        else:
            assert first.tolist() == [0, 1, 3] and last.tolist() == [4, 5, 3]
            assert copy.tolist() == [0, 1, 0, 2, 0, 1]


def test_a_hash_collision_falls_back_to_the_exact_grouping(monkeypatch):
    from lipro_core.geometry import weld

    v = np.array([[1, 2, 3], [4, 5, 6], [1, 2, 3], [7, 8, 9]], dtype=np.float32)
    monkeypatch.setattr(weld, "_hashed", lambda p: np.zeros(len(p), dtype=np.uint64))
    first, last, copy = weld.exact_copies(v)
    assert first.tolist() == [0, 1, 3] and last.tolist() == [2, 1, 3]
    assert copy.tolist() == [0, 1, 0, 2]


def test_signed_zeros_and_float32_corners_weld_as_the_float64_mesh():
    # copies of the vertices at z = 0 written as -0.0 in some faces
    corners = soup(SPHERE).triangles.copy()
    corners[..., 2] -= corners[..., 2].min()
    zero = corners[..., 2] == 0.0
    corners[..., 2][zero & (np.arange(len(corners))[:, None] % 2 == 0)] = -0.0
    assert np.signbit(corners[..., 2][zero]).any() and not np.signbit(corners[..., 2][zero]).all()
    want, report = repair(Mesh(corners.reshape(-1, 3), np.arange(3 * 1224).reshape(-1, 3)))
    assert report == RepairReport(welded=3 * 1224 - 614) and len(want.vertices) == 614
    w32 = welded(corners.astype(np.float32).reshape(-1, 3))
    got, report32 = repair_welded(w32)
    assert report32 == report and np.array_equal(got.faces, want.faces)
    np.testing.assert_array_equal(got.vertices, want.vertices.astype(np.float32).astype(float))


def test_index_sort_is_a_stable_argsort_and_refuses_what_does_not_fit():
    from lipro_core.geometry.weld import dense, first_in, index_sort

    key = np.random.default_rng(20).integers(0, 1000, 5000)  # many repeats: stability counts
    s, order = index_sort(key, 10)
    np.testing.assert_array_equal(order, np.argsort(key, kind="stable"))
    np.testing.assert_array_equal(s, np.sort(key))
    assert index_sort(key, 52) is None  # 52 bits + 13 for 5000 indices > 64
    assert first_in(np.array([7, 3, 7, 3, 9, 7])).tolist() == [0, 1, 0, 1, 4, 0]
    assert dense(np.array([4, 0, 4, 2, 0])).tolist() == [2, 0, 2, 1, 0]
