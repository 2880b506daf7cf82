"""Profiles: regular polygons, circles, rectangles, and load()/Load() for every file type."""

from __future__ import annotations

import json
import math
import sys

import numpy as np
import pytest

from lipro_core.errors import ModelError
from lipro_core.geometry import Load, circle, load, polygon, rectangle
from lipro_core.geometry.profiles import signed_area


def test_polygon_is_ccw_with_first_vertex_at_start_angle():
    p = polygon(10, 4)
    np.testing.assert_allclose(p, [[10, 0], [0, 10], [-10, 0], [0, -10]], atol=1e-12)
    assert np.isclose(signed_area(p), 200)
    q = polygon(2, 6, start_angle=30)
    np.testing.assert_allclose(q[0], [math.sqrt(3), 1])
    assert signed_area(q) > 0


def test_circle_and_rectangle():
    c = circle(3)
    assert c.shape == (64, 2) and np.allclose(np.hypot(*c.T), 3)
    assert np.isclose(signed_area(c), 32 * 9 * math.sin(2 * math.pi / 64))
    r = rectangle(4, 2)
    np.testing.assert_allclose(r, [[-2, -1], [2, -1], [2, 1], [-2, 1]])
    assert np.isclose(signed_area(r), 8)


@pytest.mark.parametrize(
    ("fn", "args"), [(polygon, (10, 2)), (polygon, (-1, 5)), (rectangle, (0, 1))]
)
def test_bad_shape_arguments(fn, args):
    with pytest.raises(ModelError):
        fn(*args)


def test_json_single_array_and_named_arrays(tmp_path):
    one = tmp_path / "square.json"
    one.write_text(json.dumps([[0, 0], [1, 0], [1, 1], [0, 1]]))
    np.testing.assert_array_equal(load(one), [[0, 0], [1, 0], [1, 1], [0, 1]])
    many = tmp_path / "parts.json"
    many.write_text(json.dumps({"b": [[0, 0], [2, 0], [0, 2]], "a": [[0, 0, 0], [0, 0, 5]]}))
    b, a = load(many)  # stored order, not alphabetical
    assert b.shape == (3, 2) and a.shape == (2, 3)
    np.testing.assert_array_equal(load(many, "a"), [[0, 0, 0], [0, 0, 5]])


def test_csv_with_header_and_comments_and_txt_with_z(tmp_path):
    csv = tmp_path / "p.csv"
    csv.write_text("x,y\n# a comment\n0, 0\n3,0 # tip\n\n0;4\n")
    np.testing.assert_array_equal(load(csv), [[0, 0], [3, 0], [0, 4]])
    txt = tmp_path / "g.txt"
    txt.write_text("0 0 0\n0 0 10\n5 0 10\n")
    assert load(txt).shape == (3, 3)


def test_text_errors_name_the_line(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("0 0\n1 zero\n")
    with pytest.raises(ModelError, match=r"bad.csv, line 2: '1 zero' is not a list of numbers"):
        load(bad)
    mixed = tmp_path / "mixed.txt"
    mixed.write_text("0 0\n1 1 1\n")
    with pytest.raises(ModelError, match="line 2: expected 2 coordinates"):
        load(mixed)


def test_npz_keeps_stored_order(tmp_path):
    f = tmp_path / "d.npz"
    np.savez(f, zeta=polygon(1, 3), alpha=np.array([[0, 0, 0], [0, 0, 1.0]]))
    z, a = load(f)
    assert z.shape == (3, 2) and a.shape == (2, 3)
    assert load(f, name="alpha").shape == (2, 3)


def test_mat_like_the_papers_compressor_file(tmp_path):
    scipy_io = pytest.importorskip("scipy.io")
    f = tmp_path / "Compressor.mat"
    p1 = polygon(5, 8)
    scipy_io.savemat(
        f,
        {
            "profile1": p1,
            "profile2_1": rectangle(1, 3),
            "profile2_2": rectangle(0.5, 2).T,  # MATLAB's 2xN habit: transposed back
            "path2": np.array([[0, 0, 0], [0, 0, 9], [1, 0, 18], [2, 0, 27.5]]),
        },
    )
    profile1, profile2_1, profile2_2, path2 = Load(str(f))
    np.testing.assert_allclose(profile1, p1)
    np.testing.assert_allclose(profile2_2, rectangle(0.5, 2))
    assert path2.shape == (4, 3)


def test_mat_without_scipy_is_a_clear_error(tmp_path, monkeypatch):
    f = tmp_path / "x.mat"
    f.write_bytes(b"MATLAB 5.0 MAT-file")
    monkeypatch.setitem(sys.modules, "scipy.io", None)
    with pytest.raises(ModelError, match="needs scipy"):
        load(f)


def test_load_errors(tmp_path):
    with pytest.raises(ModelError, match="no such file"):
        load(tmp_path / "nothing.csv")
    other = tmp_path / "p.dxf"
    other.write_text("x")
    with pytest.raises(ModelError, match="unknown profile file type '.dxf'"):
        load(other)
    f = tmp_path / "d.json"
    f.write_text(json.dumps({"a": [[0, 0], [1, 0], [0, 1]]}))
    with pytest.raises(ModelError, match="no array named 'b'; the file has a"):
        load(f, "b")
    broken = tmp_path / "broken.json"
    broken.write_text("{")
    with pytest.raises(ModelError, match="not valid JSON"):
        load(broken)
