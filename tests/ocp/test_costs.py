"""The eight cost integrands against independent computations, and the weight vectors."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from reachlab import arm, costs
from reachlab.costs import COST_NAMES, MODELS, PAPER_RESCALING, weights_vector
from reachlab.errors import ParameterError
from reachlab.ocp import problem as pb

SUBJECT = arm.Subject.from_anthropometry(70.0, 1.76)


def test_models_and_weights() -> None:
    assert len(COST_NAMES) == 8 and len(MODELS) == 9 and PAPER_RESCALING.shape == (8,)
    np.testing.assert_array_equal(MODELS["hybrid"], [0, 0, 0.1, 0, 0, 0, 1, 0])
    for i, name in enumerate(COST_NAMES):
        assert MODELS[name][i] == 1 and MODELS[name].sum() == 1
    w = weights_vector("hybrid", {"effort": 2.0})
    assert w[7] == 2.0 and w[6] == 1.0
    np.testing.assert_array_equal(weights_vector(weights=list(range(1, 9))), np.arange(1, 9))
    for bad in ({"energy": float("nan")}, {"energy": -1}, [0] * 8, [1, 2], {"speed": 1}):
        with pytest.raises(ParameterError):
            weights_vector(weights=bad)


def test_integrands_on_an_analytic_movement() -> None:
    """Along θ(t) = θ0 + Δ s(t) (a polynomial) with τ from the inverse dynamics, the integrands
    must equal the analytic derivatives: θ̈, θ⃛ of the polynomial, the fingertip jerk from finite
    differences of the forward kinematics, and the powers θ̇ τ."""
    th0, thf, duration = np.radians([-90.0, 90.0]), np.radians([-40.0, 70.0]), 0.7
    t = np.linspace(0.05, 0.65, 7)
    q, u = pb.guess_trajectory(SUBJECT, th0, thf, duration, t)
    qs, us = ca.SX.sym("q", 8), ca.SX.sym("u", 2)
    f = ca.Function("c", [qs, us], [ca.vertcat(*costs.integrands(SUBJECT.params(), qs, us))])
    c = np.array([np.asarray(f(q[i], u[i])).ravel() for i in range(len(t))])
    s = t / duration
    d = thf - th0
    dds = (420 * s**2 - 1680 * s**3 + 2100 * s**4 - 840 * s**5) / duration**2
    ddds = (840 * s - 5040 * s**2 + 8400 * s**3 - 4200 * s**4) / duration**3
    np.testing.assert_allclose(c[:, 2], dds**2 * (d @ d), rtol=1e-8, atol=1e-9)
    np.testing.assert_allclose(c[:, 1], ddds**2 * (d @ d), rtol=1e-8, atol=1e-6)

    def hand(tt: np.ndarray) -> np.ndarray:
        qq, _ = pb.guess_trajectory(SUBJECT, th0, thf, duration, tt)
        return np.column_stack(arm.fingertip(SUBJECT, qq[:, 0], qq[:, 1]))

    hstep = 2.5e-4
    for i, ti in enumerate(t):
        pts = hand(ti + hstep * np.array([-2.0, -1.0, 1.0, 2.0]))
        jerk = (pts[3] - 2 * pts[2] + 2 * pts[1] - pts[0]) / (2 * hstep**3)
        assert c[i, 0] == pytest.approx(jerk @ jerk, rel=1e-4)
    np.testing.assert_allclose(c[:, 3], (q[:, 6:8] ** 2).sum(1), rtol=1e-10)
    np.testing.assert_allclose(c[:, 4], (q[:, 4:6] ** 2).sum(1), rtol=1e-10)
    np.testing.assert_allclose(c[:, 7], (u**2).sum(1), rtol=1e-10)
    power = q[:, 2:4] * q[:, 4:6]
    np.testing.assert_allclose(c[:, 6], (np.tanh(10 * power) * power).sum(1), rtol=1e-10)
    m11, m12, m22 = arm.mass_matrix(SUBJECT, q[:, 1])
    kin2 = m11 * q[:, 2] ** 2 + 2 * m12 * q[:, 2] * q[:, 3] + m22 * q[:, 3] ** 2
    np.testing.assert_allclose(c[:, 5], np.sqrt(kin2), atol=costs.GEODESIC_EPS)


def test_reported_costs_match_an_independent_quadrature_of_the_trajectory() -> None:
    """Ci of a solution (Radau quadrature in the NLP) vs the trapezoidal integral of the
    sampled trajectory (201 samples)."""
    from ._cache import cached_simulate

    sol = cached_simulate("hybrid", "P2")
    acc = np.gradient(sol.dtheta, sol.t, axis=0)
    assert sol.costs[2] == pytest.approx(np.trapezoid((acc**2).sum(1), sol.t), rel=0.02)
    assert sol.costs[4] == pytest.approx(np.trapezoid((sol.tau**2).sum(1), sol.t), rel=1e-3)
    assert sol.costs[3] == pytest.approx(np.trapezoid((sol.dtau**2).sum(1), sol.t), rel=1e-2)
    work = np.abs(sol.dtheta * sol.tau).sum(1)
    assert sol.certificate["energy_c7_exact"] == pytest.approx(np.trapezoid(work, sol.t), rel=1e-2)
    assert sol.contributions.sum() == pytest.approx(1.0)
    assert sol.contributions[6] > 0.5  # energy dominates the hybrid (paper: ≈ 40 % on average)
