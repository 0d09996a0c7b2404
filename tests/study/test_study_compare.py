"""Model comparison on movements whose planning cost is known: the true model must win."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from reachlab.analysis import load_trial
from reachlab.arm import Subject
from reachlab.compare import bar_costs, compare_models, d_and_r, measured_condition
from reachlab.costs import MODELS
from reachlab.ocp import get_solver
from reachlab.synth import write_study


@pytest.fixture(scope="module")
def angle_acceleration_study(tmp_path_factory: pytest.TempPathFactory) -> tuple:
    out = tmp_path_factory.mktemp("aa-study")
    manifest = write_study(
        out, n_subjects=1, trials=3, postures=("P1", "P2", "P4"), model="angle_acceleration"
    )
    record = manifest["subjects"][0]
    subject = Subject.from_anthropometry(record["mass"], record["height"])
    grouped: dict[str, list[dict]] = {}
    for trial in manifest["trials"]:
        analysis = load_trial(Path(out) / trial["file"], subject=subject)
        grouped.setdefault(trial["condition"], []).append(analysis.to_dict())
    return subject, [measured_condition(name, trials) for name, trials in grouped.items()]


@pytest.mark.slow
def test_the_generating_model_fits_best(angle_acceleration_study: tuple) -> None:
    subject, conditions = angle_acceleration_study
    models = ["angle_acceleration", "energy", "torque"]
    result = compare_models(subject, conditions, models=models)
    assert result["status"] == "completed"
    areas = result["delta_paths_mean_cm2"]
    assert min(areas, key=areas.get) == "angle_acceleration"
    rp = result["parameters"]["rp"]
    assert min(models, key=lambda m: rp[m]["d"]) == "angle_acceleration"
    # angle acceleration plans nearly straight joint-space paths (r² = 1 but where the bound on
    # μ is active at the very start and end); energy's single-joint strategies are far from it
    r2 = result["parameters"]["joint_coupling_r2"]
    assert min(r2["angle_acceleration"]["predicted"]) > 0.99
    assert min(r2["energy"]["predicted"]) < min(r2["angle_acceleration"]["predicted"])
    measured = result["measured"]["P1"]
    assert measured["n_trials"] == 3 and len(measured["speed_mean"]) == 200
    # Fig. 9's ±1 sd: the spread of the per-trial values, from the trials' own paths
    rp_trials = np.asarray(measured["paths"])[:, -1, 1] / (subject.l1 + subject.l2)
    assert measured["parameters"]["rp"] == pytest.approx(rp_trials.mean(), rel=1e-12)
    assert measured["parameters_sd"]["rp"] == pytest.approx(rp_trials.std(), rel=1e-9)
    assert measured["parameters_sd"]["rp"] > 0  # three noisy synthetic trials differ
    assert set(measured["parameters_sd"]) == set(measured["parameters"])


@pytest.mark.slow
def test_free_end_point_optimum_sits_at_the_bottom_of_the_bar_cost_curve(
    angle_acceleration_study: tuple,
) -> None:
    """Fig. 7: the point-to-point costs along the bar are bounded below by the free-height
    optimum, and their minimum lies where the free-height solution ends."""
    subject, conditions = angle_acceleration_study
    cond = conditions[0]
    weights = MODELS["hybrid"]
    free = get_solver(target="bar").solve(weights, subject, cond.theta0, cond.duration)
    assert free.converged
    curve = bar_costs(weights, subject, cond, step=0.03)
    costs = np.array([np.inf if c is None else c for c in curve["cost"]])
    assert np.isfinite(costs).sum() >= 0.8 * len(costs)
    assert costs.min() >= free.cost * (1 - 1e-3)
    assert abs(curve["minimum_y"] - free.hand[-1, 1]) <= 0.03 + 1e-9
    assert curve["near_optimal"][int(np.argmin(costs))]


def test_d_is_the_cumulative_squared_error_and_r_the_correlation() -> None:
    out = d_and_r([1.0, 2.0, 4.0], [1.0, 2.0, 3.0])
    assert out["d"] == pytest.approx(1.0)
    assert out["r"] == pytest.approx(np.corrcoef([1, 2, 4], [1, 2, 3])[0, 1])
    assert d_and_r([None, 1.0], [1.0, None]) == {"d": None, "r": None, "n": 0}


def test_a_prediction_that_did_not_converge_is_left_out_of_d_r_and_delta_paths(
    angle_acceleration_study: tuple,
) -> None:
    """A condition no model can reach (P2 to the bar in 0.15 s needs joint speeds beyond the
    bounds) next to a real one: d and Δpaths are the real condition's alone, and the count says
    one prediction was left out."""
    import dataclasses

    from reachlab.arm import get_posture

    subject, conditions = angle_acceleration_study
    good = conditions[0]
    bad = dataclasses.replace(
        conditions[1], name="too_fast", theta0=get_posture("P2").theta, duration=0.15
    )
    result = compare_models(subject, [good, bad], models=["angle_acceleration"])
    pred = result["predicted"]["angle_acceleration"]
    assert pred[good.name]["converged"] and not pred["too_fast"]["converged"]
    assert result["not_converged"] == {"angle_acceleration": ["too_fast"]}
    assert result["n_not_converged"] == 1
    rp = result["parameters"]["rp"]["angle_acceleration"]
    assert rp["n"] == 1 and rp["excluded"] == ["too_fast"]
    measured_rp = result["measured"][good.name]["parameters"]["rp"]
    assert rp["d"] == pytest.approx((pred[good.name]["parameters"]["rp"] - measured_rp) ** 2)
    solo = compare_models(subject, [good], models=["angle_acceleration"])
    assert result["delta_paths_mean_cm2"] == pytest.approx(solo["delta_paths_mean_cm2"])
    # every solve capped at 1 µs: nothing converges, nothing is averaged
    capped = compare_models(subject, [good], models=["angle_acceleration"], max_wall_time=1e-6)
    assert capped["n_not_converged"] == 1
    assert capped["parameters"]["rp"]["angle_acceleration"]["d"] is None
    assert capped["delta_paths_mean_cm2"]["angle_acceleration"] is None
