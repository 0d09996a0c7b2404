"""A bootstrap resample predicts the movement its own trials make (their mean start posture and
duration, not the full data's), and its refit is checked at the simplex corner it nears
(recordings of the second generator, ``tests/data``: a 3 × 3 extract of its version 1 and the
full pure angle-jerk set of version 2)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from reachlab.analysis import load_trial
from reachlab.arm import Subject
from reachlab.costs import COST_NAMES, weights_vector
from reachlab.ioc import conditions_from_trials, run_ioc
from reachlab.ioc.conditions import resample_conditions
from reachlab.ioc.inner import InnerConfig, InnerEvaluator
from reachlab.ioc.metrics import Phi1
from reachlab.ioc.uncertainty.bootstrap import bootstrap_resample, bootstrap_setup
from reachlab.ioc.uncertainty.common import optimum_solves, rescored

pytestmark = pytest.mark.slow
SET = Path(__file__).resolve().parents[1] / "data" / "othergen_angle_jerk"


def test_a_resample_is_scored_on_the_movement_its_trials_make() -> None:
    truth = json.loads((SET / "truth.json").read_text())
    subject = Subject.from_anthropometry(truth["subject"]["mass_kg"], truth["subject"]["height_m"])
    trials = [load_trial(SET / t["file"], subject=subject) for t in truth["trials"]]
    conds = conditions_from_trials(trials, [t["posture"] for t in truth["trials"]])
    resampled = resample_conditions(conds, 0, 0)
    for r in resampled:  # the resample's trials themselves, found by their paths
        picked = [next(t for t in trials if np.array_equal(t.hand, p)) for p in r.paths]
        assert r.duration == pytest.approx(np.mean([t.features.md for t in picked]), abs=1e-12)
        np.testing.assert_allclose(r.theta0, np.mean([t.theta0 for t in picked], axis=0))
    moved = max(abs(c.duration - r.duration) for c, r in zip(conds, resampled, strict=True))
    assert moved > 0.01  # s: this resample's trials last otherwise than the full data's

    fit = run_ioc(subject, conds, costs=["angle_jerk", "angle_acceleration"])
    setup = bootstrap_setup(subject, conds, fit)
    res = bootstrap_resample(setup, 0, seed=0)
    metrics = [Phi1(c.paths) for c in resampled]
    # α*'s prediction for the resample, solved from scratch on its own start and duration
    direct = InnerEvaluator(subject, resampled, metrics, setup.config()).solve_all(setup.alpha)
    fresh = float(np.mean([r.phi for r in direct]))
    assert res["phi_at_full_optimum"] == pytest.approx(fresh, rel=5e-3)
    # the full data's movements scored against the resample's paths are another number (what
    # the bootstrap compared before): 10 % above here
    _, full, _ = optimum_solves("full-data", setup)
    stale = float(np.mean([r.phi for r in rescored(full, metrics)]))
    assert stale > fresh * 1.05


def test_a_resample_that_stops_short_of_a_pure_cost_is_checked_at_its_vertex() -> None:
    """Fitted without the vertex check, the v2 pure angle-jerk set stops at 84/16 with angle
    acceleration; refits from there stop short too (resamples 0 and 1: 87 %, 83 %), and no
    percentile interval of such refits could reach the truth's 100 %.  Resample 2's refit
    also stops short, but angle jerk alone fits it better: the probe must find that."""
    folder = SET.with_name("othergen2_angle_jerk")
    truth = json.loads((folder / "truth.json").read_text())
    subject = Subject.from_anthropometry(truth["subject"]["mass_kg"], truth["subject"]["height_m"])
    trials = [load_trial(folder / t["file"], subject=subject) for t in truth["trials"]]
    conds = conditions_from_trials(trials, [t["posture"] for t in truth["trials"]])
    fit = run_ioc(subject, conds, vertex_check=False)
    assert 0.5 < fit.mean_contributions()[COST_NAMES.index("angle_jerk")] < 0.9
    res = bootstrap_resample(bootstrap_setup(subject, conds, fit), 2, seed=0)
    assert res["mean_contributions"][COST_NAMES.index("angle_jerk")] == pytest.approx(1.0)
    assert "angle_jerk alone fitted better" in res["notes"][-1]
    # and it is pure angle jerk's fit of that resample, as solved from scratch on it: the probe
    # solves its vertex again cold, as the fit's vertex check does, and keeps the better of
    # that and its warm solve (0.1 % better here; the warm solve was 1.3 % off on another
    # machine), so it is never worse than the vertex solved afresh
    resampled = resample_conditions(conds, 0, 2)
    metrics = [Phi1(c.paths) for c in resampled]
    pure = weights_vector(weights={"angle_jerk": 1.0})
    direct = InnerEvaluator(subject, resampled, metrics, InnerConfig()).solve_all(pure)
    fresh = float(np.mean([r.phi for r in direct]))
    assert res["phi"] <= fresh * (1 + 1e-9)
    assert res["phi"] == pytest.approx(fresh, rel=2e-2)
