"""Inverse optimal control on synthetic recordings with known weights.

The data: OCP optima for the true weights from three postures, 20 trials each with start-posture
and end-point variability, 2 mm marker noise, 10 Hz filtering (reachlab.ioc.synthetic).  The IOC
must recover the cost contributions within 5 percentage points and fit at least as well (Φ1) as
the true weights do.  The searched costs are restricted to a few (the full eight-cost recovery
runs in bench/ioc.py) to keep the folder within its time budget.
"""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

from reachlab.arm import Subject, get_posture
from reachlab.costs import COST_NAMES, MODELS, TYPICAL_COST, weights_vector
from reachlab.errors import ParameterError
from reachlab.ioc import Condition, run_ioc
from reachlab.ioc.bilevel import Tracker, sensitivity_rescaling
from reachlab.ioc.inner import InnerConfig, InnerEvaluator
from reachlab.ioc.metrics import Phi1, time_normalised
from reachlab.ioc.pool import InnerPool
from reachlab.ioc.synthetic import synthetic_conditions
from reachlab.ocp import get_solver, path_jacobian

POSTURES = ("P1", "P2", "P4")
HYBRID = {"angle_acceleration": 0.1, "energy": 1.0}
THREE = {"hand_jerk": 0.003, "angle_acceleration": 0.1, "energy": 1.0}
NO_ACCELERATION = {"hand_jerk": 0.003, "energy": 1.0}


@pytest.fixture(scope="module")
def subject() -> Subject:
    return Subject.from_anthropometry(70.0, 1.76)


def _data(subject: Subject, weights: dict[str, float]):
    conds, nominal = synthetic_conditions(
        subject, weights_vector(weights=weights), POSTURES, trials=20, noise_mm=2.0,
        endpoint_sd=0.003, posture_sd_deg=0.5, seed=1,
    )  # fmt: skip
    phi_true = np.mean(
        [
            Phi1(c.paths).errors(time_normalised(n.t, n.hand)).phi
            for c, n in zip(conds, nominal, strict=True)
        ]
    )
    return conds, nominal, float(phi_true)


@pytest.fixture(scope="module")
def hybrid(subject):
    return _data(subject, HYBRID)


def _check_recovery(result, nominal, phi_true: float, tol_pp: float = 5.0) -> None:
    worst = max(
        100 * np.max(np.abs(result.contributions[name] - sol.contributions))
        for name, sol in zip(POSTURES, nominal, strict=True)
    )
    assert worst <= tol_pp, f"contributions off by {worst:.1f} pp"
    assert result.phi <= phi_true * (1 + 1e-6)


@pytest.mark.slow
def test_bilevel_recovers_the_hybrid_and_a_zero_weight_stays_near_zero(subject, hybrid) -> None:
    conds, nominal, phi_true = hybrid
    progress: list[dict] = []
    result = run_ioc(
        subject, conds, method="bilevel", costs=["angle_acceleration", "energy", "geodesic"],
        progress=progress.append,
    )  # fmt: skip
    _check_recovery(result, nominal, phi_true)
    assert result.mean_contributions()[COST_NAMES.index("geodesic")] < 0.05
    # a report the worker can publish, and a JSON-able result
    assert {"fraction", "message", "iteration", "phi"} <= set(progress[0])
    assert progress[-1]["fraction"] == 1.0
    d = json.loads(json.dumps(result.to_dict(), allow_nan=False))
    assert d["table3_error"] == pytest.approx(
        np.mean([(result.e_cart[c] + result.e_curv[c]) / 2 for c in POSTURES])
    )
    assert abs(sum(d["weights_normalised"].values()) - 1) < 1e-12
    assert set(d["fitted"]["P1"]) >= {"t", "hand", "rp", "mv_deg", "sipc"}
    best = [h["best_phi"] for h in d["history"]]
    assert all(b2 <= b1 for b1, b2 in itertools.pairwise(best))
    assert d["n_solves"] >= 3 * d["outer_iterations"]


@pytest.mark.slow
def test_fast_recovers_a_three_cost_mix_with_few_solves(subject) -> None:
    conds, nominal, phi_true = _data(subject, THREE)
    costs = ["hand_jerk", "angle_acceleration", "energy", "torque"]
    result = run_ioc(subject, conds, method="fast", costs=costs)
    _check_recovery(result, nominal, phi_true)
    assert result.mean_contributions()[COST_NAMES.index("torque")] < 0.03  # true weight 0
    assert result.outer_iterations <= 20


@pytest.mark.slow
def test_a_mix_without_angle_acceleration_releases_the_fixed_weight(subject) -> None:
    conds, nominal, phi_true = _data(subject, NO_ACCELERATION)
    result = run_ioc(
        subject, conds, method="fast", costs=["hand_jerk", "angle_acceleration", "energy"]
    )
    assert result.fixed != "angle_acceleration"
    assert any("released" in n for n in result.notes)
    _check_recovery(result, nominal, phi_true)


def test_scale_invariance(subject, hybrid) -> None:
    solver = get_solver()
    post = get_posture("P2")
    alpha = weights_vector(weights={"angle_acceleration": 0.07, "energy": 1.0, "torque": 1e-3})
    a = solver.solve(alpha, subject, post.theta, post.duration)
    b = solver.solve(250.0 * alpha, subject, post.theta, post.duration)
    assert a.converged and b.converged
    assert np.abs(a.hand - b.hand).max() < 1e-6
    assert np.allclose(a.contributions, b.contributions, atol=1e-6)
    # the IOC started from α and from λα follows the same search to the same answer
    conds = hybrid[0][:2]
    kw = dict(method="bilevel", costs=["angle_acceleration", "energy"], max_evaluations=4)
    r1 = run_ioc(subject, conds, initial_weights=alpha, **kw)
    r2 = run_ioc(subject, conds, initial_weights=1e3 * alpha, **kw)
    assert np.allclose(r1.weights_normalised, r2.weights_normalised, rtol=1e-8)
    assert r1.phi == pytest.approx(r2.phi, rel=1e-8)


def test_path_sensitivity_matches_finite_differences(subject) -> None:
    solver = get_solver()
    # every weight positive: no bang arc of μ, so the solution is differentiable in α (at a
    # weakly active bound the derivative is one-sided and the KKT model only approximate)
    post = get_posture("P1")
    alpha = np.array([1e-3, 1e-4, 0.1, 1e-3, 1e-3, 1.0, 1.0, 1e-5])
    sol = solver.solve(alpha, subject, post.theta, post.duration)
    jac = path_jacobian(solver, sol, subject, post.theta, post.duration, None)
    for name in ("hand_jerk", "energy", "torque"):
        i = COST_NAMES.index(name)
        eps = 1e-4 * alpha[i]
        paths = []
        for sign in (1, -1):
            w = alpha.copy()
            w[i] += sign * eps
            s = solver.solve(w, subject, post.theta, post.duration, warm_start=sol)
            assert s.converged
            paths.append(time_normalised(s.t, s.hand))
        fd = (paths[0] - paths[1]) / (2 * eps)
        assert np.abs(jac[:, :, i] - fd).max() <= 1e-4 * np.abs(fd).max()


def test_path_sensitivity_with_bang_arcs_matches_finite_differences(subject) -> None:
    """Jerk costs: μ rides its bound |μ| = 5000 on short arcs at both ends, some of its values
    weakly active.  The derivative of IPOPT's (barrier) solution must still match central
    differences of cold solves (an active set by a distance test alone was off by 50-160 %)."""
    solver = get_solver()
    for posture, model in (("P1", "hand_jerk"), ("P3", "angle_jerk")):
        post = get_posture(posture)
        alpha = MODELS[model].copy()
        alpha[alpha == 0] = 1e-6
        i = COST_NAMES.index("torque")
        step = np.zeros_like(alpha)
        step[i] = 0.03 * float(alpha @ TYPICAL_COST) / TYPICAL_COST[i]
        alpha[i] = 2 * step[i]  # a small torque share, so that α ± step stays non-negative
        sol = solver.solve(alpha, subject, post.theta, post.duration)
        assert sol.converged
        jac = path_jacobian(solver, sol, subject, post.theta, post.duration, None)
        paths = []
        for sign in (1, -1):
            s = solver.solve(alpha + sign * step, subject, post.theta, post.duration)
            assert s.converged
            paths.append(time_normalised(s.t, s.hand))
        fd = (paths[0] - paths[1]) / 2
        assert np.abs(fd).max() > 1e-5  # a step the path feels (m)
        assert np.abs(jac @ step - fd).max() <= 0.02 * np.abs(fd).max()


def test_sensitivity_rescaling_is_the_gradient_of_the_optimal_cost(subject) -> None:
    """Text S2 Eq. 7: finite differences of C*(α) against the envelope theorem ∂C*/∂αi = Ci."""
    post = get_posture("P1")
    cond = Condition("P1", post.theta, post.duration, [np.tile([0.5, 0.0], (200, 1))])
    alpha = weights_vector(weights={"angle_jerk": 1e-3, "angle_acceleration": 0.1, "energy": 1.0})
    solver = get_solver()
    base = solver.solve(alpha, subject, post.theta, post.duration)
    for name in ("angle_jerk", "energy"):
        i = COST_NAMES.index(name)
        eps = 1e-3 * alpha[i]
        w = alpha.copy()
        w[i] += eps
        up = solver.solve(w, subject, post.theta, post.duration, warm_start=base)
        assert (up.cost - base.cost) / eps == pytest.approx(base.costs[i], rel=2e-3)
    with InnerPool(subject, [cond], [Phi1(cond.paths)], InnerConfig()) as pool:
        r = sensitivity_rescaling(Tracker(pool, "phi1"), [1, 2, 6], alpha)
    assert r[1] == pytest.approx(10.0)
    assert r[6] / r[2] == pytest.approx(base.costs[2] / base.costs[6], rel=1e-6)
    assert r[0] == 0.0


def test_run_with_the_sensitivity_rescaling(subject, hybrid) -> None:
    result = run_ioc(
        subject, hybrid[0][:2], method="fast", costs=["angle_acceleration", "energy"],
        rescaling="sensitivity", max_evaluations=3,
    )  # fmt: skip
    assert result.history[0]["stage"] == "sensitivity"
    assert any("sensitivity" in n for n in result.notes)
    r = result.rescaling
    first = result.history[0]
    assert r[COST_NAMES.index("angle_jerk")] == 0.0 and r[2] > 0 and r[6] > 0
    assert first["solves"] == 2 and np.isfinite(result.phi)


@pytest.mark.slow
def test_a_failed_inner_solve_is_penalised_and_recorded(subject, hybrid) -> None:
    with pytest.raises(ParameterError, match="max_evaluations"):
        run_ioc(subject, hybrid[0], costs=["angle_acceleration", "torque"], max_evaluations=0)
    good = hybrid[0][0]
    # P2 to the bar in 0.15 s needs joint speeds beyond the bounds: IPOPT reports infeasible
    bad = Condition("fast", get_posture("P2").theta, 0.15, good.paths)
    result = run_ioc(
        subject, [good, bad], method="bilevel", costs=["angle_acceleration", "torque"],
        max_evaluations=3,
    )  # fmt: skip
    assert "raised from 3 to 4" in result.notes[0]
    n = result.outer_iterations
    assert n >= 3 and result.failed_solves == n
    assert result.extra["failures_by_condition"] == {"fast": n}
    assert all(h["failed"] == 1 for h in result.history)
    # the best point still fails one condition: a result, but never a converged one
    assert result.status == "not_converged" and not result.converged
    assert "fast" in result.status_detail
    assert result.fitted["fast"]["converged"] is False
    d = json.loads(json.dumps(result.to_dict(), allow_nan=False))
    assert d["status"] == "not_converged" and d["converged"] is False


def test_a_run_stopped_at_its_evaluation_cap_is_not_converged(subject, hybrid) -> None:
    # one free weight: BOBYQA's first model takes 2n + 1 = 3 points, the cap of 4 leaves no room
    result = run_ioc(
        subject, hybrid[0][:2], method="bilevel", costs=["angle_acceleration", "energy"],
        max_evaluations=4,
    )  # fmt: skip
    assert result.outer_iterations == 4 and result.failed_solves == 0
    assert result.status == "not_converged" and "evaluation cap" in result.status_detail
    assert result.to_dict()["converged"] is False
    assert np.isfinite(result.phi)  # the best point seen is still reported


@pytest.mark.parametrize("method", ["bilevel", "fast"])
def test_a_run_whose_inner_solves_all_fail_is_failed(subject, hybrid, method) -> None:
    # a wall-clock cap of 1 µs per IPOPT run: no inner solve can converge
    result = run_ioc(
        subject, hybrid[0][:2], method=method, costs=["angle_acceleration", "energy"],
        max_evaluations=4, max_wall_time=1e-6,
    )  # fmt: skip
    assert result.failed_solves == 2 * result.outer_iterations > 0
    assert result.status == "failed" and "no inner solve converged" in result.status_detail
    assert not np.isfinite(result.phi) and not result.weights.any()
    assert result.contributions == {}
    d = json.loads(json.dumps(result.to_dict(), allow_nan=False))
    assert d["phi"] is None and d["converged"] is False


def test_a_failed_lp_step_is_not_a_converged_search(subject, hybrid) -> None:
    from reachlab.ioc.bilevel import Search
    from reachlab.ioc.fast import _lp_step

    conds = hybrid[0][:2]
    alpha = weights_vector(weights=HYBRID)
    with InnerPool(subject, conds, [Phi1(c.paths) for c in conds], InnerConfig()) as pool:
        ev = Tracker(pool, "phi1")(alpha, sensitivity=True)
    search = Search([2, 6], 2, alpha.copy())
    x = np.ones(1)
    step, predicted, error = _lp_step(ev, search, [Phi1(c.paths) for c in conds], x, x - 0.5,
                                      x + 0.5)  # fmt: skip
    assert error is None and predicted <= ev.phi  # a sound model: a step
    ev.records[0].jacobian[5, 0, 6] = np.nan  # a degenerate sensitivity
    step, predicted, error = _lp_step(ev, search, [Phi1(c.paths) for c in conds], x, x - 0.5,
                                      x + 0.5)  # fmt: skip
    assert error is not None and "LP step failed" in error and np.array_equal(step, x)


def test_lp_rows_left_out_never_change_the_lp_optimum(subject, hybrid) -> None:
    """Samples that cannot be the maximum anywhere in the box are dropped: the LP's optimum
    is that of the full LP, for a small and for a large box."""
    from scipy.optimize import linprog

    from reachlab.ioc.bilevel import Search
    from reachlab.ioc.fast import _linear_terms, lp_rows

    conds = hybrid[0]
    metrics = [Phi1(c.paths) for c in conds]
    alpha = weights_vector(weights=THREE)
    with InnerPool(subject, conds, metrics, InnerConfig()) as pool:
        ev = Tracker(pool, "phi1")(alpha, sensitivity=True)
    search = Search([0, 2, 6], 2, alpha.copy())
    terms = _linear_terms(ev, search, metrics)
    n, nc = 2, len(terms)
    cost = np.concatenate([np.zeros(n), np.full(2 * nc, 1.0 / nc)])
    for radius in (0.02, 0.5):
        bounds = [(-radius, radius)] * n + [(0, None)] * (2 * nc)
        full = linprog(cost, *lp_rows(terms, n), bounds=bounds, method="highs")
        rows, rhs = lp_rows(terms, n, np.full(n, radius))
        pruned = linprog(cost, rows, rhs, bounds=bounds, method="highs")
        assert full.status == 0 and pruned.status == 0
        assert pruned.fun == pytest.approx(full.fun, rel=1e-9, abs=1e-12)
        assert len(rows) < len(lp_rows(terms, n)[0])
        if radius < 0.1:
            assert len(rows) * 5 < len(lp_rows(terms, n)[0])


def test_two_processes_match_one_and_should_stop_ends_the_search(subject, hybrid) -> None:
    conds = hybrid[0][:2]
    metrics = [Phi1(c.paths) for c in conds]
    alpha = weights_vector(weights=HYBRID)
    with InnerPool(subject, conds, metrics, InnerConfig(), processes=1) as one:
        a = one.evaluate(alpha)
    seen: list[dict] = []
    result = run_ioc(
        subject, conds, method="bilevel", costs=["angle_acceleration", "energy"], processes=2,
        initial_weights=alpha, progress=seen.append, should_stop=lambda: len(seen) >= 2,
    )  # fmt: skip
    assert result.status == "stopped"
    assert result.outer_iterations == 2
    assert result.extra["processes"] == 2
    first = result.history[0]
    assert first["phi"] == pytest.approx(np.mean([r.phi for r in a]), rel=1e-6)
    assert first["solves"] == 2


@pytest.mark.slow
def test_phi2_and_multistart_recover_the_hybrid(subject, hybrid) -> None:
    conds, nominal, _ = hybrid
    result = run_ioc(
        subject, conds, metric="phi2", method="bilevel", costs=["angle_acceleration", "energy"],
        starts=2, max_evaluations=8,
    )  # fmt: skip
    worst = max(
        100 * np.max(np.abs(result.contributions[n] - s.contributions))
        for n, s in zip(POSTURES, nominal, strict=True)
    )
    assert worst <= 5.0
    assert result.stability["compared"] == 2
    assert result.stability["contribution_spread_pp"] <= 5.0
    assert [s["kind"] for s in result.starts] == ["r-start", "random"]


def test_a_suspicious_jump_of_phi_triggers_a_basin_check_that_keeps_the_better_optimum(
    subject, hybrid
) -> None:
    cond = hybrid[0][1]  # P2
    metric = Phi1(cond.paths)
    ev = InnerEvaluator(subject, [cond], [metric], InnerConfig())
    far = weights_vector(weights={"torque": 1.0})  # a very different movement first
    near = weights_vector(weights=HYBRID)
    first = ev.solve_one(far, 0)
    assert first.converged and not first.basin_checked  # nothing to compare with yet
    rec = ev.solve_one(near, 0)  # warm-started from the torque optimum: Φ moves a lot
    assert rec.basin_checked and rec.n_solves == 2
    solver = get_solver()
    post = cond.theta0, cond.duration
    warm_only = solver.solve(near, subject, *post, warm_start=ev.warm[cond.name][0].solution)
    cold = solver.solve(near, subject, *post)
    assert rec.cost <= min(warm_only.cost, cold.cost) * (1 + 1e-6)
    assert rec.basin_jump == (warm_only.cost > cold.cost * (1 + 1e-6))
