"""transform(): fixed-axis x, then y, then z rotations (degrees), then a translation."""

from __future__ import annotations

import numpy as np
import pytest

from lipro_core.errors import ModelError
from lipro_core.geometry import Mesh, polygon, rectangle, sweep, transform
from lipro_core.geometry.transform import rotation_matrix


def test_z_90_maps_x_to_y():
    np.testing.assert_allclose(transform([[1, 0, 0]], 0, 0, 90), [[0, 1, 0]], atol=1e-15)


def test_single_axis_rotations_follow_the_right_hand_rule():
    np.testing.assert_allclose(transform([[0, 1, 0]], 90, 0, 0), [[0, 0, 1]], atol=1e-15)
    np.testing.assert_allclose(transform([[0, 0, 1]], 0, 90, 0), [[1, 0, 0]], atol=1e-15)


def test_order_is_x_then_y_then_z_about_fixed_axes():
    # x 90 takes +y to +z; y 90 then takes +z to +x; z 90 then takes +x to +y
    np.testing.assert_allclose(transform([[0, 1, 0]], 90, 90, 90), [[0, 1, 0]], atol=1e-15)
    # the reverse order (z, then y, then x) takes +y to -x, -x to +z, +z to -y
    rx, ry, rz = rotation_matrix(90, 0, 0), rotation_matrix(0, 90, 0), rotation_matrix(0, 0, 90)
    np.testing.assert_allclose(rotation_matrix(90, 90, 90), rz @ ry @ rx)
    np.testing.assert_allclose(rx @ ry @ rz @ [0, 1, 0], [0, -1, 0], atol=1e-15)


def test_translation_after_rotation():
    np.testing.assert_allclose(transform([[1, 0, 0]], 0, 0, 90, 5, 6, 7), [[5, 7, 7]], atol=1e-15)


def test_2d_points_stay_2d_in_plane_and_lift_otherwise():
    sq = polygon(1, 4)
    out = transform(sq, 0, 0, 90, 1, 0)
    assert out.shape == (4, 2)
    np.testing.assert_allclose(out[0], [1, 1], atol=1e-15)
    up = transform(sq, 90, 0, 0)
    assert up.shape == (4, 3)
    np.testing.assert_allclose(up[1], [0, 0, 1], atol=1e-15)


def test_triangle_soup_shape_is_kept():
    soup = np.zeros((5, 3, 3))
    assert transform(soup, 10, 20, 30, 1, 2, 3).shape == (5, 3, 3)


def test_mesh_keeps_volume_closedness_and_orientation():
    part = sweep(rectangle(2, 1), rectangle(2, 1), [[0, 0, 0], [0, 0, 10]])
    moved = transform(part, 33, -71, 250, 4, 5, 6)
    assert isinstance(moved, Mesh) and moved.is_closed
    assert np.isclose(moved.volume, part.volume)  # positive: nothing mirrored
    np.testing.assert_array_equal(moved.faces, part.faces)


def test_papers_impeller_blade_lines():
    blade = sweep(rectangle(4, 1), rectangle(2, 0.5), [[0, 0, 0], [0, 0, 27.5]], -20)
    part2 = transform(blade, 0, 270, 0, 37.5, 0, 1)
    # Ry(270) takes local +z to world -x: the blade runs from x = 37.5 in to x = 10
    b = part2.bounds
    np.testing.assert_allclose([b[0, 0], b[1, 0]], [10, 37.5], atol=1e-12)
    np.testing.assert_allclose([b[0, 2], b[1, 2]], [-1, 3], atol=1e-12)  # local x -> world z, +1
    blades = [transform(part2, 0, 0, i * 30, 0, 0, 0) for i in range(12)]
    tips = np.array([m.vertices[np.argmax(np.hypot(*m.vertices[:, :2].T))] for m in blades])
    angles = np.degrees(np.arctan2(tips[:, 1], tips[:, 0]))
    base = angles[0]
    np.testing.assert_allclose((angles - base) % 360, (np.arange(12) * 30) % 360, atol=1e-9)
    assert all(np.isclose(m.volume, blade.volume) and m.is_closed for m in blades)


@pytest.mark.parametrize("obj", ["text", [[1, 2, 3, 4]], 5])
def test_bad_objects(obj):
    with pytest.raises(ModelError, match="transform"):
        transform(obj, 0, 0, 0)


def test_bad_angle():
    with pytest.raises(ModelError, match="finite"):
        transform([[0, 0, 0]], float("nan"))
