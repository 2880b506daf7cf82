"""Combing: a travel that would cross a hole goes round it inside the part, unretracted."""

import numpy as np
import pytest
import shapely
from lipro_fff.combing import Comber, pull, pull_all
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


#: three islands: a plate with a square and a triangular hole, a U, and an annulus (a
#: 16-segment circle of r 9 less one of r 5)
PLATE = shapely.Polygon(
    [(0, 0), (30, 0), (30, 20), (0, 20)],
    [[(4, 4), (12, 4), (12, 16), (4, 16)], [(16, 6), (26, 6), (21, 14)]],
)
U_SLOT = shapely.Polygon(
    [(40, 0), (60, 0), (60, 20), (52, 20), (52, 5), (48, 5), (48, 20), (40, 20)]
)
ANNULUS = shapely.Point(80, 10).buffer(9, 16).difference(shapely.Point(80, 10).buffer(5, 16))
#: travels over them and the corners the per-travel algorithm (main 8342dab, before the
#: travels of a layer were routed together) gave them: exact floats
ROUTED = [
    ((2.0, 10.0), (14.0, 10.5), [(3.55, 16.45), (12.45, 16.45)]),  # over the square hole
    ((2.0, 3.0), (28.0, 17.0), [(12.45, 3.55), (21.0, 14.849058301885098)]),  # both holes
    ((14.0, 2.0), (14.0, 18.0), []),  # between the holes: straight
    ((13.5, 10.0), (28.5, 10.0), [(21.0, 14.849058301885098)]),  # over the triangle's tip
    ((2.0, 18.0), (28.0, 1.5), [(12.45, 16.45), (15.220419571375976, 5.55)]),
    ((44.0, 18.0), (56.0, 18.0), [(47.55, 4.55), (52.45, 4.55)]),  # round the slot's bottom
    ((41.0, 19.0), (59.0, 10.0), [(47.55, 4.55), (52.45, 4.55)]),
    (
        (72.0, 10.0),
        (88.0, 10.0),
        [(78.41779097192988, 4.784155840259196), (82.569368041962, 5.19305049203206)],
    ),
    (
        (80.0, 1.5),
        (80.0, 18.5),
        [(85.21584415974078, 8.417790971929849), (84.80694950796796, 12.569368041961972)],
    ),
    (
        (73.0, 5.0),
        (86.0, 16.0),
        [(75.78667351762783, 13.45778768291957), (79.46575339145753, 15.424296845533963)],
    ),
    ((2.0, 10.0), (50.0, 2.0), None),  # two islands
    ((2.0, 10.0), (8.0, 10.0), None),  # the end is in the square hole
]


def test_a_layers_travels_routed_together_turn_at_the_corners_each_got_alone():
    """All the travels at once (``routes``, as ``retracts`` asks) give exactly the corners
    the per-travel algorithm gave, to the last bit; so does each alone (``route``)."""
    comber = Comber([PLATE, U_SLOT, ANNULUS], 0.45)
    travels = np.array([(a, b) for a, b, _ in ROUTED])
    together = comber.routes(travels)
    for (a, b, corners), route in zip(ROUTED, together, strict=True):
        alone = comber.route(np.array(a), np.array(b))
        if corners is None:
            assert route is None and alone is None
        else:
            assert route.tolist() == [list(c) for c in corners]
            assert route.shape == (len(corners), 2) and alone.tobytes() == route.tobytes()


def test_random_travels_get_the_same_routes_together_as_one_by_one():
    """200 travels between random points of the three islands (most between two islands:
    None): the batch changes no route, and every route found stays in its island."""
    parts = [PLATE, U_SLOT, ANNULUS]
    rng = np.random.default_rng(7)
    points = rng.uniform((0, 0), (90, 20), (2000, 2))
    points = points[shapely.contains_xy(shapely.MultiPolygon(parts), *points.T)][:120]
    travels = points[rng.integers(0, len(points), (200, 2))]
    comber = Comber(parts, 0.45)
    together = comber.routes(travels)
    kinds = {"none": 0, "straight": 0, "turns": 0}
    for (a, b), route in zip(travels, together, strict=True):
        alone = Comber(parts, 0.45).route(a, b)
        if route is None:
            assert alone is None
            kinds["none"] += 1
            continue
        assert alone.tobytes() == route.tobytes()
        kinds["turns" if len(route) else "straight"] += 1
        island = next(p for p in parts if shapely.covers(p, shapely.MultiPoint([a, b])))
        assert shapely.covers(island, shapely.LineString(np.vstack([a, route, b])))
    assert kinds["turns"] >= 10 and kinds["straight"] >= 10 and kinds["none"] >= 100


def test_polylines_pulled_together_are_each_pulled_as_alone():
    """``pull_all`` steps every polyline at once, each in its own island; a polyline that
    runs into a hole is None without stopping the others."""
    walk = np.array(
        [(102.5, 111.0), (104.55, 111.0), TL, (110, 115.45), TR, (115.45, 111), (117.5, 111)]
    )
    into_hole = np.array([(102.5, 111.0), (110.0, 110.0)])
    arm = np.array([(101.0, 119.0), (107.55, 104.55), (110.0, 104.55), (112.45, 104.55)])
    islands = np.array([FRAME, FRAME, U_PLATE], dtype=object)
    shapely.prepare(islands)
    pulled = pull_all(islands, np.vstack([walk, into_hole, arm]), np.array([7, 2, 4]))
    assert pulled[0].tolist() == [[102.5, 111.0], list(TL), list(TR), [117.5, 111.0]]
    assert pulled[1] is None
    assert pulled[2].tolist() == [[101.0, 119.0], [107.55, 104.55], [112.45, 104.55]]
    assert pull(U_PLATE, arm).tolist() == pulled[2].tolist()
