"""Multiple shooting (reachlab.ocp.shooting) against collocation, the reference transcription,
and against its own optimality conditions and a finite difference of its sensitivities.

The two transcriptions discretise the same declared problem differently (μ linear per stage on
two stages per interval vs Radau polynomials), so they agree to their discretisation errors, not
to rounding: the whole hand path within ``PATH_MM`` (which also says energy found the same local
optimum: its other optima end centimetres away), costs within ``COST_REL`` (bench/ocp_compare.py
measures all 45 model x posture pairs).  IPOPT and FATROP solve the same shooting NLP: the same
optimum to the solver tolerance.
"""

from __future__ import annotations

import numpy as np
import pytest

from reachlab import arm, costs
from reachlab.ocp import get_solver, path_jacobian
from reachlab.ocp.certificate import shooting_costates, transversality_residual

from ._cache import cached_simulate

SUBJECT = arm.Subject.from_anthropometry(70.0, 1.76)
PATH_MM = 0.5
COST_REL = {"angle_jerk": 4e-3, "hand_jerk": 4e-3, "energy": 4e-3, "hybrid": 4e-3}
CASES = [("angle_jerk", "P1"), ("hand_jerk", "P4"), ("effort", "P2"), ("torque", "P3"),
         ("geodesic", "P5"), ("hybrid", "P2"), ("energy", "P3")]  # fmt: skip


def _path_mm(a, b) -> float:
    return 1000 * float(np.linalg.norm(a.hand - b.hand, axis=1).max())


@pytest.mark.parametrize(("model", "posture"), CASES)
def test_shooting_gives_collocations_optimum(model, posture) -> None:
    ref = cached_simulate(model, posture)
    sol = cached_simulate(model, posture, transcription="shooting")
    assert ref.converged and sol.converged
    assert _path_mm(sol, ref) < PATH_MM
    assert sol.cost == pytest.approx(ref.cost, rel=COST_REL.get(model, 1e-3))
    cert = sol.certificate
    assert cert["constraint_violation"] < 1e-6
    assert cert["hamiltonian_interior_relative_variation"] < 1e-2
    assert cert["transversality_residual"] < 1e-3


def test_ipopt_and_fatrop_solve_the_same_nlp() -> None:
    post = arm.get_posture("P4")
    w = costs.MODELS["torque_change"]
    a, b = (
        get_solver("bar", transcription="shooting", backend=k).solve(w, SUBJECT, post.theta,
                                                                     post.duration)
        for k in ("ipopt", "fatrop")
    )  # fmt: skip
    assert a.converged and b.converged
    assert _path_mm(a, b) < 1e-3
    assert a.cost == pytest.approx(b.cost, rel=1e-7)
    assert np.allclose(a._lam_g, b._lam_g, rtol=1e-3, atol=1e-6 * np.abs(a._lam_g).max())


def test_costates_from_the_gap_multipliers_are_the_pmp_costates() -> None:
    """H = p·f + L constant (effort is regular) and p(T) orthogonal to the bar's tangent; the
    same multipliers read without the objective scale σ, or p(T) with its torque part
    reversed, fail both (negative controls)."""
    sol = cached_simulate("effort", "P1", transcription="shooting")
    cert = sol.certificate
    assert cert["hamiltonian_relative_variation"] < 1e-3
    assert cert["transversality_residual"] < 1e-6
    tr = get_solver("bar", transcription="shooting").tr
    post = arm.get_posture("P1")
    from reachlab.ocp import problem as pb

    p = tr.nlp_parameters(pb.parameter_vector(sol.weights, SUBJECT, post.duration, None),
                          pb.equilibrium_state(SUBJECT, post.theta))  # fmt: skip
    cs = shooting_costates(tr, sol._lam_g, p)
    x = sol._w[tr._rows_x]
    f, lagr = tr.lagrangian_fn(x[1:].T, sol._w[tr._rows_u].T, p)
    ham = (cs[1:] * np.asarray(f).T).sum(axis=1) + np.asarray(lagr).ravel()
    wrong = (cs[1:] * p[pb.LAYOUT.inv_scale] * np.asarray(f).T).sum(axis=1) + np.asarray(
        lagr
    ).ravel()
    assert np.ptp(ham) / np.abs(ham).max() < 1e-3
    assert np.ptp(wrong) / np.abs(wrong).max() > 0.1
    q_end = x[-1, :8]
    flipped = cs[-1, :8] * np.array([1, 1, 1, 1, -1, -1, 1, 1])
    assert transversality_residual(tr, q_end, flipped, p) > 1e-2


def test_path_jacobian_matches_a_finite_difference() -> None:
    """The fast IOC's sensitivity d hand(t)/dα through the shooting NLP's KKT system, against
    two re-solves at α ± δ (central difference)."""
    solver = get_solver("bar", transcription="shooting")
    post = arm.get_posture("P2")
    w = costs.weights_vector(weights={"angle_acceleration": 1.0, "torque_change": 0.1})
    sol = solver.solve(w, SUBJECT, post.theta, post.duration)
    jac = path_jacobian(solver, sol, SUBJECT, post.theta, post.duration, None, n=50)
    i = costs.COST_NAMES.index("torque_change")
    step = 1e-3 * w[i] * 10
    hands = []
    for sign in (1, -1):
        w2 = w.copy()
        w2[i] += sign * step
        s2 = solver.solve(w2, SUBJECT, post.theta, post.duration, warm_start=sol)
        t = np.linspace(0.0, post.duration, 50)
        th = solver.tr.angles(s2._w, post.duration, t)
        hands.append(np.column_stack(arm.fingertip(SUBJECT, th[:, 0], th[:, 1])))
    fd = (hands[0] - hands[1]) / (2 * step)
    assert np.abs(fd).max() > 1e-3  # the path does move
    assert np.abs(jac[:, :, i] - fd).max() < 1e-2 * np.abs(fd).max()
