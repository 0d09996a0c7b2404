"""The arm model against independent facts: energy balance, IK/FK round trip, Winter's table."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from reachlab.arm import (
    POSTURES,
    Subject,
    equilibrium_torque,
    fingertip,
    forward_dynamics,
    inverse_dynamics,
    inverse_kinematics,
    mass_matrix,
)
from reachlab.errors import ParameterError


def test_winter_table_for_the_mean_participant() -> None:
    s = Subject.from_anthropometry(70.0, 1.76)
    assert s.l1 == pytest.approx(0.186 * 1.76)
    assert s.l2 == pytest.approx(0.254 * 1.76)
    assert s.lc2 == pytest.approx(0.682 * s.l2)
    assert s.bar_reach == pytest.approx(0.527 * s.L, rel=1e-3)


def test_measured_lengths_override_height() -> None:
    s = Subject.from_anthropometry(70.0, 1.76, upper_arm_length=0.30, forearm_hand_length=0.45)
    assert (s.l1, s.l2, s.lc1) == pytest.approx((0.30, 0.45, 0.436 * 0.30))


def test_forward_and_inverse_dynamics_invert_each_other() -> None:
    p = Subject.from_anthropometry().params()
    rng = np.random.default_rng(0)
    th, dth, ddth = rng.uniform(-2, 2, (3, 2, 100))
    tau = inverse_dynamics(p, *th, *dth, *ddth)
    np.testing.assert_allclose(forward_dynamics(p, *th, *dth, *tau), ddth, atol=1e-10)


def test_free_arm_without_friction_conserves_energy() -> None:
    """With F = 0 and τ = 0 the arm is a conservative double pendulum."""
    s = Subject.from_anthropometry(viscosity=((0.0, 0.0), (0.0, 0.0)))
    p = s.params()

    def rhs(_t: float, q: np.ndarray) -> list[float]:
        dd = forward_dynamics(p, q[0], q[1], q[2], q[3], 0.0, 0.0)
        return [q[2], q[3], dd[0], dd[1]]

    def energy(q: np.ndarray) -> float:
        m11, m12, m22 = mass_matrix(p, q[1])
        kinetic = 0.5 * (m11 * q[2] ** 2 + 2 * m12 * q[2] * q[3] + m22 * q[3] ** 2)
        y1 = p.lc1 * np.sin(q[0])
        y2 = p.l1 * np.sin(q[0]) + p.lc2 * np.sin(q[0] + q[1])
        return kinetic + p.g * (p.m1 * y1 + p.m2 * y2)

    sol = solve_ivp(rhs, (0, 2), [0.3, 0.5, 0.0, 0.0], rtol=1e-10, atol=1e-10)
    energies = [energy(q) for q in sol.y.T]
    assert max(energies) - min(energies) < 1e-6 * abs(energies[0]) + 1e-8


def test_inverse_kinematics_round_trip_on_the_postures() -> None:
    s = Subject.from_anthropometry()
    for posture in POSTURES.values():
        x, y = fingertip(s, *posture.theta)
        np.testing.assert_allclose(inverse_kinematics(s, x, y), posture.theta, atol=1e-9)


def test_equilibrium_torque_cancels_gravity() -> None:
    s = Subject.from_anthropometry()
    th = POSTURES["P3"].theta
    tau = equilibrium_torque(s, th)
    np.testing.assert_allclose(forward_dynamics(s.params(), *th, 0.0, 0.0, *tau), 0, atol=1e-12)


def test_horizontal_plane_has_no_gravity() -> None:
    s = Subject.from_anthropometry(plane="horizontal")
    assert np.allclose(equilibrium_torque(s, POSTURES["P1"].theta), 0.0)


@pytest.mark.parametrize("kwargs", [{"mass": -3}, {"height": 9}, {"plane": "diagonal"}])
def test_bad_subject_is_a_parameter_error(kwargs: dict) -> None:
    with pytest.raises(ParameterError):
        Subject.from_anthropometry(**kwargs)
