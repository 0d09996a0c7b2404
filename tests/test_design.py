"""reachlab.design against what it claims: the information from the analytic path sensitivities
equals that of finite differences of solved paths, and a condition it ranks uninformative leaves
the rivals' *measured* predictions (through the motion analysis, as the IOC sees them) closer
than the noise floor, while its best condition separates them."""

from __future__ import annotations

import math

import numpy as np
import pytest

from reachlab.arm import Subject, fingertip
from reachlab.costs import COST_NAMES
from reachlab.design import Candidate, Noise, design, information, predict, rival_gap
from reachlab.errors import ParameterError
from reachlab.ioc import Condition
from reachlab.ioc.measured import Measurement
from reachlab.ioc.measured import predict as measured_prediction

SUBJECT = Subject.from_anthropometry(70.0, 1.76)
HYBRID = {"angle_acceleration": 0.1, "energy": 1.0}
AJ_ENERGY = {"angle_jerk": 0.0015, "energy": 1.0}


def _cand(name: str, t1: float, t2: float, duration: float = 0.72) -> Candidate:
    return Candidate(name, (math.radians(t1), math.radians(t2)), duration)


def _path(solver, alpha: np.ndarray, cand: Candidate, warm) -> np.ndarray:
    from reachlab.ocp import angles_at

    sol = solver.solve(alpha, SUBJECT, np.array(cand.theta0), cand.duration, warm_start=warm)
    assert sol.converged
    th = angles_at(solver, sol, cand.duration, np.linspace(0, cand.duration, 200))
    return np.column_stack(fingertip(SUBJECT, th[:, 0], th[:, 1]))


def test_information_matches_finite_differences() -> None:
    from reachlab.ocp import get_solver

    solver = get_solver("bar")
    cand = _cand("P2", -90.0, 90.0, 0.71)
    searched = [COST_NAMES.index(c) for c in ("angle_acceleration", "energy")]
    alpha = np.zeros(8)
    alpha[searched] = (0.1, 1.0)
    free = [searched[0]]  # energy fixed: angle acceleration's weight is the free one
    pred, sol = predict(solver, alpha, SUBJECT, cand, searched, free)
    noise = Noise()
    analytic = information(pred, noise, cand.duration)[0, 0]
    # central differences of solved paths along the free weight, projected on the same normals
    h = 0.02 * alpha[free[0]]
    paths = []
    for sign in (1.0, -1.0):
        a = alpha.copy()
        a[free[0]] += sign * h
        paths.append(_path(solver, a, cand, sol))
    tangent = np.gradient(pred.path, axis=0)
    normal = np.column_stack([-tangent[:, 1], tangent[:, 0]])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    fd = np.einsum("ka,ka->k", (paths[0] - paths[1]) / (2 * h), normal)
    k = noise.samples_for(cand.duration)
    numeric = k / len(fd) * float(fd @ fd) / noise.sd_m**2
    assert numeric > 0
    assert analytic == pytest.approx(numeric, rel=0.05)
    # negative control: the same finite differences without the projection (the tangential
    # timing included) are a different, larger quantity: the check can tell them apart
    full = (paths[0] - paths[1]) / (2 * h)
    assert k / len(fd) * float(np.sum(full**2)) / noise.sd_m**2 > 1.2 * analytic


def test_ranking_agrees_with_measured_rival_paths() -> None:
    cands = [
        _cand("below", -90.0, 105.0),
        _cand("low", -120.0, 135.0),
        _cand("ahead", 0.0, 75.0),
        _cand("level", -30.0, 105.0),
    ]
    noise = Noise()
    rep = design(
        {"hybrid": HYBRID, "aj_energy": AJ_ENERGY}, SUBJECT, cands, budget=6, n_conditions=2,
        min_trials=2, noise=noise, compare=[], reference=cands,
    )  # fmt: skip
    ranked = [r["name"] for r in rep["ranking"] if r["converged"]]
    assert len(ranked) == 4
    rec = rep["recommended"]
    assert sum(c["trials"] for c in rec["conditions"]) == 6
    assert all(c["trials"] >= 2 for c in rec["conditions"])
    assert ranked[0] in [c["name"] for c in rec["conditions"]]
    by_name = {c.name: c for c in cands}

    def measured_gap(name: str) -> float:
        """Per-trial separation in noise sds of the rivals' measured predictions."""
        from reachlab.ocp import get_solver

        cand = by_name[name]
        start = np.column_stack(fingertip(SUBJECT, *cand.theta0))
        cond = Condition(name, np.array(cand.theta0), cand.duration, [np.repeat(start, 3, 0)],
                         measurement=Measurement())  # fmt: skip
        paths = []
        for mix in (HYBRID, AJ_ENERGY):
            alpha = np.array([mix.get(c, 0.0) for c in COST_NAMES])
            sol, path, _ = measured_prediction(get_solver("bar"), alpha, SUBJECT, cond)
            assert sol.converged
            paths.append(path)
        return rival_gap(paths[0], paths[1], noise, cand.duration)["sds_apart_per_trial"]

    best, worst = measured_gap(ranked[0]), measured_gap(ranked[-1])
    assert worst < 1.0  # closer than the noise floor of one trial
    assert best > 3.0
    assert best > 5 * worst


def test_bad_input_is_refused() -> None:
    cands = [_cand("a", -90.0, 90.0)]
    with pytest.raises(ParameterError, match="budget"):
        design({"h": HYBRID, "j": AJ_ENERGY}, SUBJECT, cands, budget=3, n_conditions=2,
               min_trials=2, compare=[], reference=cands)  # fmt: skip
    with pytest.raises(ParameterError, match="outside the searched"):
        design({"h": HYBRID}, SUBJECT, cands, costs=["energy", "torque"], compare=[],
               reference=cands)  # fmt: skip
    with pytest.raises(ParameterError, match="noise"):
        Noise(sd_m=-1.0)


def test_noise_and_floor_recovered_from_known_residuals() -> None:
    """Paths = a prediction + a fixed per-condition offset b along the normal (model error) +
    per-trial offsets of sd σ (start jitter, the smooth mode that dominates real residuals):
    ``Noise.from_fit`` must return σ, one effective sample, and b."""
    rng = np.random.default_rng(3)
    s = np.linspace(0, 1, 200)
    sigma, floor, n = 0.004, 0.003, 40
    conds, predicted = [], {}
    for k in range(4):
        base = np.column_stack([0.3 + 0.3 * s, -0.2 + 0.1 * k + 0.1 * np.sin(np.pi * s)])
        normal = np.column_stack([-np.gradient(base[:, 1]), np.gradient(base[:, 0])])
        normal /= np.linalg.norm(normal, axis=1, keepdims=True)
        bias = floor * rng.choice([-1.0, 1.0])
        paths = [base + (bias + sigma * rng.normal()) * normal for _ in range(n)]
        conds.append(Condition(f"c{k}", np.zeros(2), 0.7, paths))
        predicted[f"c{k}"] = base
    noise = Noise.from_fit(conds, predicted)
    assert noise.sd_m == pytest.approx(sigma, rel=0.15)
    assert noise.samples == pytest.approx(1.0, abs=0.2)
    assert noise.floor_m == pytest.approx(floor, rel=0.25)
    # what the floor means: trials at one condition saturate at σ²/b² noise-only trials
    assert noise.trials_worth(10**6) == pytest.approx((noise.sd_m / noise.floor_m) ** 2, rel=1e-3)
    assert Noise.from_fit(conds, {c.name: c.mean_path for c in conds}).floor_m == 0.0


def test_cli_refuses_bad_rivals(capsys) -> None:
    from reachlab.cli import main

    assert main(["design", "--rival", "nonsense"]) == 2
    assert "--rival 'nonsense': not a model" in capsys.readouterr().err
    assert main(["design", "--rival", "hybrid", "--rival", "x:angle_jerk=abc"]) == 2
    assert "angle_jerk value 'abc' is not a number" in capsys.readouterr().err
