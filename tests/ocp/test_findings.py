"""The paper's qualitative findings (Berret et al. 2011, Results; science.md §8)."""

from __future__ import annotations

import numpy as np
import pytest

from reachlab import arm

from ._cache import cached_simulate

SUBJECT = arm.Subject.from_anthropometry(70.0, 1.76)
DIRECTIONS = {"P1": -1, "P2": 1, "P3": 1, "P4": 1, "P5": -1}  # down, up, up, up, down


@pytest.mark.parametrize("model", ["angle_jerk", "angle_acceleration", "hybrid"])
def test_movement_directions_are_down_up_up_up_down(model) -> None:
    for posture, sign in DIRECTIONS.items():
        sol = cached_simulate(model, posture)
        assert sol.converged
        assert np.sign(sol.features.mv_deg) == sign, (posture, sol.features.mv_deg)
        assert abs(sol.features.mv_deg) > 5


def test_hand_jerk_moves_horizontally_where_the_horizontal_meets_the_bar() -> None:
    for posture in arm.POSTURES:
        sol = cached_simulate("hand_jerk", posture)
        y0 = sol.hand[0, 1]
        if abs(y0) < SUBJECT.bar_reach:
            assert abs(sol.features.mv_deg) < 1.0, posture
            assert sol.hand[-1, 1] == pytest.approx(y0, abs=5e-3)
        else:  # the nearest reachable point: the end of the bar's reachable part
            assert abs(sol.hand[-1, 1]) > 0.95 * SUBJECT.bar_reach, posture


@pytest.mark.parametrize("posture", ["P2", "P3"])
def test_hybrid_is_more_concave_than_angle_acceleration_and_energy_is_concave(posture) -> None:
    acc = cached_simulate("angle_acceleration", posture).features.sipc
    hybrid = cached_simulate("hybrid", posture).features.sipc
    energy = cached_simulate("energy", posture).features.sipc
    assert acc < 0  # convex (the paper's criticism of the joint-smoothness models)
    assert hybrid > acc + 0.02
    assert energy > 0.1


@pytest.mark.parametrize("model", ["energy", "hybrid"])
def test_absolute_work_models_converge_from_every_posture(model) -> None:
    for posture in arm.POSTURES:
        sol = cached_simulate(model, posture)
        assert sol.converged, (posture, sol.status)
        assert sol.hand[-1, 0] == pytest.approx(SUBJECT.bar_x, abs=1e-6)
        np.testing.assert_allclose(sol.dtheta[-1], 0.0, atol=1e-7)
