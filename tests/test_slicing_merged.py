"""The Slicer cuts all components in one pass (cut_labelled): the same rings as one cut each."""

import warnings
from types import SimpleNamespace

import meshes as M
import numpy as np
import pytest

from lipro_core.section import EPS, combine, cut, cut_labelled, xsect
from lipro_core.section.cut import link, successors
from lipro_core.slicing import Slicer, _Index


def model(*parts):
    return SimpleNamespace(components=[SimpleNamespace(mesh=m, op=op) for m, op in parts])


def parts():
    return (
        (M.tube(20.0, 15.0, 10.0, n=48, levels=7), 1),
        (M.cylinder(2.0, 12.0, n=24, center=(17.5, 0.0), z0=-1.0), -1),
        (M.twisted(M.ngon(5.0, 8), 10.0, 120.0, 12), 1),
        (M.box(-30, -30, 4, 30, 30, 6), 2),
        (M.box(-1, -1, 0, 1, 1, 8), 1),
    )


def crossing(mesh, h):
    """The mesh's triangles that can cross the plane h, in its own order."""
    tz = mesh.vertices[mesh.faces][:, :, 2]
    return mesh.faces[(tz.min(axis=1) < h - EPS) & (tz.max(axis=1) >= h - EPS)]


def test_labelled_cut_gives_each_mesh_its_own_rings_in_order():
    meshes = [m for m, _ in parts()]
    merged = _Index(meshes)
    for h in (0.05, 2.5, 4.0, 5.0, 7.77, 9.999):
        faces, labels, _ = merged.at(h)
        rings, ring_label, open_label = cut_labelled(merged.vertices, faces, labels, h)
        assert len(open_label) == 0
        for i, mesh in enumerate(meshes):
            alone, n_open = cut(mesh.vertices, crossing(mesh, h), h)
            mine = [r for r, lab in zip(rings, ring_label, strict=True) if lab == i]
            assert n_open == 0 and len(mine) == len(alone)
            for a, b in zip(mine, alone, strict=True):
                np.testing.assert_array_equal(a, b)


def test_the_layer_table_gives_each_layer_the_scans_faces_in_order():
    meshes = [m for m, _ in parts()]
    heights = [0.05 + 0.25 * k for k in range(44)] + [12.0]  # 12.0: above every face
    table, scan = _Index(meshes, heights), _Index(meshes, heights)
    table.layer(0)  # the first layer asked for is a scan; the table comes with the second
    sizes = []
    for k, h in enumerate(heights):
        faces, labels, _ = table.layer(k)
        want_faces, want_labels, _ = scan.at(h)
        np.testing.assert_array_equal(faces, want_faces)
        np.testing.assert_array_equal(labels, want_labels)
        tz = table.vertices[faces][:, :, 2]
        assert ((tz.min(axis=1) < h - EPS) & (tz.max(axis=1) >= h - EPS)).all()
        sizes.append(len(faces))
    assert table.sorted and sizes[-1] == 0 and min(sizes[:-1]) > 0
    # built a chunk of layers at a time: 45 layers are chunks 0 (32 layers) and 1 (13)
    assert sorted(table.chunks) == [0, 1]
    for i, (members, first) in table.chunks.items():
        assert members.dtype == np.int32
        mine = sizes[i * table.chunk : (i + 1) * table.chunk]
        assert first.tolist() == np.cumsum([0, *mine]).tolist() and first[-1] == len(members)


def test_a_far_layer_builds_only_its_own_chunk_of_the_table():
    meshes = [m for m, _ in parts()]
    heights = [0.05 + 0.1 * k for k in range(99)]
    table, scan = _Index(meshes, heights), _Index(meshes, heights)
    table.layer(0)  # the scan
    for k in (70, 64, 95, 31):
        faces, labels, _ = table.layer(k)
        want_faces, want_labels, _ = scan.at(heights[k])
        np.testing.assert_array_equal(faces, want_faces)
        np.testing.assert_array_equal(labels, want_labels)
    assert sorted(table.chunks) == [0, 2]  # 31 is in chunk 0, the others in chunk 2
    assert len(table.chunks[2][1]) == 33 and len(table.chunks[0][1]) == 33


def test_slicer_sections_equal_xsect_of_the_component_meshes():
    ps = parts()
    s = Slicer(model(*ps), 0.25)
    meshes, ops = [m for m, _ in ps], [op for _, op in ps]
    for k in range(len(s)):
        got, want = s.section(k), xsect(meshes, ops, s.cut_z(k), k)
        assert (got.depth, got.parent) == (want.depth, want.parent)
        for a, b in zip(got.expolygons, want.expolygons, strict=True):
            np.testing.assert_array_equal(a.contour, b.contour)
            assert len(a.holes) == len(b.holes)
    # the intersection slab keeps 4 < z < 6; the last union adds a 2x2 post up to z = 8
    zs = [s.cut_z(k) for k in range(len(s))]
    post = [k for k, z in enumerate(zs) if z < 4 or 6 < z < 8]
    assert [s.section(k).area for k in post] == pytest.approx([4.0] * len(post))
    empty = [k for k in range(len(s)) if s.section(k).is_empty]
    assert empty == [k for k, z in enumerate(zs) if z > 8]
    assert all(s.section(k).area > 100 for k, z in enumerate(zs) if 4 < z < 6)


def test_open_chains_are_reported_for_their_own_component():
    b = M.box(0, 0, 0, 1, 1, 2)
    holed = type(b)(b.vertices, b.faces[1:])
    s = Slicer(model((M.box(-3, -3, 0, 3, 3, 2), 1), (M.box(5, 5, 0, 6, 6, 2), 1), (holed, 1)), 0.5)
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        areas = [x.area for x in s]
    assert [str(w.message).split(" is")[0] for w in rec] == ["component 2"]
    assert areas == pytest.approx([37.0] * 4)


def test_successors_fast_path_equals_the_general_pairing():
    rng = np.random.default_rng(3)
    for _ in range(50):
        n = int(rng.integers(1, 40))
        start = rng.integers(0, 25, n)
        end = rng.integers(0, 25, n)
        got = successors(start, end)
        # the general rule: the k-th segment ending on an edge pairs with the k-th starting on it
        want = np.full(n, -1)
        for e in np.unique(end):
            enders, starters = np.flatnonzero(end == e), np.flatnonzero(start == e)
            for a, b in zip(enders, starters, strict=False):
                want[a] = b
        np.testing.assert_array_equal(got, want)


def test_chain_drops_repeated_points_and_open_chains():
    # a square whose corner (1, 0) is repeated by an on-plane vertex, plus an open 2-chain
    start = np.array([0, 1, 2, 3, 4, 10, 11])
    end = np.array([1, 2, 3, 4, 0, 11, 12])
    pts = np.array([[0, 0], [1, 0], [1, 0], [1, 1], [0, 1], [5, 5], [6, 6]], float)
    rings, first, open_first = link(start, end, pts)
    assert len(rings) == 1
    np.testing.assert_array_equal(rings[0], [[0, 0], [1, 0], [1, 1], [0, 1]])
    assert first.tolist() == [0] and open_first.tolist() == [5]


def test_combine_accepts_components_without_rings():
    sq = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    assert combine([([sq], 1), ([], 1), ([], -1)], 0.0).area == pytest.approx(1.0)
