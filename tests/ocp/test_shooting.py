"""Multiple shooting (reachlab.ocp.shooting) against collocation, the reference transcription,
and against its own optimality conditions and a finite difference of its sensitivities.

The two transcriptions discretise the same declared problem differently (μ linear on two stages
per interval vs Radau polynomials), so they agree to their discretisation errors, not to
rounding.  Measured on all 45 model x posture pairs, cold and warm (bench/ocp_compare.py,
bench/results/ocp_compare_shooting_vm.json): end points within 0.7 mm, whole hand paths within
2 mm and costs within 0.45 % for the smooth costs and hybrid; minimum torque, which rides the
velocity bounds (held at 41 nodes here, at 61 collocation points there), within 3.1 mm;
pure energy is *not* held: in 3 of 5 postures shooting finds other optima (paths 23-68 mm
apart, costs up to 3.7 % higher), even when started from collocation's optimum.  IPOPT and
FATROP solve the same shooting NLP: the same optimum to the solver tolerance.
"""

from __future__ import annotations

import numpy as np
import pytest

from reachlab import arm, costs
from reachlab.ocp import get_solver, path_jacobian
from reachlab.ocp import problem as pb
from reachlab.ocp.certificate import shooting_costates, transversality_residual

from ._cache import cached_simulate

SUBJECT = arm.Subject.from_anthropometry(70.0, 1.76)
END_MM, PATH_MM, COST_REL = 0.75, 2.0, 4.5e-3
BOUND_RIDING = {"torque": 3.5}  # end point and path, mm (see the module doc)
CASES = [("angle_jerk", "P1"), ("effort", "P2"), ("torque", "P1"), ("geodesic", "P3"),
         ("hybrid", "P3")]  # fmt: skip
MIX = costs.weights_vector(weights={"angle_acceleration": 1.0, "torque_change": 0.1})
POST = arm.get_posture("P2")


@pytest.fixture(scope="module")
def mix_solution():
    """The mix solved by the default shooting solver (FATROP), shared by two tests."""
    solver = get_solver("bar", transcription="shooting")
    sol = solver.solve(MIX, SUBJECT, POST.theta, POST.duration)
    assert sol.converged
    return solver, sol


def _path_mm(a, b) -> float:
    return 1000 * float(np.linalg.norm(a.hand - b.hand, axis=1).max())


@pytest.mark.parametrize(("model", "posture"), CASES)
def test_shooting_gives_collocations_optimum(model, posture) -> None:
    ref = cached_simulate(model, posture)
    sol = cached_simulate(model, posture, transcription="shooting")
    assert ref.converged and sol.converged
    end_mm = 1000 * float(np.hypot(*np.subtract(sol.endpoint, ref.endpoint)))
    assert end_mm < BOUND_RIDING.get(model, END_MM)
    assert _path_mm(sol, ref) < BOUND_RIDING.get(model, PATH_MM)
    assert sol.cost == pytest.approx(ref.cost, rel=COST_REL)
    cert = sol.certificate
    assert cert["constraint_violation"] < 1e-6
    assert cert["hamiltonian_interior_relative_variation"] < 1e-2
    assert cert["transversality_residual"] < 1e-3


def test_ipopt_and_fatrop_solve_the_same_nlp(mix_solution) -> None:
    solver, b = mix_solution
    assert solver.backend_for("cold") == "fatrop"
    ipopt = get_solver("bar", transcription="shooting", backend="ipopt")
    a = ipopt.solve(MIX, SUBJECT, POST.theta, POST.duration)
    assert a.converged
    assert _path_mm(a, b) < 1e-3
    assert a.cost == pytest.approx(b.cost, rel=1e-7)
    # the same multipliers too (the certificate and the sensitivities read them)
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


def test_path_jacobian_matches_a_finite_difference(mix_solution) -> None:
    """The fast IOC's sensitivity d hand(t)/dα through the shooting NLP's KKT system, against
    two re-solves at α ± δ (central difference)."""
    solver, sol = mix_solution
    jac = path_jacobian(solver, sol, SUBJECT, POST.theta, POST.duration, None, n=50)
    i = costs.COST_NAMES.index("torque_change")
    step = 1e-2 * MIX[i]
    t = np.linspace(0.0, POST.duration, 50)
    hands = []
    for sign in (1, -1):
        w2 = MIX.copy()
        w2[i] += sign * step
        s2 = solver.solve(w2, SUBJECT, POST.theta, POST.duration, warm_start=sol)
        assert s2.converged
        th = solver.tr.angles(s2._w, POST.duration, t)
        hands.append(np.column_stack(arm.fingertip(SUBJECT, th[:, 0], th[:, 1])))
    fd = (hands[0] - hands[1]) / (2 * step)
    assert np.abs(fd).max() > 1e-3  # the path does move
    assert np.abs(jac[:, :, i] - fd).max() < 1e-2 * np.abs(fd).max()


def test_user_terms_are_realised_by_shooting_too() -> None:
    """A via-point (a point term) and a running term through both transcriptions: the path
    passes the point in both, and the terms' values agree (the reported via-point value is the
    sampled path's own squared gap)."""
    from reachlab.ocp import OcpSolver
    from reachlab.ocp.terms import CostTerm, via_point

    post, w = arm.get_posture("P1"), costs.MODELS["angle_acceleration"]
    base = cached_simulate("angle_acceleration", "P1")
    via = (float(base.hand[100, 0]), float(base.hand[100, 1]) + 0.05)  # 5 cm above, at T/2
    terms = (via_point(*via, at=0.5, weight=1e6), CostTerm("speed", lambda pt: pt.q[2:4]))
    sols = [
        OcpSolver("bar", extra_terms=terms, transcription=t).solve(w, SUBJECT, post.theta,
                                                                   post.duration)
        for t in ("collocation", "shooting")
    ]  # fmt: skip
    for sol in sols:
        assert sol.converged
        gap = float(np.hypot(*(sol.hand[100] - via)))
        assert gap < 1e-3  # the unconstrained path is 50 mm away
        assert sol.certificate["extra_terms"][terms[0].name] == pytest.approx(gap**2, rel=1e-3)
    a, b = (s.certificate["extra_terms"]["speed"] for s in sols)
    assert b == pytest.approx(a, rel=COST_REL)
    assert _path_mm(*sols) < PATH_MM
