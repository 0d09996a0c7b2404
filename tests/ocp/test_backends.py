"""The engine's backends against each other and against the optimality certificate.

- compiled C (reachlab.ocp.compiled) vs CasADi's virtual machine: the same NLP, so the same
  optimum to rounding, and the certificate's conditions hold for both;
- IPOPT without residual checks of the linear solves (``fast_step_computation``, the default)
  vs with them (the previous engine's setting): the same optimum and iterations.

Small problems (4 intervals, compiled at -O0) keep the compile within a few seconds.
"""

from __future__ import annotations

import numpy as np
import pytest

from reachlab import arm, costs
from reachlab.ocp import OcpSolver, compiled
from reachlab.ocp import problem as pb

SUBJECT = arm.Subject.from_anthropometry(70.0, 1.76)


def _solve(solver: OcpSolver, model: str, posture: str, **kw):
    post = arm.get_posture(posture)
    return solver.solve(costs.MODELS[model], SUBJECT, post.theta, post.duration, **kw)


def _assert_same_optimum(a, b, end_mm: float = 1e-3) -> None:
    assert a.converged and b.converged
    assert 1000 * np.hypot(*np.subtract(a.endpoint, b.endpoint)) < end_mm
    assert a.cost == pytest.approx(b.cost, rel=1e-7)


def test_compiled_library_gives_the_virtual_machines_optimum(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("REACHLAB_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(compiled, "CFLAGS", ("-O0", "-fPIC", "-shared"))
    monkeypatch.setenv("REACHLAB_OCP_COMPILE", "cached")  # an empty cache: the VM, no build
    vm = OcpSolver("bar", nodes=4)
    ref = _solve(vm, "effort", "P2")
    assert not any(vm.compiled.values())
    assert not list(tmp_path.rglob("*.so"))

    monkeypatch.setenv("REACHLAB_OCP_COMPILE", "1")
    cc = OcpSolver("bar", nodes=4)
    sol = _solve(cc, "effort", "P2")
    assert all(cc.compiled.values()) and len(list(tmp_path.rglob("ocp_*.so"))) == 1
    _assert_same_optimum(sol, ref)
    assert sol.iterations == ref.iterations
    for cert in (sol.certificate, ref.certificate):
        assert cert["constraint_violation"] < 1e-6
        assert cert["transversality_residual"] < 1e-3
    assert sol.certificate["hamiltonian_relative_variation"] == pytest.approx(
        ref.certificate["hamiltonian_relative_variation"], rel=1e-6, abs=1e-9
    )
    # a warm re-solve (same active costs, other weights, other posture) uses the library too
    post = arm.get_posture("P4")
    w = 1.1 * costs.MODELS["effort"]
    a = cc.solve(w, SUBJECT, post.theta, post.duration, warm_start=sol)
    b = vm.solve(w, SUBJECT, post.theta, post.duration, warm_start=ref)
    _assert_same_optimum(a, b)
    assert all(cc.compiled.values()) and len(cc.compiled) == 2
    assert len(list(tmp_path.rglob("ocp_*.so"))) == 1
    # another set of active costs is another NLP, hence another key
    mix = np.asarray(costs.weights_vector(weights={"effort": 1.0, "torque": 1.0})) > 0
    only = costs.MODELS["effort"] > 0
    assert compiled.structure_key(cc.tr.nlp(mix)) != compiled.structure_key(cc.tr.nlp(only))

    # "cached": a new process (here: solver) finds it; another structure gets another key
    monkeypatch.setenv("REACHLAB_OCP_COMPILE", "cached")
    again = OcpSolver("bar", nodes=4)
    _solve(again, "effort", "P2")
    assert all(again.compiled.values())
    full = np.ones(costs.N_COSTS, dtype=bool)
    point = OcpSolver("point", nodes=4)
    assert compiled.structure_key(point.tr.nlp(full)) != compiled.structure_key(cc.tr.nlp(full))
    monkeypatch.setenv("REACHLAB_OCP_COMPILE", "0")
    off = OcpSolver("bar", nodes=4)
    _solve(off, "effort", "P2")
    assert not any(off.compiled.values())


def test_fast_step_computation_keeps_the_previous_optimum(monkeypatch) -> None:
    monkeypatch.setenv("REACHLAB_OCP_COMPILE", "0")
    new = OcpSolver("bar")
    old = OcpSolver("bar", ipopt_options={"fast_step_computation": "no"})
    for posture in ("P1", "P4"):
        a, b = _solve(new, "hand_jerk", posture), _solve(old, "hand_jerk", posture)
        _assert_same_optimum(a, b, end_mm=1e-4)
        assert a.iterations == b.iterations
        ca, cb = a.certificate, b.certificate
        assert ca["hamiltonian_interior_relative_variation"] < 1e-2
        assert (
            ca["hamiltonian_interior_relative_variation"]
            <= 1.01 * (cb["hamiltonian_interior_relative_variation"]) + 1e-9
        )
        assert ca["transversality_residual"] < 2e-2
        # the solution is a KKT point of the NLP itself, not only close to the old one
        g = np.asarray(new._g_fn(a._w, pb.parameter_vector(a.weights, SUBJECT,
                                                            arm.get_posture(posture).duration,
                                                            None))).ravel()  # fmt: skip
        assert np.abs(g).max() < 1e-8
