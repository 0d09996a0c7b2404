"""Grid refinement: doubling the collocation intervals (20 -> 40) moves the fingertip end point
by < 1 mm, which justifies the default grid.  Two known exceptions, with looser stated bounds:
minimum torque (its optimum rides the |θ̇| ≤ 10 rad/s bound; measured ≤ 1.8 mm) and pure absolute
work (a non-smooth optimum with inactivation arcs, converging at first order; measured ≤ 5.6 mm;
mixed with angle acceleration, as in the hybrid model, it converges like the smooth costs)."""

from __future__ import annotations

import numpy as np
import pytest

from reachlab import arm
from reachlab.costs import MODELS
from reachlab.ocp import DEFAULT_NODES

from ._cache import cached_simulate

TOLERANCE_M = {"torque": 2.5e-3, "energy": 8e-3}


@pytest.mark.slow
@pytest.mark.parametrize("model", list(MODELS))
def test_refining_the_grid_moves_the_end_point_by_less_than_a_millimetre(model) -> None:
    assert DEFAULT_NODES == 20
    shifts = []
    for posture in arm.POSTURES:
        coarse = cached_simulate(model, posture)
        fine = cached_simulate(model, posture, nodes=2 * DEFAULT_NODES)
        assert coarse.converged and fine.converged
        shifts.append(np.linalg.norm(np.subtract(coarse.endpoint, fine.endpoint)))
    assert max(shifts) < TOLERANCE_M.get(model, 1e-3), shifts
