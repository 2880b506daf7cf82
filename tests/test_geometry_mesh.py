"""Mesh: validation, triangle soups, merge, volume/bounds/closedness, STL round trips."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from lipro_core.errors import ModelError
from lipro_core.geometry import Mesh, load_stl, polygon, sweep
from lipro_core.geometry.mesh import MeshWarning

CUBE = sweep(polygon(np.sqrt(2) / 2, 4, 45), polygon(np.sqrt(2) / 2, 4, 45), [[0, 0, 0], [0, 0, 1]])


def test_unit_cube_properties():
    assert np.isclose(CUBE.volume, 1.0)
    np.testing.assert_allclose(CUBE.bounds, [[-0.5, -0.5, 0], [0.5, 0.5, 1]], atol=1e-12)
    assert CUBE.is_closed and CUBE.boundary_edges == 0
    assert CUBE.triangles.shape == (12, 3, 3)
    flipped = Mesh(CUBE.vertices, CUBE.faces[:, ::-1])
    assert np.isclose(flipped.volume, -1.0)


def test_nan_and_out_of_range_are_model_errors():
    with pytest.raises(ModelError, match="vertex 1 has a NaN"):
        Mesh([[0, 0, 0], [np.nan, 0, 0], [0, 1, 0]], [[0, 1, 2]])
    with pytest.raises(ModelError, match="face index 3 is out of range 0..2"):
        Mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 3]])
    with pytest.raises(ModelError, match="triangle 0 has a NaN"):
        Mesh.from_triangles([[[0, 0, 0], [1, 0, np.inf], [0, 1, 0]]])


def test_triangle_soup_is_merged_into_a_closed_mesh():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a closed soup raises no warning
        m = Mesh.from_triangles(CUBE.triangles)
    assert len(m.vertices) == 8 and m.is_closed and np.isclose(m.volume, 1.0)


def test_zero_area_faces_are_dropped_with_a_warning():
    soup = np.concatenate([CUBE.triangles, [[[0, 0, 0], [0.25, 0, 0], [0.5, 0, 0]]]])
    with pytest.warns(MeshWarning, match="dropped 1 zero-area faces"):
        m = Mesh.from_triangles(soup, source="soup")
    assert len(m.faces) == 12


def test_open_mesh_is_kept_with_a_boundary_edge_count():
    with pytest.warns(MeshWarning, match=r"box: the mesh is not closed: 4 edges"):
        m = Mesh.from_triangles(CUBE.triangles[2:], source="box")  # one side quad missing
    assert len(m.faces) == 10 and not m.is_closed


def test_binary_and_ascii_stl_round_trip(tmp_path):
    for ascii_ in (False, True):
        path = tmp_path / f"cube_{ascii_}.stl"
        CUBE.save_stl(path, ascii=ascii_)
        back = load_stl(path)
        assert back.is_closed and np.isclose(back.volume, 1.0, rtol=1e-6)
        assert len(back.vertices) == 8 and len(back.faces) == 12
    assert (tmp_path / "cube_True.stl").read_bytes().startswith(b"solid")
    assert (tmp_path / "cube_False.stl").stat().st_size == 84 + 50 * 12


def test_stl_errors(tmp_path):
    with pytest.raises(ModelError, match="no such file"):
        load_stl(tmp_path / "none.stl")
    empty = tmp_path / "empty.stl"
    empty.write_bytes(b"")
    with pytest.raises(ModelError, match="is empty"):
        load_stl(empty)
    CUBE.save_stl(tmp_path / "cut.stl")
    cut = tmp_path / "cut.stl"
    cut.write_bytes(cut.read_bytes()[:-10])
    with pytest.raises(ModelError, match="truncated or corrupt"):
        load_stl(cut)


def test_an_open_stl_is_closed_and_warns_with_the_file_name(tmp_path):
    path = tmp_path / "open.stl"
    Mesh(CUBE.vertices, CUBE.faces[1:]).save_stl(path)
    with pytest.warns(MeshWarning, match=r"open.stl: repaired: 1 hole closed \(3 edges\)$"):
        mesh = load_stl(path)
    assert mesh.is_closed and mesh.volume == pytest.approx(CUBE.volume)


def test_validated_on_an_indexed_mesh():
    needle = np.vstack([CUBE.faces, [[0, 1, 1]], [[0, 2, 0]]])  # two faces of zero area
    with pytest.warns(MeshWarning, match="part 3: dropped 2 zero-area faces"):
        clean = Mesh(CUBE.vertices, needle).validated("part 3")
    assert len(clean.faces) == 12 and clean.is_closed
    with (
        pytest.warns(MeshWarning, match="dropped 1"),
        pytest.raises(ModelError, match="no faces with a non-zero area"),
    ):
        Mesh(CUBE.vertices, [[2, 2, 3]]).validated()
