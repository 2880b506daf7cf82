"""Layer previews, contact sheets and DLP bitmaps (lipro_sim.preview)."""

from __future__ import annotations

import numpy as np
import pytest
from lipro_sim import preview
from lipro_sim.preview import (
    CAPTION_H,
    COLOURS,
    MARGIN,
    SECTION_FILL,
    contact_sheet,
    nice_length,
    render_bitmap,
    render_deposition,
    render_layer,
    sheet_layers,
)
from test_sim_deposition import S, W, section, solid_square_paths, square

from lipro_core.section import ExPolygon


def mm_to_px(img_scale, x, y, box):
    """Pixel of (x, y) mm in a render_layer picture of ``box`` at ``img_scale`` px/mm."""
    return (
        int(MARGIN + (x - box[0]) * img_scale),
        int(CAPTION_H + MARGIN + (box[3] - y) * img_scale),
    )


def test_nice_lengths_follow_1_2_5():
    assert [nice_length(t) for t in (0.7, 1.0, 3.3, 7.9, 19.0, 64.0)] == [
        0.5,
        1.0,
        2.0,
        5.0,
        10.0,
        50.0,
    ]


def test_layer_picture_shows_each_kind_in_its_colour():
    box = (-1.0, -1.0, 21.0, 21.0)
    sec = section(ExPolygon(square(0, 0, 20, 20), (square(8, 8, 12, 12, ccw=False),)))
    paths = [p for p in solid_square_paths() if p.kind != "solid_infill"]
    img = render_layer(sec, paths, index=3, z=0.8, bounds=box, scale=20.0)
    side = 22 * 20 + 2 * MARGIN
    assert img.size == (side, CAPTION_H + side + 16 + 34)  # one legend row, then the scale bar
    px = img.load()
    # the external perimeter's centre line runs at x = W/2, the next loop S further in
    assert px[mm_to_px(20, W / 2, 10, box)] == COLOURS["external_perimeter"]
    assert px[mm_to_px(20, W / 2 + S, 10, box)] == COLOURS["perimeter"]
    assert px[mm_to_px(20, 5, 5, box)] == SECTION_FILL  # no infill drawn: section shows
    assert px[mm_to_px(20, 10, 10, box)] == preview.BACKGROUND  # the hole
    assert px[mm_to_px(20, -0.5, 10, box)] == preview.BACKGROUND  # outside the part


def test_beads_are_drawn_at_a_fraction_of_their_width():
    box = (0.0, 0.0, 10.0, 10.0)
    line = [p for p in solid_square_paths(size=10, loops=0) if p.kind == "solid_infill"]
    img = render_layer(None, line, bounds=box, scale=40.0, bead=1.0)
    col = mm_to_px(40, 5, 0, box)[0]
    column = np.asarray(img)[:, col]
    painted = np.all(column == COLOURS["solid_infill"], axis=1).sum()
    rows = len(np.arange(0.2035, 10 - 0.2035, 0.407))  # the zigzag's lines
    assert painted == pytest.approx(rows * W * 40, rel=0.08)


def test_empty_layer_still_renders_with_caption_and_scale():
    img = render_layer(None, [], index=0, z=0.2)
    assert img.width >= 240 and img.mode == "RGB"


def test_contact_sheet_is_a_grid():
    from PIL import Image

    pics = [Image.new("RGB", (50, 40), (k * 40, 0, 0)) for k in range(5)]
    sheet = contact_sheet(pics, columns=3, gap=2)
    assert sheet.size == (3 * 50 + 4 * 2, 2 * 40 + 3 * 2)
    assert sheet.getpixel((2 + 52 + 10, 2 + 10)) == (40, 0, 0)  # second picture, first row
    assert sheet.getpixel((2 + 52 + 10, 2 + 42 + 10)) == (160, 0, 0)  # fifth, second row


def test_sheet_layers_spread_first_to_last():
    assert sheet_layers(100, 5) == [0, 25, 50, 74, 99]
    assert sheet_layers(3, 12) == [0, 1, 2]
    assert sheet_layers(0) == []


def test_dlp_bitmap_keeps_pixels_and_reduces_by_whole_factors():
    bitmap = np.zeros((100, 200), np.uint8)
    bitmap[20:40, 50:150] = 255
    img = render_bitmap(bitmap, 0.05, index=1, z=0.1)
    assert img.info["body_top"] == CAPTION_H + 18  # the caption wraps to a second line
    x0, y0 = MARGIN, img.info["body_top"] + MARGIN
    assert img.getpixel((x0 + 50, y0 + 20)) == (255, 255, 255)
    assert img.getpixel((x0 + 49, y0 + 20)) == (0, 0, 0)
    assert img.getpixel((x0 + 150, y0 + 39)) == (0, 0, 0)
    big = render_bitmap(np.full((1080, 1920), 255, np.uint8), 0.05, max_size=1000)
    assert big.width == 960 + 2 * MARGIN  # reduced by 2
    assert big.getpixel((MARGIN + 5, big.info["body_top"] + MARGIN + 5)) == (255, 255, 255)


def test_legend_wraps_to_the_picture_width():
    fnt = preview.font(11)
    entries = [(k.replace("_", " "), c) for k, c in COLOURS.items()]
    rows = preview._legend_rows(entries, fnt, 320)
    assert len(rows) >= 2 and sum(len(r) for r in rows) == len(COLOURS)
    assert all(x + 24 + fnt.getlength(label) <= 320 for r in rows for label, _, x in r[1:])


def test_deposition_map_paints_each_raster_pixel():
    sec = section(ExPolygon(square(0, 0, 20, 20)))
    paths = solid_square_paths(drop=(1,))
    img = render_deposition(sec, paths, 0.025, index=4)
    from lipro_sim.deposition import deposition_metrics

    m = deposition_metrics(sec, paths, 0.025)
    rgb = np.asarray(img)[img.info["body_top"] : img.height - 50]  # no caption, no legend
    colours = dict(preview.MAP_COLOURS)
    red = np.all(rgb == colours["uncovered"], axis=-1).sum()
    assert red * 0.025**2 == pytest.approx(m["uncovered_mm2"])
    grey = np.all(rgb == colours["covered"], axis=-1).sum()
    assert grey * 0.025**2 == pytest.approx(m["deposit_mm2"] - m["overlap_mm2"], abs=0.01)


def test_every_path_kind_has_its_own_colour():
    from lipro_core.toolpath import PATH_KINDS

    assert set(PATH_KINDS) <= set(COLOURS)
    assert len(set(COLOURS.values())) == len(COLOURS)
    assert preview.OTHER not in COLOURS.values()


def test_gap_fill_and_thin_wall_are_drawn_and_listed_in_the_legend():
    from lipro_core.toolpath import Path

    box = (-1.0, -1.0, 21.0, 21.0)
    sec = section(ExPolygon(square(0, 0, 20, 20)))
    paths = [
        Path("external_perimeter", square(0.2, 0.2, 19.8, 19.8), 0.4, 0.2, 30, closed=True),
        Path("gap_fill", np.array([[5.0, 2.0], [5.0, 18.0]]), 0.3, 0.2, 20),
        Path("thin_wall", np.array([[15.0, 2.0], [15.0, 18.0]]), 0.5, 0.2, 20),
    ]
    img = render_layer(sec, paths, bounds=box, scale=20.0)
    px = img.load()
    assert px[mm_to_px(20, 5, 10, box)] == COLOURS["gap_fill"]
    assert px[mm_to_px(20, 15, 10, box)] == COLOURS["thin_wall"]
    assert px[mm_to_px(20, 10, 10, box)] == SECTION_FILL  # between them: nothing laid
    # the legend (one row, under the drawing) has a swatch per kind, in PATH_KINDS order
    side = 22 * 20 + 2 * MARGIN
    rows = preview._legend_rows(
        [("external perimeter", 0), ("gap fill", 0), ("thin wall", 0)], preview.font(11), side
    )
    assert len(rows) == 1
    y = CAPTION_H + side + 4 + 8
    swatches = [px[x + 6, y] for _, _, x in rows[0]]
    assert swatches == [COLOURS[k] for k in ("external_perimeter", "gap_fill", "thin_wall")]
