"""How sure are we? The bootstrap, the profile of indistinguishable mixes and the
cross-validation, checked against known synthetic truth.

Small problems (one or two postures, few trials, 12 collocation intervals, few resamples) keep
the folder within its time budget; bench/calibration.py measures coverage at study scale.
"""

from __future__ import annotations

import numpy as np
import pytest

from reachlab.arm import Subject
from reachlab.cli import main
from reachlab.costs import COST_NAMES, weights_vector
from reachlab.ioc import run_ioc
from reachlab.ioc.metrics import Phi1, time_normalised
from reachlab.ioc.result import IocResult
from reachlab.ioc.synthetic import synthetic_conditions
from reachlab.ioc.uncertainty.bootstrap import bootstrap, bootstrap_resamples
from reachlab.ioc.uncertainty.common import Setup
from reachlab.ioc.uncertainty.crossval import cross_validate
from reachlab.ioc.uncertainty.profile import profile
from reachlab.ocp import get_solver, path_jacobian

NODES = 12


@pytest.fixture(scope="module")
def subject() -> Subject:
    return Subject.from_anthropometry(70.0, 1.76)


def _solved(subject: Subject, conds, weights: np.ndarray) -> tuple[float, list]:
    """Φ1 of the generating mix solved in the conditions as fitted (their mean start), and
    its solutions."""
    solver = get_solver(nodes=NODES)
    phis, sols = [], []
    for c in conds:
        sol = solver.solve(weights, subject, c.theta0, c.duration)
        assert sol.converged
        phis.append(Phi1(c.paths).errors(time_normalised(sol.t, sol.hand)).phi)
        sols.append(sol)
    return float(np.mean(phis)), sols


@pytest.mark.slow
def test_bootstrap_interval_and_phi_floor_hold_the_known_truth(subject) -> None:
    # the hybrid with its two costs searched: one free weight, identifiable from two postures
    truth = {"angle_acceleration": 0.1, "energy": 1.0}
    conds, nominal = synthetic_conditions(
        subject, weights_vector(weights=truth), ("P1", "P2"), trials=6, noise_mm=2.0,
        endpoint_sd=0.005, posture_sd_deg=0.5, seed=4, nodes=NODES,
    )  # fmt: skip
    true_mean = np.mean([n.contributions for n in nominal], axis=0)
    costs = ["angle_acceleration", "energy"]
    fit = run_ioc(subject, conds, method="fast", costs=costs, nodes=NODES)
    unc = bootstrap(subject, conds, fit, 8, level=0.9, seed=2, processes=2, nodes=NODES)
    assert unc["status"] == "complete" and unc["used"] == 8
    for name in ("angle_acceleration", "energy"):
        iv = unc["contributions"][name]
        true = true_mean[COST_NAMES.index(name)]
        assert iv["low"] <= true <= iv["high"], (name, iv, true)
        # an interval that says something: narrower than 20 pp, not covering truth ± 20 pp
        assert 0 < iv["high"] - iv["low"] < 0.2
    for name in ("angle_jerk", "geodesic"):  # not searched: no share in any resample
        assert unc["contributions"][name]["high"] == 0.0
    assert set(unc["by_condition"]) == {"P1", "P2"}
    # the floor is what the data cannot resolve: the generating mix is within it of the optimum
    assert unc["phi_floor"] > 0
    phi_true, _ = _solved(subject, conds, weights_vector(weights=truth))
    assert phi_true <= fit.phi + unc["phi_floor"]
    # a resample is the same whichever process or job part runs it
    setup = Setup.from_result(subject, conds, fit, nodes=NODES)
    again = bootstrap_resamples(setup, [5], seed=2)[0]
    first = next(r for r in unc["resamples"] if r["index"] == 5)
    assert again["phi"] == pytest.approx(first["phi"], rel=1e-9)


@pytest.mark.slow
def test_the_profile_of_two_collinear_costs_spans_both(subject) -> None:
    # from P1, at an angle-acceleration optimum, energy and geodesic move the path alike
    truth = weights_vector(weights={"angle_acceleration": 1.0, "energy": 2.0})
    conds, nominal = synthetic_conditions(
        subject, truth, ("P1",), trials=6, noise_mm=1.0, endpoint_sd=0.003, posture_sd_deg=0.3,
        seed=1, nodes=NODES,
    )  # fmt: skip
    solver = get_solver(nodes=NODES)
    c = conds[0]
    jac = path_jacobian(solver, nominal[0], subject, c.theta0, c.duration, None)
    e, g = (jac[:, :, COST_NAMES.index(n)].ravel() for n in ("energy", "geodesic"))
    assert abs(e @ g) / (np.linalg.norm(e) * np.linalg.norm(g)) > 0.95  # collinear columns
    phi, (at_truth,) = _solved(subject, conds, truth)
    # the profile around the generating mix itself, with a floor of 0.5 mm
    ref = IocResult(
        cost_names=COST_NAMES, weights=truth, phi=phi, status="converged", method="fast",
        metric="phi1", n_solves=0, wall_time_s=0.0, outer_iterations=0,
        contributions={c.name: at_truth.contributions},
        searched=("angle_acceleration", "geodesic", "energy"), fixed="angle_acceleration",
        rescaling=np.array([1e2, 1e1, 1e3, 1e2, 1e4, 1e5, 1e4, 1.0]), extra={"target": "bar"},
    )  # fmt: skip
    ident = profile(subject, conds, ref, 5e-4, processes=2, nodes=NODES)
    share = at_truth.contributions[COST_NAMES.index("energy")]
    assert share > 0.2
    # each of the pair can take the other's place: energy down to ~0, geodesic up to ~its share
    assert ident["energy"]["min"] < 0.05 and ident["energy"]["min_trades_with"] == "geodesic"
    assert ident["geodesic"]["min"] == 0.0 and ident["geodesic"]["max"] > 0.8 * share
    assert ident["energy"]["min"] <= share <= ident["energy"]["max"]
    # the reported extreme is a real mix: solved again here, within the threshold
    w = np.array([ident["energy"]["min_weights"][n] for n in COST_NAMES])
    sol = solver.solve(w, subject, c.theta0, c.duration)
    assert sol.converged
    assert Phi1(c.paths).errors(time_normalised(sol.t, sol.hand)).phi <= ident["phi_threshold"]
    assert sol.contributions[COST_NAMES.index("energy")] == pytest.approx(
        ident["energy"]["min"], abs=0.01
    )


@pytest.mark.slow
def test_cross_validation_the_generating_single_cost_wins_its_left_out_posture(subject) -> None:
    conds, _ = synthetic_conditions(
        subject, weights_vector("angle_jerk"), ("P1", "P2"), trials=4, noise_mm=1.0,
        endpoint_sd=0.003, posture_sd_deg=0.3, seed=3, nodes=NODES,
    )  # fmt: skip
    models = ("angle_jerk", "hand_jerk", "angle_acceleration", "torque_change")
    cv = cross_validate(
        subject, conds, costs=["angle_jerk", "hand_jerk"], nodes=NODES, models=models,
        processes=2,
    )  # fmt: skip
    assert set(cv) == {"P1", "P2"}
    for fold in cv.values():
        phis = fold["single_cost_phi"]
        assert fold["best_single_cost"] == "angle_jerk"
        assert phis["angle_jerk"] < min(phis[m] for m in models if m != "angle_jerk")
        # the mix fitted on the other posture predicts this one about as well as the truth
        assert fold["phi"] <= phis["angle_jerk"] + 1e-3
        assert fold["e_cart"] + fold["e_curv"] == pytest.approx(fold["phi"])


def test_cli_checks_the_uncertainty_options_before_reading_any_file(capsys) -> None:
    base = ["ioc", "--trials", "missing.trc", "--height", "1.8", "--mass", "70"]
    assert main([*base, "--bootstrap", "1"]) == 2
    assert "--bootstrap needs at least 2" in capsys.readouterr().err
    assert main([*base, "--bias", "1"]) == 2
    assert "--bias needs at least 2 simulations, got 1" in capsys.readouterr().err
    assert main([*base, "--profile", "--metric", "phi2"]) == 2
    assert "--profile is defined on Φ1" in capsys.readouterr().err
    assert main([*base, "--bootstrap", "5", "--level", "1.5"]) == 2
    assert "--level" in capsys.readouterr().err
