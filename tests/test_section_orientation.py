"""Orientation-free cut of shells whose winding is not trusted (issue 15).

Meshes here skip repair (a Mesh straight into a Component), so the faces reversed stay
reversed: the cut must chain them anyway and orient the loops by nesting.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from meshes import box, concat, reversed_faces, tube, uv_sphere

from lipro_core.geometry.mesh import Mesh
from lipro_core.geometry.shells import loose_shells
from lipro_core.model import Component, Model
from lipro_core.section import cut, signed_area
from lipro_core.slicing import Slicer

SPHERE = uv_sphere(10.0, center=(0.0, 0.0, 10.0))  # 1224 faces


def flipped(mesh: Mesh) -> Mesh:
    return Mesh(mesh.vertices, mesh.faces[:, ::-1].copy())


def areas(mesh: Mesh, layer_height: float = 0.2) -> list[float]:
    """Every layer's Section area of the mesh as the only component (no warning allowed)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        s = Slicer(Model((Component(mesh),)), layer_height)
        return [s.section(k).area for k in range(len(s))]


def test_sealed_meshes_are_trusted():
    assert loose_shells(SPHERE.faces) is None
    assert loose_shells(concat(box(0, 0, 0, 1, 1, 1), tube(5, 3, 2)).faces) is None


def test_two_sealed_boxes_touching_along_an_edge_stay_trusted():
    """The shared edge has four faces, two of each box, each pair both ways: sealed."""
    a, b = box(0, 0, 0, 1, 1, 1), box(1, 1, 0, 2, 2, 1)
    v = np.vstack([a.vertices, b.vertices])
    fb = b.faces + len(a.vertices)
    # weld b's corner column (1, 1, z) onto a's, so the vertical edge is one edge
    same = {j: i for j in range(len(b.vertices)) for i in range(len(a.vertices))
            if np.array_equal(b.vertices[j], a.vertices[i])}  # fmt: skip
    for j, i in same.items():
        fb[fb == j + len(a.vertices)] = i
    touching = Mesh(v, np.vstack([a.faces, fb]))
    assert len(same) == 2
    assert loose_shells(touching.faces) is None
    bad = Mesh(v, np.vstack([a.faces, fb[:, ::-1]]))  # b inside out: still consistent
    assert loose_shells(bad.faces) is None
    twisted = reversed_faces(Mesh(v, np.vstack([a.faces, fb])), 1, seed=3)
    shells = loose_shells(twisted.faces)
    assert shells is not None and len(set(shells.tolist()) - {-1}) == 1


def test_loose_shells_names_the_shell_of_every_untrusted_face():
    cube = box(0, 0, 0, 1, 1, 1)
    n = len(cube.faces)
    two = concat(cube, reversed_faces(box(3, 0, 0, 4, 1, 1), 1))
    shells = loose_shells(two.faces)
    assert shells.tolist() == [-1] * n + [n] * n  # the second box's first face is n
    assert loose_shells(flipped(cube).faces) is None  # inside out, but consistent: sealed
    open_box = Mesh(cube.vertices, cube.faces[1:])
    assert loose_shells(open_box.faces).tolist() == [0] * (n - 1)  # an open shell is loose


@pytest.mark.parametrize("count", [1, 5, 367])  # 367 of 1224: 30 %
def test_reversed_faces_give_the_rings_of_the_clean_sphere(count):
    bad = reversed_faces(SPHERE, count)
    shells = loose_shells(bad.faces)
    assert shells is not None and set(shells.tolist()) == {0}
    for z in (0.5, 4.1, 10.0, 13.7, 19.6):
        clean, n_open = cut(SPHERE.vertices, SPHERE.faces, z)
        got, bad_open = cut(bad.vertices, bad.faces, z, shells=shells)
        assert n_open == bad_open == 0
        assert len(got) == len(clean) == 1
        # the same points, in the same cyclic order and direction
        a, b = clean[0], got[0]
        start = int(np.flatnonzero((b == a[0]).all(axis=1))[0])
        assert np.array_equal(np.roll(b, -start, axis=0), a)


@pytest.mark.parametrize("count", [1, 5, 367])
def test_reversed_faces_slice_as_the_clean_sphere(count):
    clean = areas(SPHERE)
    assert len(clean) == 100
    assert areas(reversed_faces(SPHERE, count)) == pytest.approx(clean, abs=1e-5)
    assert areas(flipped(SPHERE)) == pytest.approx(clean, abs=1e-5)  # inside out


def test_overlapping_shells_stay_a_union():
    """Two overlapping boxes in one mesh, faces of both reversed: 100 + 100 - 25 mm²."""
    a, b = box(0, 0, 0, 10, 10, 5), box(5, 5, 0, 15, 15, 5)
    two = concat(reversed_faces(a, 3), reversed_faces(b, 5, seed=2))
    assert set(loose_shells(two.faces).tolist()) == {0, len(a.faces)}
    assert areas(two, 1.0) == pytest.approx([175.0] * 5, abs=1e-9)
    s = Slicer(Model((Component(two),)), 1.0).section(2)
    assert len(s.expolygons) == 1 and s.expolygons[0].holes == ()


def test_a_shell_inside_a_hollow_shell():
    """A tube (one shell: outer and inner wall) with a box standing in its bore, faces of
    both reversed: the tube's inner loop is a hole, the box inside it solid."""
    ring = tube(10.0, 6.0, 4.0, n=64)
    post = box(-2, -2, 0, 2, 2, 4)
    clean = areas(concat(ring, post), 1.0)
    both = concat(reversed_faces(ring, 100), reversed_faces(post, 5))
    assert areas(both, 1.0) == pytest.approx(clean, abs=1e-9)
    s = Slicer(Model((Component(both),)), 1.0).section(1)
    shapes = sorted((len(e.holes), signed_area(e.contour)) for e in s.expolygons)
    ngon = 64 / 2 * np.sin(2 * np.pi / 64)  # area of the unit-radius 64-gon
    assert [h for h, _ in shapes] == [0, 1]
    assert [a for _, a in shapes] == pytest.approx([16.0, ngon * 10.0**2], abs=1e-5)
    assert clean[1] == pytest.approx(ngon * (10.0**2 - 6.0**2) + 16.0, abs=1e-5)


def test_a_sealed_cavity_keeps_its_winding_in_a_loose_shell():
    """A ball with a spherical cavity: the outer shell reversed (loose), the cavity sealed
    and inward; the cavity stays a hole."""
    outer = reversed_faces(SPHERE, 40)
    cavity = flipped(uv_sphere(5.0, center=(0.0, 0.0, 10.0)))
    got = areas(concat(outer, cavity))
    want = areas(concat(SPHERE, cavity))
    assert got == pytest.approx(want, abs=1e-5)
    assert got[50] < areas(SPHERE)[50] - 70  # the cavity's section (~78 mm²) is a hole


def write_stl(path, mesh: Mesh) -> None:
    """A binary STL of the mesh's triangles (normals left 0)."""
    tri = mesh.vertices[mesh.faces].astype("<f4")
    rec = np.zeros(len(tri), dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
    rec["v"] = tri
    with open(path, "wb") as fh:
        fh.write(b"\0" * 80 + np.uint32(len(tri)).tobytes() + rec.tobytes())


def test_an_stl_repair_leaves_non_manifold_slices_as_the_clean_sphere(tmp_path):
    """A sphere with a fin disk across its equator, 300 faces reversed: repair drops the
    fin but closes both halves with the same cap, so the equator edges keep four faces and
    no shell is sealed; the orientation-free cut still gives the clean sphere's layers."""
    from lipro_core.geometry.mesh import MeshWarning, load_stl

    ball = uv_sphere(10.0, center=(0.0, 0.0, 10.0))
    equator = np.arange(8 * 36, 9 * 36)  # latitude row 9 of 17: z = 10
    assert np.allclose(ball.vertices[equator, 2], 10.0)
    v = np.vstack([ball.vertices, [[0.0, 0.0, 10.0]]])
    fin = np.c_[np.full(36, len(ball.vertices)), equator, np.roll(equator, -1)]
    write_stl(tmp_path / "fin.stl", Mesh(v, np.vstack([reversed_faces(ball, 300).faces, fin])))
    with pytest.warns(MeshWarning, match="300 faces flipped"):
        mesh = load_stl(tmp_path / "fin.stl")
    assert loose_shells(mesh.faces) is not None  # the cut takes the orientation-free path
    clean = Mesh(ball.vertices.astype("<f4").astype(float), ball.faces)  # as the STL stores it
    assert areas(mesh) == pytest.approx(areas(clean), abs=1e-5)


def test_a_mesh_keeps_its_loose_shells_through_pickling():
    import pickle

    bad = reversed_faces(SPHERE, 5)
    want = loose_shells(bad.faces)
    assert (want >= 0).all() and len(set(want.tolist())) == 1  # one shell, all of it loose
    np.testing.assert_array_equal(bad.loose_shells, want)
    copy = pickle.loads(pickle.dumps(bad))
    assert "loose_shells" in vars(copy)  # a worker process does not compute it again
    np.testing.assert_array_equal(copy.loose_shells, want)
    assert SPHERE.loose_shells is None
