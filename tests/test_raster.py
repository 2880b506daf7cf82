"""The core rasteriser: one pixel-centre rule for DLP's images and the sim's masks."""

import numpy as np
import shapely

from lipro_core.raster import (
    Grid,
    coverage_runs,
    expand,
    polygon_edges,
    ring_edges,
    section_mask,
    winding,
    winding_block,
)
from lipro_core.section import ExPolygon, Section


def square(x0, y0, x1, y1, ccw=True):
    r = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], float)
    return r if ccw else r[::-1].copy()


def test_centres_on_edges_belong_to_one_of_two_abutting_squares():
    g = Grid(0.0, 0.0, 1.0, 10, 10)  # centres at 0.5, 1.5, ...
    left, right = square(2.5, 2.5, 5.5, 5.5), square(5.5, 2.5, 8.5, 5.5)
    edges = ring_edges([left, right])
    count = winding(g, edges, np.ones(len(edges)))
    assert count.max() == 1 and count.sum() == 18
    lit = np.argwhere(count > 0)
    assert lit[:, 0].tolist() == sorted([2, 3, 4] * 6)  # rows: y = 2.5 counts, 5.5 does not
    assert sorted(set(lit[:, 1].tolist())) == [3, 4, 5, 6, 7, 8]  # x = 2.5 does not, 8.5 does


def test_weights_and_orientation_add_up():
    g = Grid(0.0, 0.0, 1.0, 6, 6)
    a, b = square(0, 0, 4, 4), square(2, 2, 6, 6, ccw=False)
    ea, eb = ring_edges([a]), ring_edges([b])
    count = winding(g, np.vstack([ea, eb]), np.r_[np.full(len(ea), 2), np.ones(len(eb))])
    assert count[0, 0] == 2 and count[3, 3] == 1 and count[5, 5] == -1


def test_section_mask_is_the_winding_of_the_dlp_block_in_the_image_frame():
    outer = ExPolygon(square(0.3, 0.2, 7.7, 6.1), (square(2, 2, 5, 4, ccw=False),))
    sec = Section(0.1, 0, (outer, ExPolygon(square(2.5, 2.5, 3.5, 3.5))), (0, 1), (-1, 0))
    g = Grid(0.0, 0.0, 0.5, 16, 14)
    mask = section_mask(sec, g)
    e = ring_edges(sec.rings()) / 0.5
    r0, c0, block = winding_block(e[:, 0], 14 - e[:, 1], e[:, 2], 14 - e[:, 3], 14, 16)
    dlp = np.zeros((14, 16), bool)
    dlp[r0 : r0 + block.shape[0], c0 : c0 + block.shape[1]] = block
    # same pixels (the image's rows run down, the grid's up); no centre lies on an edge here
    np.testing.assert_array_equal(dlp[::-1], mask)
    assert mask.sum() == 14 * 12 - 6 * 4 + 2 * 2  # centres inside: part - hole + island


def test_antialiased_coverage_is_the_exact_area():
    e = ring_edges([square(1.25, 1.0, 3.5, 2.0)])
    r0, c0, shape, starts, values = coverage_runs(
        e[:, 0], e[:, 1] * 4, e[:, 2], e[:, 3] * 4, 5, 5, 4
    )
    cover = np.abs(expand(starts, values, shape))  # signed: v runs up here, not down
    assert (r0, c0) == (1, 1) and float(cover.sum()) == 2.25
    assert cover[0].tolist() == [0.75, 1.0, 0.5]


def test_polygon_edges_orient_shapely_rings_by_weight():
    ring = shapely.box(0, 0, 4, 4).difference(shapely.box(1, 1, 3, 3))
    edges, w = polygon_edges(np.array([ring, shapely.box(10, 10, 11, 11)]), np.array([1.0, -1.0]))
    g = Grid(0.0, 0.0, 1.0, 12, 12)
    count = winding(g, edges, w)
    assert (count == 1).sum() == 12 and (count == -1).sum() == 1 and count[1:3, 1:3].max() == 0
