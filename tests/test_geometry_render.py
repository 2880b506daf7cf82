"""The documentation renderer: flat-shaded PNGs of meshes (Pillow, painter's algorithm)."""

from __future__ import annotations

import numpy as np
from PIL import Image

from lipro_core.geometry import polygon, rectangle, sweep, transform
from lipro_core.geometry.render import PALETTE, render, view_axes

CUBE = sweep(polygon(np.sqrt(2) / 2, 4, 45), polygon(np.sqrt(2) / 2, 4, 45), [[0, 0, 0], [0, 0, 1]])


def test_view_axes_are_a_right_handed_frame():
    ax = view_axes(30, -60)
    np.testing.assert_allclose(ax @ ax.T, np.eye(3), atol=1e-12)
    assert np.isclose(np.linalg.det(ax), 1)
    np.testing.assert_allclose(view_axes(90, -90), [[1, 0, 0], [0, 1, 0], [0, 0, 1]], atol=1e-12)


def test_top_view_of_a_cube_is_a_centred_square(tmp_path):
    path = tmp_path / "cube.png"
    render(CUBE, path, size=(200, 100), elev=90, azim=-90)
    img = np.asarray(Image.open(path).convert("RGB")).astype(int)
    assert img.shape == (100, 200, 3)
    ink = (255 - img).max(axis=2) > 64  # ignore the antialiasing fringe
    rows, cols = np.flatnonzero(ink.any(axis=1)), np.flatnonzero(ink.any(axis=0))
    # the unit square fills 90 % of the 100 px height, centred at (100, 50)
    assert abs(ink.sum() - 90 * 90) < 0.04 * 90 * 90
    assert abs((cols[0] + cols[-1]) / 2 - 99.5) <= 1 and abs((rows[0] + rows[-1]) / 2 - 49.5) <= 1
    top = img[50, 100]  # the top face: the first palette colour, shaded, bluish
    assert top[2] > top[0] and top[2] > top[1]


def test_several_meshes_get_their_own_colours(tmp_path):
    path = tmp_path / "two.png"
    bar = transform(sweep(rectangle(1, 1), rectangle(1, 1), [[0, 0, 0], [0, 0, 1]]), 0, 0, 0, 3)
    render([CUBE, bar], path, size=(300, 100), elev=90, azim=-90)
    img = np.asarray(Image.open(path).convert("RGB")).astype(int)
    left, right = img[50, 75], img[50, 225]
    hue = [np.argmax(PALETTE[0]), np.argmax(PALETTE[1])]
    assert np.argmax(left) == hue[0] and np.argmax(right) == hue[1]
