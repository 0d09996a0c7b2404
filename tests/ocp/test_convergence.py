"""Every smooth model converges from every posture, to the bar and to a point, and honours
the constraints of the problem (checked on the sampled trajectory, independently of IPOPT)."""

from __future__ import annotations

import numpy as np
import pytest

from reachlab import arm
from reachlab.costs import COST_NAMES, MODELS, weights_vector
from reachlab.errors import ParameterError
from reachlab.ocp import get_solver, simulate

SMOOTH = [m for m in MODELS if m != "energy" and MODELS[m][COST_NAMES.index("energy")] == 0]
SUBJECT = arm.Subject.from_anthropometry(70.0, 1.76)


def _check_constraints(sol, end=None) -> None:
    assert sol.converged, sol.status
    th0 = arm.get_posture(sol.posture).theta
    np.testing.assert_allclose(sol.theta[0], th0, atol=1e-9)
    np.testing.assert_allclose(sol.dtheta[[0, -1]], 0.0, atol=1e-7)
    np.testing.assert_allclose(sol.dtau[[0, -1]], 0.0, atol=1e-6)
    for i in (0, -1):  # equilibrium at both ends: τ = G(θ)
        g = arm.equilibrium_torque(SUBJECT, sol.theta[i])
        np.testing.assert_allclose(sol.tau[i], g, atol=1e-5)
    if end is None:
        assert sol.hand[-1, 0] == pytest.approx(SUBJECT.bar_x, abs=1e-6)
        assert abs(sol.hand[-1, 1]) <= SUBJECT.bar_reach
    else:
        np.testing.assert_allclose(sol.hand[-1], end, atol=1e-6)
    # the samples interpolate the collocation polynomials, which may overshoot a bound a little
    assert np.all(np.abs(sol.dtheta) <= 10 * 1.01)
    assert np.all(sol.theta[:, 1] >= -0.01)
    assert np.all(np.abs(sol.mu) <= 5000 * (1 + 1e-6))
    assert sol.cost == pytest.approx(float(sol.weights @ sol.costs), rel=1e-9)
    assert sol.contributions.sum() == pytest.approx(1.0, rel=1e-9)


@pytest.mark.parametrize("model", SMOOTH)
def test_smooth_models_converge_to_the_bar_from_every_posture(model: str) -> None:
    for posture in arm.POSTURES:
        _check_constraints(simulate(model, posture))


@pytest.mark.parametrize("model", SMOOTH)
def test_smooth_models_converge_to_a_point_from_every_posture(model: str) -> None:
    end = (SUBJECT.bar_x, 0.1)
    for posture in arm.POSTURES:
        _check_constraints(simulate(model, posture, target=end), end=end)


def test_warm_start_reproduces_a_cold_solve() -> None:
    solver = get_solver()
    th0 = arm.get_posture("P2").theta
    w = weights_vector("angle_jerk")
    first = solver.solve(w, SUBJECT, th0, 0.71)
    w2 = w + 0.1 * weights_vector("torque_change")
    cold = solver.solve(w2, SUBJECT, th0, 0.71)
    warm = solver.solve(w2, SUBJECT, th0, 0.71, warm_start=first)
    assert warm.converged and cold.converged
    np.testing.assert_allclose(warm.hand, cold.hand, atol=1e-5)


def test_bad_parameters_raise_parameter_error() -> None:
    with pytest.raises(ParameterError):
        simulate("no_such_model", "P1")
    with pytest.raises(ParameterError):
        simulate("hybrid", "P9")
    with pytest.raises(ParameterError):
        weights_vector(weights={"energy": -1.0})
    with pytest.raises(ParameterError):
        get_solver().solve(weights_vector("effort"), SUBJECT, np.array([0.0, 0.5]), 0.01)
    with pytest.raises(ParameterError):
        get_solver("point").solve(weights_vector("effort"), SUBJECT, np.array([0.0, 0.5]), 0.7)


def test_horizontal_plane_reaches_torque_free_equilibria() -> None:
    """Text S2 §2: g = 0, so the equilibria at both ends hold with zero torque."""
    for model in ("angle_jerk", "hybrid", "energy"):
        sol = simulate(model, "P2", plane="horizontal")
        assert sol.converged, (model, sol.status)
        np.testing.assert_allclose(sol.tau[[0, -1]], 0.0, atol=1e-5)


def test_a_failed_solve_is_a_status_not_an_exception() -> None:
    from reachlab.ocp import OcpSolver

    solver = OcpSolver(ipopt_options={"max_iter": 2})
    sol = solver.solve(weights_vector("energy"), SUBJECT, arm.get_posture("P2").theta, 0.71)
    assert not sol.converged
    assert sol.status == "Maximum_Iterations_Exceeded"
    assert sol.to_dict()["converged"] is False


@pytest.mark.parametrize("posture", ["P2", "P3"])
def test_mixed_absolute_work_reaches_the_seeded_optimum_without_the_seed(posture: str) -> None:
    """Where smooth costs carry most of α·typical cost (the hybrid), the energy pipeline starts
    from the default guess instead of the angle-acceleration seed: it must end at the optimum
    the seeded pipeline finds (the same end point and cost), in fewer iterations."""
    solver = get_solver()
    subject = arm.Subject.from_anthropometry(70.0, 1.76)
    post = arm.get_posture(posture)
    args = (subject, post.theta, post.duration, None)
    seeded = solver._energy_pipeline(MODELS["hybrid"], args, None)  # None: the seed
    sol = solver.solve(MODELS["hybrid"], subject, post.theta, post.duration)
    assert seeded.converged and sol.converged
    assert sol.cost == pytest.approx(seeded.cost, rel=1e-6)
    assert np.hypot(*np.subtract(sol.endpoint, seeded.endpoint)) < 1e-5  # m
    assert sol.iterations < seeded.iterations
