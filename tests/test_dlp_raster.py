"""The dlp rasteriser: exact pixel-centre rule, holes, islands, anti-aliasing, orientation."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from lipro_dlp.raster import Rasterizer, orient, rasterize
from lipro_dlp.settings import SCHEMA
from PIL import Image

from lipro_core.errors import SettingsError
from lipro_core.section import ExPolygon, Section

PROFILES = Path(__file__).resolve().parents[1] / "lipro_core" / "profiles"


def settings(**values):
    return SCHEMA.resolve(("test", values))


def box(x0, y0, x1, y1):
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], float)


def ring(cx, cy, r, n=720):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.c_[cx + r * np.cos(t), cy + r * np.sin(t)]


def section(*expolygons, depth=None):
    return Section(0.025, 0, tuple(expolygons), tuple(depth or [0] * len(expolygons)))


def test_rectangle_lights_exactly_the_pixels_whose_centres_it_covers():
    s = settings(resolution_x=10, resolution_y=6, pixel_size=1.0)
    img = rasterize(section(ExPolygon(box(2, 1, 6, 4))), s)
    expected = np.zeros((6, 10), np.uint8)
    # y centres (H - i - 0.5): rows 2, 3, 4 have y = 3.5, 2.5, 1.5; x centres j + 0.5 for j = 2..5
    expected[2:5, 2:6] = 255
    assert img.dtype == np.uint8
    np.testing.assert_array_equal(img, expected)


def test_rectangle_with_edges_between_centres_at_a_fine_pixel():
    s = settings(resolution_x=1920, resolution_y=1080, pixel_size=0.05)
    # x from 10.52 to 21.04 mm: centres (j + 0.5) * 0.05 inside for j = 210 .. 420
    # y from 5.01 to 7.49 mm: centres (1080 - i - 0.5) * 0.05 inside for i = 930 .. 979
    img = rasterize(section(ExPolygon(box(10.52, 5.01, 21.04, 7.49))), s)
    rows, cols = np.nonzero(img)
    assert (rows.min(), rows.max(), cols.min(), cols.max()) == (930, 979, 210, 420)
    assert len(rows) == 50 * 211


def test_abutting_parts_share_no_pixel_and_leave_no_gap():
    s = settings(resolution_x=12, resolution_y=8, pixel_size=1.0)
    # the shared edge x = 5.5 and y = 4.5 run through pixel centres
    left = rasterize(section(ExPolygon(box(1, 1, 5.5, 7))), s)
    right = rasterize(section(ExPolygon(box(5.5, 1, 10, 7))), s)
    both = rasterize(section(ExPolygon(box(1, 1, 10, 7))), s)
    assert not np.any(left & right)
    np.testing.assert_array_equal(left | right, both)
    top = rasterize(section(ExPolygon(box(1, 4.5, 10, 7))), s)
    bottom = rasterize(section(ExPolygon(box(1, 1, 10, 4.5))), s)
    assert not np.any(top & bottom)
    np.testing.assert_array_equal(top | bottom, both)


def test_disc_area_is_within_one_ring_of_boundary_pixels():
    p, r = 0.05, 12.3
    s = settings(resolution_x=1920, resolution_y=1080, pixel_size=p)
    img = rasterize(section(ExPolygon(ring(48.0, 27.0, r, 2000))), s)
    lit = np.count_nonzero(img)
    exact = math.pi * r * r / p**2
    ring_pixels = 2 * math.pi * r / p
    assert abs(lit - exact) < ring_pixels
    assert abs(lit - exact) < 0.01 * exact


def test_tube_hole_is_dark_and_island_in_the_hole_is_lit():
    s = settings(resolution_x=400, resolution_y=300, pixel_size=0.1)
    cx, cy = 20.0, 15.0
    tube = ExPolygon(ring(cx, cy, 12), (ring(cx, cy, 8)[::-1],))
    island = ExPolygon(ring(cx, cy, 3))
    img = rasterize(section(tube, island, depth=[0, 1]), s)

    def at(x, y):  # the pixel whose centre is nearest (x, y)
        return img[int(300 - y / 0.1), int(x / 0.1)]

    assert at(cx + 10, cy) == 255  # in the tube wall
    assert at(cx + 6, cy) == 0  # in the hole
    assert at(cx, cy) == 255  # on the island
    assert at(cx + 13, cy) == 0  # outside
    lit = np.count_nonzero(img) * 0.01
    assert lit == pytest.approx(math.pi * (12**2 - 8**2 + 3**2), rel=0.01)


def test_empty_section_gives_a_black_image_of_the_display_size():
    img = rasterize(section(), settings(resolution_x=64, resolution_y=32))
    assert img.shape == (32, 64) and not img.any()


def test_antialias_gives_area_coverage_on_edges():
    s = settings(resolution_x=8, resolution_y=6, pixel_size=1.0, antialias=4)
    img = rasterize(section(ExPolygon(box(2, 1, 4.5, 3))), s)
    assert img[3, 2] == img[3, 3] == img[4, 2] == 255
    assert img[3, 4] == img[4, 4] == 128  # half covered: round(255 * 0.5)
    assert np.count_nonzero(img) == 6
    gamma = rasterize(section(ExPolygon(box(2, 1, 4.5, 3))), s.replace(gamma=2.0))
    assert gamma[3, 4] == round(255 * 0.25) and gamma[3, 2] == 255


def test_antialiased_disc_keeps_its_area():
    p, r = 0.05, 7.0
    s = settings(resolution_x=640, resolution_y=480, pixel_size=p, antialias=8)
    img = rasterize(section(ExPolygon(ring(16, 12, r, 4000))), s)
    assert img.sum() / 255 * p * p == pytest.approx(math.pi * r * r, rel=2e-4)
    assert 0 < np.count_nonzero((img > 0) & (img < 255)) < 2 * 2 * math.pi * r / p


def test_uniformity_mask_is_multiplied_in(tmp_path):
    mask = np.full((6, 10), 255, np.uint8)
    mask[:, 5:] = 128
    path = tmp_path / "mask.png"
    Image.fromarray(mask, "L").save(path)
    s = settings(resolution_x=10, resolution_y=6, pixel_size=1.0, uniformity_mask=str(path))
    img = rasterize(section(ExPolygon(box(2, 1, 8, 4))), s)
    assert img[3, 3] == 255 and img[3, 6] == 128 and img[0, 6] == 0
    wrong = tmp_path / "small.png"
    Image.fromarray(mask[:3], "L").save(wrong)
    with pytest.raises(SettingsError, match="small.png.*10×3 px, expected .* 10×6"):
        Rasterizer(s.replace(uniformity_mask=str(wrong)))


def test_mirror_and_rotate_are_applied_to_the_final_image():
    base = dict(resolution_x=10, resolution_y=6, pixel_size=1.0)
    sec = section(ExPolygon(box(0, 0, 3, 2)))  # lower left corner of the plate
    plain = rasterize(sec, settings(**base))
    assert plain[5, 0] == 255 and plain[0, 0] == 0
    np.testing.assert_array_equal(rasterize(sec, settings(**base, mirror_x=True)), plain[:, ::-1])
    np.testing.assert_array_equal(rasterize(sec, settings(**base, mirror_y=True)), plain[::-1])
    turned = rasterize(sec, settings(**base, image_rotate=90))
    assert turned.shape == (10, 6)
    np.testing.assert_array_equal(turned, np.rot90(plain))
    np.testing.assert_array_equal(
        rasterize(sec, settings(**base, image_rotate=180)), plain[::-1, ::-1]
    )


@pytest.mark.parametrize("antialias", [1, 4])
@pytest.mark.parametrize("rotate", [0, 90, 180, 270])
@pytest.mark.parametrize(
    ("mirror_x", "mirror_y"), [(False, False), (True, False), (False, True), (True, True)]
)
def test_rasterising_in_the_turned_frame_equals_turning_the_image(
    antialias, rotate, mirror_x, mirror_y
):
    base = dict(resolution_x=40, resolution_y=24, pixel_size=0.5, antialias=antialias)
    tri = np.array([[2.2, 1.3], [15.1, 3.7], [4.4, 10.6]])
    sec = section(ExPolygon(tri), ExPolygon(box(12.3, 6.1, 18.8, 11.2)))
    plain = orient(Rasterizer(settings(**base))(sec), rotate, mirror_x, mirror_y)
    flags = dict(image_rotate=rotate, mirror_x=mirror_x, mirror_y=mirror_y)
    turned = rasterize(sec, settings(**base, **flags))
    if antialias == 1:
        np.testing.assert_array_equal(turned, plain)
    else:  # sub-rows sample across the image rows, so turning moves the sampling direction
        diff = np.abs(turned.astype(int) - plain)
        assert diff.max() <= 255 // antialias
        assert int(turned.sum()) == pytest.approx(int(plain.sum()), rel=0.01)


def test_prusa_sl1_profile_images_are_portrait_as_the_sl1_expects():
    profile = tomllib.loads((PROFILES / "prusa-sl1.toml").read_text())
    s = SCHEMA.resolve(("prusa-sl1.toml", profile["settings"]), overrides=["antialias=1"])
    assert s.resolution_x * s.pixel_size == pytest.approx(120.96)
    assert s.resolution_y * s.pixel_size == pytest.approx(68.04)
    # a 1 mm square at the plate's origin; PrusaSlicer's SL1 PNG (portrait, mirror_x = 1):
    # row r from the top <-> x = 120.96 - (r + 0.5) p, column c <-> y = (c + 0.5) p
    img = rasterize(section(ExPolygon(box(0, 0, 1, 1))), s)
    assert img.shape == (2560, 1440)
    rows, cols = np.nonzero(img)
    n = math.ceil(1 / s.pixel_size - 0.5)  # pixels whose centre is below 1 mm
    assert (rows.min(), rows.max(), cols.min(), cols.max()) == (2560 - n, 2559, 0, n - 1)


def test_bundled_profiles_are_valid_dlp_settings():
    for name in ("generic-dlp", "prusa-sl1"):
        profile = tomllib.loads((PROFILES / f"{name}.toml").read_text())
        assert profile["technology"] == "dlp"
        s = SCHEMA.resolve((name, profile["settings"]))
        assert s.layer_height == 0.05
    generic = tomllib.loads((PROFILES / "generic-dlp.toml").read_text())["settings"]
    assert (generic["resolution_x"], generic["resolution_y"], generic["pixel_size"]) == (
        1920,
        1080,
        0.05,
    )
