"""Solutions against independent facts: a closed form, straight joint paths, and the
Pontryagin conditions (constant Hamiltonian, transversality) read from the NLP multipliers."""

from __future__ import annotations

import numpy as np
import pytest

from reachlab import arm
from reachlab.ocp import get_solver
from reachlab.ocp import problem as pb
from reachlab.ocp.certificate import costates, transversality_residual

from ._cache import cached_simulate

SUBJECT = arm.Subject.from_anthropometry(70.0, 1.76)


@pytest.mark.parametrize(("posture", "end"), [("P3", (0.5, 0.1)), ("P2", (0.6, -0.1))])
def test_min_hand_jerk_point_to_point_is_the_closed_form_polynomial(posture, end) -> None:
    """Text S1 Eq. 7 (Flash & Hogan): a straight path with the 5th-order time course.

    The OCP also imposes equilibrium at both ends (zero jerk there) with |μ| ≤ 5000, which
    leaves a boundary layer of a few ms; its effect on the path is bounded by 3 mm.
    """
    sol = cached_simulate("hand_jerk", posture, target=end)
    assert sol.converged
    s = sol.t / sol.t[-1]
    start = sol.hand[0]
    closed = start + np.outer(10 * s**3 - 15 * s**4 + 6 * s**5, np.subtract(end, start))
    assert np.linalg.norm(sol.hand - closed, axis=1).max() < 3e-3
    assert sol.features.vpeak_vmean == pytest.approx(1.875, abs=0.03)
    assert sol.features.tpv == pytest.approx(0.5, abs=0.01)
    assert abs(sol.features.sipc) < 0.005


@pytest.mark.parametrize("model", ["angle_jerk", "angle_acceleration"])
def test_joint_smoothness_costs_give_straight_joint_paths(model) -> None:
    for posture in arm.POSTURES:
        assert cached_simulate(model, posture).features.joint_coupling_r2 > 0.998
    # the measure discriminates: minimum hand jerk is far from straight in joint space from P4
    assert cached_simulate("hand_jerk", "P4").features.joint_coupling_r2 < 0.9


def _hamiltonian(sol, scale_fix: bool = True) -> np.ndarray:
    """H at the collocation points; scale_fix=False drops the quadrature weights from the
    costate reading (a wrong reading, used to show the test discriminates)."""
    solver = get_solver()
    tr = solver.tr
    post = arm.get_posture(sol.posture)
    p = pb.parameter_vector(sol.weights, SUBJECT, post.duration, None)
    cs = costates(tr, sol._lam_g, p)
    if not scale_fix:
        cs = cs * tr.B[1:].reshape(1, -1, 1)
    q = tr.states(sol._w) / pb.Q_SCALE
    u = tr.controls(sol._w) / pb.U_SCALE
    d = tr.C.shape[0] - 1
    out = []
    for k in range(tr.nodes):
        for j in range(1, d + 1):
            f, lagr = tr.lagrangian_fn(q[k * d + j], u[k, j - 1], np.zeros(2), p)
            out.append(float(cs[k, j - 1] @ np.asarray(f).ravel()) + float(lagr))
    return np.array(out)


def test_hamiltonian_is_constant_and_transversality_holds_for_effort() -> None:
    """Minimum effort is regular (no bang arcs): H is constant over the whole movement."""
    for posture in arm.POSTURES:
        sol = cached_simulate("effort", posture)
        cert = sol.certificate
        assert cert["hamiltonian_relative_variation"] < 2e-3
        # |cos| between p(T) and the bar's tangent: ~0.35 for an unrelated vector
        assert cert["transversality_residual"] < 1e-3
        assert cert["constraint_violation"] < 1e-6
    ham = _hamiltonian(sol)
    wrong = _hamiltonian(sol, scale_fix=False)
    assert np.ptp(ham) / np.abs(ham).max() < 2e-3
    assert np.ptp(wrong) / np.abs(wrong).max() > 0.1
    # transversality discriminates too: the costate at mid-movement, or p(T) with its
    # torque part reversed, is far from orthogonal to the bar's tangent
    tr = get_solver().tr
    post = arm.get_posture(sol.posture)
    p = pb.parameter_vector(sol.weights, SUBJECT, post.duration, None)
    cs = costates(tr, sol._lam_g, p)
    q_end = tr.states(sol._w)[-1] / pb.Q_SCALE
    assert transversality_residual(tr, q_end, cs[-1, -1], p) < 1e-3
    assert transversality_residual(tr, q_end, cs[tr.nodes // 2, 0], p) > 1e-2
    flipped = cs[-1, -1] * np.array([1, 1, 1, 1, -1, -1, 1, 1])
    assert transversality_residual(tr, q_end, flipped, p) > 1e-2


@pytest.mark.parametrize("model", ["angle_jerk", "torque_change", "geodesic", "hybrid"])
def test_hamiltonian_is_constant_between_the_end_arcs(model) -> None:
    """Costs without μ have short bang arcs of μ at both ends that the grid does not resolve;
    between them (the middle 80 %) H is constant."""
    for posture in ("P1", "P2", "P3"):
        sol = cached_simulate(model, posture)
        assert sol.certificate["hamiltonian_interior_relative_variation"] < 1e-2
        assert sol.certificate["transversality_residual"] < 2e-2


@pytest.mark.parametrize("model", ["energy", "hybrid"])
def test_exact_and_smoothed_absolute_work_agree(model) -> None:
    """tanh(10 z) z ≤ |z| everywhere, so the exact optimum costs at least the smoothed one;
    the two optima are within 5 mm at the end point and 1 % in cost (measured: ≤ 3 mm, 0.5 %)."""
    for posture in ("P2", "P4"):
        smooth = cached_simulate(model, posture)
        exact = cached_simulate(model, posture, energy="exact")
        assert smooth.converged and exact.converged
        d = np.linalg.norm(np.subtract(exact.endpoint, smooth.endpoint))
        assert d < 5e-3
        assert exact.cost >= smooth.cost * (1 - 1e-6)
        assert exact.cost == pytest.approx(smooth.cost, rel=0.01)
        report = smooth.certificate["energy_smoothing"]
        assert report["endpoint_shift_m"] == pytest.approx(d, abs=1e-6)


def test_multistart_keeps_the_best_local_optimum_of_energy() -> None:
    """Energy is non-convex: more starts can only lower the cost (the best is kept)."""
    single = cached_simulate("energy", "P2")
    multi = cached_simulate("energy", "P2", multistart=2)
    assert multi.converged
    assert multi.cost <= single.cost * (1 + 1e-9)
    assert multi.iterations > single.iterations
    exact = cached_simulate("energy", "P2", multistart=1, energy="exact")
    assert exact.converged and exact.cost >= multi.cost * (1 - 1e-6)
