"""The default IOC on recordings reachlab did not make, planned by the second generator
(``tests/othergen``: its own arm model and multiple-shooting transcription) with soft-tissue
drift, 2 mm marker noise and gaps; 3 postures × 3 trials of ``bench/othergen_sets.py``'s sets,
their truth.json restricted to them:

- ``tests/data/othergen_hybrid``: the paper's hybrid (0.1 angle acceleration + energy, SI
  weights), OpenSim TRC files;
- ``tests/data/othergen2_angle_jerk``: pure angle jerk from version 2 of the generator (its
  graded mesh), all 5 postures × 5 trials, plain CSV (``# up: z``), 120 Hz.  Its 2 mm white
  noise lengthens every measured duration; predictions measured without it came back 84 %
  angle jerk (13 % angle acceleration), measured with it (``reachlab.ioc.measured``) 100 %.
  (``tests/data/othergen_angle_jerk``, a 3 × 3 extract of version 1, whose plans missed the
  boundary layers of angle jerk by 4 mm, serves the bootstrap's tests only.)
- ``tests/data/othergen2_energy``: pure energy from version 2, 5 postures × 5 trials, TRC,
  200 Hz: ``bench/othergen_sets.py``'s set.  Energy alone barely prices timing, and the best
  mix found was 72 % energy / 26 % geodesic, 0.3 mm of Φ1 below energy alone."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from reachlab.analysis import load_trial
from reachlab.arm import Subject
from reachlab.costs import COST_NAMES, weights_vector
from reachlab.ioc import conditions_from_trials, group_by_posture, run_ioc
from reachlab.ioc.inner import InnerConfig, InnerEvaluator
from reachlab.ioc.metrics import Phi1

pytestmark = pytest.mark.slow
SET = Path(__file__).resolve().parents[1] / "data" / "othergen_hybrid"


def test_the_default_ioc_converges_and_recovers_another_solvers_hybrid() -> None:
    truth = json.loads((SET / "truth.json").read_text())
    files = sorted(SET.glob("*.trc"))
    mass, height = truth["subject"]["mass_kg"], truth["subject"]["height_m"]
    prelim = Subject.from_anthropometry(mass, height)
    trials = [load_trial(f, subject=prelim) for f in files]
    assert {t.vertical["axis"] for t in trials} == {"+y"}  # TRC: OpenSim's Y up
    upper = float(np.median([t.segment_lengths["upper_arm"] for t in trials]))
    fore = float(np.median([t.segment_lengths["forearm_hand"] for t in trials]))
    subject = Subject.from_anthropometry(
        mass, height, upper_arm_length=upper, forearm_hand_length=fore
    )
    labels = group_by_posture([t.theta0 for t in trials])
    assert sorted(set(labels)) == ["P1", "P2", "P4"]
    conds = conditions_from_trials(trials, labels)
    fit = run_ioc(subject, conds, processes=2)  # the defaults: fast, all eight costs
    assert fit.method == "fast" and fit.status == "converged", fit.status_detail
    shares = dict(zip(COST_NAMES, fit.mean_contributions(), strict=True))
    true = truth["mean_contributions"]
    # the dominant cost right, every contribution within 10 points of the generator's truth
    assert max(shares, key=shares.__getitem__) == max(true, key=true.__getitem__) == "energy"
    for cost in COST_NAMES:
        assert abs(shares[cost] - true.get(cost, 0.0)) < 0.10, (cost, shares, true)
    # a mix inside the simplex is kept: its best pure cost fits far worse
    assert fit.extra["parsimony"]["reported"] == "mix"
    assert fit.extra["parsimony"]["pure_phi"] > 2 * fit.phi


def test_the_default_ioc_finds_pure_angle_jerk_in_noisy_recordings() -> None:
    folder = SET.with_name("othergen2_angle_jerk")
    truth = json.loads((folder / "truth.json").read_text())
    subject = Subject.from_anthropometry(truth["subject"]["mass_kg"], truth["subject"]["height_m"])
    trials = [load_trial(folder / t["file"], subject=subject) for t in truth["trials"]]
    assert {t.vertical["axis"] for t in trials} == {"+z"}  # the files' "# up: z"
    # the white noise the analysis finds is the generator's (2 mm on every coordinate)
    finger = [t.marker_noise_m["finger"] for t in trials]
    assert np.median(finger) == pytest.approx(truth["noise_mm"] * 1e-3, rel=0.1)
    conds = conditions_from_trials(trials, [t["posture"] for t in truth["trials"]])
    fit = run_ioc(subject, conds, processes=2)
    assert fit.status == "converged", fit.status_detail
    shares = dict(zip(COST_NAMES, fit.mean_contributions(), strict=True))
    assert shares["angle_jerk"] >= 0.97, shares
    # the reported mix fits the recordings at least as well as the generating one does, to
    # what the measured match's tolerances move Φ (0.005°, 0.2 ms)
    truth_phi = InnerEvaluator(
        subject, conds, [Phi1(c.paths) for c in conds], InnerConfig()
    ).solve_all(weights_vector(weights={"angle_jerk": 1.0}))
    assert fit.phi <= float(np.mean([r.phi for r in truth_phi])) * 1.01


def test_pure_energy_from_another_solver_is_reported_as_pure_energy() -> None:
    folder = SET.with_name("othergen2_energy")
    truth = json.loads((folder / "truth.json").read_text())
    mass, height = truth["subject"]["mass_kg"], truth["subject"]["height_m"]
    prelim = Subject.from_anthropometry(mass, height)
    trials = [load_trial(folder / t["file"], subject=prelim) for t in truth["trials"]]
    assert {t.vertical["axis"] for t in trials} == {"+y"}
    upper = float(np.median([t.segment_lengths["upper_arm"] for t in trials]))
    fore = float(np.median([t.segment_lengths["forearm_hand"] for t in trials]))
    subject = Subject.from_anthropometry(
        mass, height, upper_arm_length=upper, forearm_hand_length=fore
    )
    conds = conditions_from_trials(trials, group_by_posture([t.theta0 for t in trials]))
    fit = run_ioc(subject, conds, processes=2)
    assert fit.status == "converged", fit.status_detail
    shares = dict(zip(COST_NAMES, fit.mean_contributions(), strict=True))
    assert shares["energy"] >= 0.95, (shares, fit.notes)  # the target; the truth is 1
    report = fit.extra["parsimony"]
    # what the rule set aside is kept and said: a mix that fits better, but not on the trials
    mix = report["best_mix"]
    assert report["pure_cost"] == "energy" and report["reported"] == "pure"
    assert mix["phi"] <= fit.phi == report["pure_phi"] and fit.phi_lowest == mix["phi"]
    assert report["test"]["not_worse"] >= 0.1
    assert any("energy alone is reported" in n for n in fit.notes)
