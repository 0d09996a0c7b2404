"""The default IOC on recordings reachlab did not make: the paper's hybrid (0.1 angle
acceleration + energy, SI weights) planned by the second generator (``tests/othergen``: its own
arm model and multiple-shooting transcription), written as OpenSim TRC files with soft-tissue
drift, 2 mm marker noise and gaps (``tests/data/othergen_hybrid``: 3 postures × 3 trials of
``bench/othergen_sets.py``'s hybrid set, its truth.json restricted to them)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from reachlab.analysis import load_trial
from reachlab.arm import Subject
from reachlab.costs import COST_NAMES
from reachlab.ioc import conditions_from_trials, group_by_posture, run_ioc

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
