"""The skirt: loops around layer 0's convex hull, printed first, refused if off the bed."""

import numpy as np
import pytest
import shapely
from lipro_fff import flow
from lipro_fff.clip import to_region
from meshes import box
from planning import layer_paths

from lipro_core import plugins, profiles
from lipro_core.errors import SettingsError
from lipro_core.model import Component, Model

W, H = 0.45, 0.2


def square(x0, y0, a):
    return np.array([[x0, y0], [x0 + a, y0], [x0 + a, y0 + a], [x0, y0 + a]], float)


@pytest.fixture(scope="module")
def fff():
    return plugins.technology("fff")


def test_two_loops_around_two_islands_come_first_outermost_first(fff):
    s = profiles.resolve(fff, overrides=["perimeters=1", "skirts=2", "skirt_distance=3"])
    region = to_region([square(100, 100, 10), square(120, 100, 10)])
    paths = layer_paths(region, [], [], 0, H, s)
    kinds = [p.kind for p in paths]
    assert kinds[:2] == ["skirt", "skirt"] and "skirt" not in kinds[2:]
    hull = shapely.box(100, 100, 130, 110)  # the convex hull of both squares
    sp = flow.spacing(W, H)
    for path, d in zip(paths[:2], (3 + W / 2 + sp, 3 + W / 2), strict=True):
        assert path.closed and path.width == W
        ring = shapely.Polygon(path.points)
        assert ring.exterior.is_ccw
        # every point is d from the hull (the rounded corners' chords a little less)
        dist = shapely.distance(hull, shapely.points(path.points))
        assert dist == pytest.approx(d, abs=1e-9)
        assert shapely.distance(hull, ring.exterior) == pytest.approx(d * np.cos(np.pi / 32), 1e-6)
    # no skirt above layer 0, nor with skirts=0
    assert "skirt" not in {p.kind for p in layer_paths(region, [], [], 1, H, s)}
    none = profiles.resolve(fff, overrides=["perimeters=1"])
    assert "skirt" not in {p.kind for p in layer_paths(region, [], [], 0, H, none)}


def test_a_skirt_that_leaves_the_bed_is_refused_before_anything_is_sent(fff):
    s = profiles.resolve(fff, "ultimaker2go", ["skirts=1", "skirt_distance=50"])
    model = Model((Component(box(50, 50, 0, 70, 70, 1)),))  # 20 mm wide, centred on 120 mm
    # the outer bead edge: 50 - (50 + 0.45) = -0.45 mm
    with pytest.raises(SettingsError, match=r"reach x -0\.5\.\.120\.5 mm.*outside the 120 x 120"):
        fff.start(model, s).check()
    fff.start(model, s.replace(skirt_distance=49.5)).check()  # 50 - 49.95 > 0: fits


def test_the_deposition_check_leaves_the_skirt_out(fff):
    from lipro_sim.deposition import LayerRaster

    from lipro_core.section import Section

    s = profiles.resolve(fff, overrides=["perimeters=1", "skirts=1"])
    region = to_region([square(100, 100, 10)])
    paths = layer_paths(region, [], [], 0, H, s)
    section = Section.from_rings([square(100, 100, 10)], H / 2)
    plain = [p for p in paths if p.kind != "skirt"]
    assert len(plain) < len(paths)
    with_skirt = LayerRaster.of(section, paths, 0.05).metrics()
    assert with_skirt == LayerRaster.of(section, plain, 0.05).metrics()
    assert with_skirt["outside"] < 0.05
