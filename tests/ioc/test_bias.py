"""The bias check (``reachlab.ioc.uncertainty.bias``): recordings simulated at the fit are made
as the recordings were, and the bias and its correction follow their stated rule."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import t as student

from reachlab.arm import Subject
from reachlab.costs import COST_NAMES, weights_vector
from reachlab.ioc import run_ioc
from reachlab.ioc.uncertainty.bias import corrected_intervals, simulated_conditions, summarise_bias
from tests.ioc.test_calibration import NODES, _recorded_conditions


@pytest.fixture(scope="module")
def subject() -> Subject:
    return Subject.from_anthropometry(70.0, 1.76)


def test_simulated_recordings_start_and_last_as_the_recordings_do(subject) -> None:
    # recordings of an angle acceleration + energy mix with 2 mm of marker noise; the fit's
    # plans were matched so that their *measured* start and duration are the recordings' means,
    # so four fresh noisy recordings of them must measure alike, within the two samples' error
    weights = weights_vector(weights={"angle_acceleration": 0.1, "energy": 1.0})
    conds = _recorded_conditions(subject, weights, ("P2", "P4"), 4, seed=3, noise_mm=2.0)
    fit = run_ioc(subject, conds, costs=["angle_acceleration", "energy"], nodes=NODES)
    assert fit.status == "converged"
    sims = simulated_conditions(subject, conds, fit, 0, nodes=NODES)
    for cond, sim in zip(conds, sims, strict=True):
        assert sim.name == cond.name and len(sim.paths) == len(cond.paths)
        # each trial is planned over its own share, so only the onsets' noise differs: ~20 ms a
        # trial at 2 mm, 10 ms for a mean of four (measured here: within 2.2 ms)
        assert abs(sim.duration - cond.duration) < 0.010, (cond.name, sim.durations)
        # the trials' spread of duration is kept (each is planned over its own share)
        assert sim.durations.std() > 0.3 * cond.durations.std()
        start = np.degrees(np.abs(sim.theta0 - cond.theta0))
        assert start.max() < 0.5, (cond.name, start)  # measured: within 0.1°
        # the same movement as the fit's measured prediction (which averages 16 noise draws)
        predicted = np.asarray(fit.fitted[cond.name]["measured"]["hand"])
        gap = np.linalg.norm(sim.mean_path - predicted, axis=1).mean()
        assert gap < 0.002, (cond.name, gap)  # measured: 0.3-0.9 mm (the data's: 7-12 mm)
    # a simulation is a function of its index: the same noise again, other noise for another
    again = simulated_conditions(subject, conds, fit, 0, nodes=NODES)
    other = simulated_conditions(subject, conds, fit, 1, nodes=NODES)
    assert np.array_equal(again[0].paths[0], sims[0].paths[0])
    assert not np.allclose(other[0].paths[0], sims[0].paths[0])


def _shares(**named: float) -> list[float]:
    return [named.get(n, 0.0) for n in COST_NAMES]


def test_the_bias_and_the_corrected_interval_follow_their_rule() -> None:
    fitted = np.array(_shares(angle_jerk=0.40, torque=0.02, energy=0.58))
    ends = [
        _shares(angle_jerk=0.30, torque=0.09, energy=0.61),
        _shares(angle_jerk=0.34, torque=0.06, energy=0.60),
        _shares(angle_jerk=0.32, torque=0.09, energy=0.59),
    ]
    fits = [
        {"index": k, "status": "converged", "phi": 0.004, "mean_contributions": c}
        for k, c in enumerate(ends)
    ]
    fits.append({"index": 3, "status": "failed", "phi": None, "mean_contributions": None})
    bias = summarise_bias(fits, fitted, level=0.9, requested=4)
    assert bias["used"] == 3 and bias["status"] == "complete"
    aj = COST_NAMES.index("angle_jerk")
    assert bias["estimate"]["angle_jerk"] == pytest.approx(-0.08)
    assert bias["estimate"]["torque"] == pytest.approx(0.06)
    # torque's 0.02 − 0.06 is clipped at 0, and the shares renormalised to sum to 1
    raw = {"angle_jerk": 0.48, "torque": 0.0, "energy": 0.56}
    total = sum(raw.values())
    for name, value in raw.items():
        assert bias["corrected"][name] == pytest.approx(value / total)
    assert sum(bias["corrected"].values()) == pytest.approx(1.0)

    boot = {
        "contributions": {
            n: {"low": max(0.0, fitted[i] - 0.02), "median": fitted[i], "high": fitted[i] + 0.03}
            for i, n in enumerate(COST_NAMES)
        }
    }
    iv = corrected_intervals(boot, bias)
    tq90 = student.ppf(0.95, 2)
    sd_aj = np.std([e[aj] for e in ends], ddof=1)
    # the simulated fits' spread (t·sd = 0.058) is wider than the bootstrap's sides here
    half = math.hypot(tq90 * sd_aj, tq90 * sd_aj / math.sqrt(3))
    assert iv["angle_jerk"]["low"] == pytest.approx(bias["corrected"]["angle_jerk"] - half)
    assert iv["angle_jerk"]["high"] == pytest.approx(bias["corrected"]["angle_jerk"] + half)
    assert iv["torque"]["low"] == 0.0  # clipped at the simplex
    assert iv["energy"]["low"] < bias["corrected"]["energy"] < iv["energy"]["high"]

