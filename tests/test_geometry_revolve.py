"""revolve(): a lathe made with sweep on a ring guide, exact radii at the ring's corners."""

import math

import numpy as np
import pytest

from lipro_core import ModelError, revolve
from lipro_core.section import dissect


def test_disc_is_a_closed_prism_of_the_exact_ngon():
    m = revolve([[0, 0], [10, 0], [10, 5], [0, 5]], 96)
    assert m.is_closed
    ngon = 96 / 2 * 10**2 * math.sin(2 * math.pi / 96)
    assert m.volume == pytest.approx(ngon * 5, rel=1e-9)
    assert m.bounds.ravel() == pytest.approx([-10, -10, 0, 10, 10, 5], abs=1e-9)


def test_tube_section_has_one_hole_of_the_inner_radius():
    m = revolve([[4, 0], [10, 0], [10, 5], [4, 5]], 64)
    rings = dissect(m, 2.5)
    radii = sorted(np.linalg.norm(r, axis=1).max() for r in rings)
    assert radii == pytest.approx([4, 10], abs=1e-9)


def test_negative_radius_is_refused():
    with pytest.raises(ModelError, match="radius -1 is negative"):
        revolve([[-1, 0], [5, 0], [5, 1]])
