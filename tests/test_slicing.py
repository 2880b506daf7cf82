"""Slicer: layer geometry, the z index, laziness and caching."""

import warnings
from types import SimpleNamespace

import meshes as M
import numpy as np
import pytest

from lipro_core.errors import ModelError, SettingsError
from lipro_core.section import OpenMeshWarning, cut
from lipro_core.slicing import Slicer, _Index


def model(*pairs):
    return SimpleNamespace(components=[SimpleNamespace(mesh=m, op=op) for m, op in pairs])


def test_layer_count_and_heights():
    s = Slicer(model((M.box(0, 0, 0, 1, 1, 10), 1)), 0.2)
    assert len(s) == 50
    assert s.top(0) == pytest.approx(0.2) and s.cut_z(0) == pytest.approx(0.1)
    assert s.cut_z(49) == pytest.approx(9.9) and s.top(49) == pytest.approx(10.0)
    f = Slicer(model((M.box(0, 0, 0, 1, 1, 10), 1)), 0.2, first_layer_height=0.3)
    assert (f.height(0), f.height(1)) == (0.3, 0.2)
    assert f.cut_z(0) == pytest.approx(0.15) and f.cut_z(1) == pytest.approx(0.4)
    assert len(f) == 49  # layer 49 would be cut at 10.0, the very top: not produced
    assert f.top(48) == pytest.approx(9.9)
    assert len(Slicer(model((M.box(0, 0, 0, 1, 1, 10.05), 1)), 0.2, 0.3)) == 50
    assert len(Slicer(model((M.box(0, 0, 0, 1, 1, 0.05), 1)), 0.2)) == 0
    with pytest.raises(IndexError, match="layer 50 is out of range 0..49"):
        s.section(50)


def test_difference_above_the_part_adds_no_layers():
    s = Slicer(model((M.box(0, 0, 0, 4, 4, 2), 1), (M.cylinder(1, 10, z0=-1), -1)), 0.5)
    assert len(s) == 4


def test_cylinder_minus_coaxial_cylinder_every_layer():
    s = Slicer(model((M.cylinder(10, 4, n=40), 1), (M.cylinder(6, 6, n=40, z0=-1), -1)), 0.25)
    want = M.ngon_area(10, 40) - M.ngon_area(6, 40)
    assert len(s) == 16
    for sec in s:
        assert sec.area == pytest.approx(want, rel=1e-6)
        assert [len(e.holes) for e in sec.expolygons] == [1]


def test_vertices_exactly_on_every_cut_plane():
    # vertex rows every 0.125 mm; cut planes at 0.125, 0.375, ... hit them exactly
    tube = M.tube(5, 3, 2.0, n=24, levels=17)
    s = Slicer(model((tube, 1)), 0.25)
    zs = np.unique(tube.vertices[:, 2])
    assert all(np.isin([s.cut_z(k) for k in range(len(s))], zs))
    want = M.ngon_area(5, 24) - M.ngon_area(3, 24)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        secs = list(s)
    assert len(secs) == 8
    for sec in secs:
        assert sec.area == pytest.approx(want, rel=1e-6)
        assert len(sec.expolygons) == 1 and len(sec.expolygons[0].holes) == 1


def test_components_missing_a_layer_are_skipped():
    s = Slicer(model((M.box(0, 0, 0, 1, 1, 1), 1), (M.box(0, 0, 2, 2, 2, 3), 1)), 0.5)
    assert [round(x.area, 9) for x in s] == [1, 1, 0, 0, 4, 4]
    assert s.section(2).is_empty and s.section(2).index == 2


def test_intersection_with_a_component_off_the_layer_is_empty():
    s = Slicer(model((M.box(0, 0, 0, 2, 2, 2), 1), (M.box(0, 0, 1, 1, 1, 3), 2)), 0.5)
    assert [round(x.area, 9) for x in s] == [0, 0, 1, 1]


def test_index_returns_exactly_the_crossing_triangles():
    mesh = M.twisted(M.ngon(3, 12), 5.0, 90, 20)
    merged = _Index([mesh])
    tz = mesh.vertices[mesh.faces][:, :, 2]
    for h in (0.0, 0.1, 0.25, 2.5, 4.999, 5.0, 6.0):
        got, labels, _ = merged.at(h)
        assert set(labels.tolist()) <= {0}
        want = mesh.faces[(tz.min(1) < h - 1e-9) & (tz.max(1) >= h - 1e-9)]
        assert sorted(map(tuple, got)) == sorted(map(tuple, want))
        assert len(cut(mesh.vertices, got, h)[0]) == len(cut(mesh.vertices, mesh.faces, h)[0])


def test_lazy_ranges_and_cache():
    s = Slicer(model((M.box(0, 0, 0, 1, 1, 3), 1)), 0.5)
    gen = s.sections(range(2, 5))
    assert s._cache == {}  # nothing computed before it is asked for
    assert [x.index for x in gen] == [2, 3, 4]
    assert [x.z for x in s.sections([4, 1])] == [pytest.approx(2.25), pytest.approx(0.75)]
    assert s.section(3) is s.section(3)
    assert len(list(iter(s))) == len(s) == 6


def test_open_component_warns_once():
    b = M.box(0, 0, 0, 1, 1, 2)
    s = Slicer(model((M.box(0, 0, 0, 3, 3, 2), 1), (type(b)(b.vertices, b.faces[1:]), -1)), 0.5)
    with pytest.warns(OpenMeshWarning, match="component 1 is not a closed mesh") as rec:
        areas = [x.area for x in s]
    assert len(rec) == 1
    assert areas == pytest.approx([9.0] * 4)


def test_bad_arguments():
    m = model((M.box(0, 0, 0, 1, 1, 1), 1))
    for bad in (0, -0.1, float("nan"), "abc"):
        with pytest.raises(SettingsError, match="layer_height"):
            Slicer(m, bad)
    with pytest.raises(SettingsError, match="first_layer_height = 0"):
        Slicer(m, 0.2, 0)
    with pytest.raises(ModelError, match="no components"):
        Slicer(model(), 0.2)
    with pytest.raises(ModelError, match="first must be a union"):
        Slicer(model((M.box(0, 0, 0, 1, 1, 1), -1)), 0.2)
    with pytest.raises(ModelError, match="component 1 has operation 5"):
        Slicer(model((M.box(0, 0, 0, 1, 1, 1), 1), (M.box(0, 0, 0, 1, 1, 1), 5)), 0.2)


def test_works_with_the_model_classes():
    from lipro_core.model import Component, Model

    s = Slicer(Model(components=(Component(M.box(0, 0, 0, 2, 2, 1), 1),)), 0.25)
    assert len(s) == 4 and s.section(1).area == pytest.approx(4.0)
