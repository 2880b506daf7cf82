"""Combing: a travel that would cross a hole goes round it inside the part, unretracted."""

import numpy as np
import pytest
import shapely
from lipro_fff.combing import Comber, pull
from meshes import box

from lipro_core import plugins, profiles
from lipro_core.model import Component, Model
from lipro_core.section import DIFFERENCE

#: a 20 mm square frame round a 10 mm hole, 5 mm wide
FRAME = shapely.Polygon(
    [(100, 100), (120, 100), (120, 120), (100, 120)],
    [[(105, 105), (115, 105), (115, 115), (105, 115)]],
)
#: the hole's corners 0.45 mm (one line width) out, mitred: where routes turn
TL, TR, BL, BR = (104.55, 115.45), (115.45, 115.45), (104.55, 104.55), (115.45, 104.55)


def test_a_route_is_pulled_tight():
    """A walk round the hole's offset, every vertex kept, pulls tight to its two corners."""
    walk = np.array(
        [(102.5, 111.0), (104.55, 111.0), TL, (110, 115.45), TR, (115.45, 111), (117.5, 111)]
    )
    assert pull(FRAME, walk).tolist() == [[102.5, 111.0], list(TL), list(TR), [117.5, 111.0]]
    assert pull(FRAME, np.array([(102.5, 111.0), (110.0, 110.0)])) is None  # into the hole


def test_a_travel_across_the_hole_goes_round_its_nearer_side():
    comber = Comber([FRAME], 0.45)
    a, b = np.array([102.5, 111.0]), np.array([117.5, 111.0])
    route = comber.route(a, b)
    assert route.round(6).tolist() == [list(TL), list(TR)]  # over the top: nearer to y 111
    legs = np.vstack([a, route, b])
    assert shapely.covers(FRAME, shapely.LineString(legs))
    length = np.hypot(*np.diff(legs, axis=0).T).sum()
    assert length == pytest.approx(2 * np.hypot(2.05, 4.45) + 10.9)
    down = comber.route(a + [0, -2], b + [0, -2])  # y 109: under the hole
    assert down.round(6).tolist() == [list(BL), list(BR)]
    assert comber.route(a, np.array([102.5, 119.0])).shape == (0, 2)  # straight: no corner
    assert comber.route(a, np.array([110.0, 110.0])) is None  # the end is in the hole


#: a 20 mm square plate with a 4 mm slot from its top edge down to y 105: a U
U_PLATE = shapely.Polygon(
    [(100, 100), (120, 100), (120, 120), (112, 120), (112, 105), (108, 105), (108, 120), (100, 120)]
)


def test_a_layer_change_across_the_slot_goes_round_its_bottom_without_retracting():
    """The U as a 2 mm box minus a box; layer 4 starts at the left arm's seam (101.039,
    118.961) from where layer 3 ended on the right arm: the travel turns at the slot's
    bottom corners, 0.45 mm out (a route 1.85 times the straight line), and nothing
    retracts. Layer 5's layer change would be 2.7 times as long round: it retracts."""
    fff = plugins.technology("fff")
    u = Model(
        (
            Component(box(100, 100, 0, 120, 120, 2)),
            Component(box(108, 105, -1, 112, 121, 3), DIFFERENCE),
        )
    )
    s = profiles.resolve(fff, overrides=["workers=1"])
    four, five = list(fff.start(u, s).plan(range(3, 6)))[1:]
    gcode = list(four.gcode)
    assert not [ln for ln in gcode if ln.startswith("G1 E-")]
    trips = [p for p in four.paths if p.kind == "travel"]
    assert all(shapely.covers(U_PLATE, shapely.LineString(p.points)) for p in trips)
    (routed,) = [p for p in trips if len(p.points) > 2]
    assert routed.points[1:].round(3).tolist() == [
        [112.45, 104.55],
        [107.55, 104.55],
        [101.039, 118.961],
    ]
    assert gcode[4:9] == [
        "G0 Z1.000 F9000",  # the layer change, then a G0 to each corner and the seam
        "G0 X112.450 Y104.550",
        "G0 X107.550 Y104.550",
        "G0 X101.039 Y118.961",
        ";TYPE:Perimeter",
    ]
    assert [ln for ln in five.gcode if ln.startswith("G1 E-")] == ["G1 E-0.80000 F2400"]
    straight = profiles.resolve(fff, overrides=["workers=1", "combing=0"])
    four = list(fff.start(u, straight).plan(range(3, 5)))[1]
    assert len([ln for ln in four.gcode if ln.startswith("G1 E-")]) == 4
    assert all(len(p.points) == 2 for p in four.paths if p.kind == "travel")
