"""The paper's Table 1 impeller script runs with only its import line changed."""

from __future__ import annotations

import numpy as np
import pytest

# Table 1, verbatim except the import line and `path` -> `path2` on line 8 (a typo in
# the paper: `path` is never defined) and the `x` for multiplication on line 10.
TABLE_1 = """
from lipro_core import *
PL = []; OL = []
profile1, profile2_1, profile2_2, path2 = Load(MAT)
### 1st part (main body)
path1 = polygon(10, 100)
PL.append(sweep(profile1, profile1, path1)); OL.append(1)
### 2nd part (blades)
part2 = sweep(profile2_1, profile2_2, path2, -20)
part2 = transform(part2, 0, 270, 0, 37.5, 0, 1)
for i in range(12):
    PL.append(transform(part2, 0, 0, i * 30, 0, 0, 0)); OL.append(1)
### 3rd part (central hole)
profile3 = polygon(4.5,100); path3 = [[0,0,0],[0,0,40]]
PL.append(sweep(profile3, profile3, path3)); OL.append(-1)
"""


@pytest.fixture
def compressor_mat(tmp_path):
    scipy_io = pytest.importorskip("scipy.io")
    path = tmp_path / "Compressor.mat"
    hub = np.array([[-6.0, 0], [5, 0], [5, 4], [2, 8], [-6, 8]])  # x: to the axis, y: up
    scipy_io.savemat(
        path,
        {
            "profile1": hub,
            "profile2_1": np.array([[0.0, -0.6], [7, -0.6], [7, 0.6], [0, 0.6]]),
            "profile2_2": np.array([[0.0, -0.3], [3, -0.3], [3, 0.3], [0, 0.3]]),
            "path2": np.array([[0, 0, 0], [0, 0, 9], [0, 0, 18], [0, 0, 27.5]]),
        },
    )
    return str(path)


def test_table_1_impeller(compressor_mat):
    scope = {"MAT": compressor_mat}
    exec(compile(TABLE_1, "impeller.p3d", "exec"), scope)
    pl, ol = scope["PL"], scope["OL"]
    assert ol == [1] * 13 + [-1]
    assert all(m.is_closed and m.volume > 0 for m in pl)
    body, blades, hole = pl[0], pl[1:13], pl[13]
    # the body revolves the hub section about z (profile x towards the axis, y up): on the
    # mitre planes through the guide's vertices (r = 10) a point at x lies at 10 - x / cos(pi/n)
    r = np.hypot(*body.vertices[:, :2].T)
    assert r.min() == pytest.approx(10 - 5 / np.cos(np.pi / 100), rel=1e-12)
    assert r.max() == pytest.approx(10 + 6 / np.cos(np.pi / 100), rel=1e-12)
    np.testing.assert_allclose(body.bounds[:, 2], [0, 8], atol=1e-9)
    assert len(body.faces) == 2 * len(body.vertices)  # a ring: no caps
    # blades: from the axis-side end at r = 10 out to the tip at r = 37.5, 30 degrees apart
    for i, blade in enumerate(blades):
        rr = np.hypot(*blade.vertices[:, :2].T)
        assert rr.min() == pytest.approx(10, abs=0.01) and rr.max() == pytest.approx(37.5, abs=0.01)
        c = blade.vertices[rr > 37.4].mean(axis=0)
        assert np.degrees(np.arctan2(c[1], c[0])) % 360 == pytest.approx(i * 30, abs=1.0)
        assert blade.volume == pytest.approx(blades[0].volume, rel=1e-12)
    tip = blades[0].vertices[np.hypot(*blades[0].vertices[:, :2].T) > 37.5 - 1e-9]
    np.testing.assert_allclose([tip[:, 2].min(), tip[:, 2].max()], [1, 8], atol=1e-12)  # x -> z, +1
    np.testing.assert_allclose(hole.bounds[:, 2], [0, 40])
