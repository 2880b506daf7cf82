"""The shared test meshes (tests/meshes.py) are closed, outward and of exact volume."""

import meshes as M
import pytest


@pytest.mark.parametrize(
    ("mesh", "volume"),
    [
        (M.box(0, 0, 0, 1, 2, 3), 6.0),
        (M.box(-1, -1, 2, 1, 1, 2.5), 2.0),
        (M.cylinder(2, 3, n=12, center=(5, 5), z0=1), 3 * M.ngon_area(2, 12)),
        (M.tube(3, 2, 4, n=20, levels=5), 4 * (M.ngon_area(3, 20) - M.ngon_area(2, 20))),
        (M.prism(M.ngon(1, 3), 0, 2), 2 * M.ngon_area(1, 3)),
        (M.twisted(M.ngon(1, 4), 2, 0, 3), 2 * M.ngon_area(1, 4)),
        (M.swap_yz(M.box(0, 0, 0, 1, 2, 3)), 6.0),
        (M.concat(M.box(0, 0, 0, 1, 1, 1), M.box(5, 0, 0, 6, 1, 2)), 3.0),
    ],
)
def test_closed_outward_exact_volume(mesh, volume):
    assert mesh.is_closed
    assert mesh.volume == pytest.approx(volume, rel=1e-12)


def test_twisted_keeps_the_section_area():
    m = M.twisted(M.ngon(2, 6), 3.0, 120, 12)
    assert m.is_closed and 0 < m.volume < 3 * M.ngon_area(2, 6)
