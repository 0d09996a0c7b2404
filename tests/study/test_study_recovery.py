"""Recovery of a known generating mix: the study compares the fitted mix with the generating one
on the IOC's own scale, Φ of each mix's movements against the same recordings."""

from __future__ import annotations

import numpy as np
import pytest

from reachlab.arm import Subject
from reachlab.costs import weights_vector
from reachlab.ioc import Condition
from reachlab.ioc.inner import InnerConfig, InnerEvaluator
from reachlab.ioc.metrics import Phi1
from reachlab.study import run_study_dir
from reachlab.synth import write_study


@pytest.fixture(scope="module")
def study(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, dict]:
    out = tmp_path_factory.mktemp("recovery")
    manifest = write_study(out, n_subjects=1, trials=3, postures=("P1", "P2", "P4"), seed=5)
    return manifest, run_study_dir(out, models=["hybrid"])


def test_phi_of_the_generating_mix_is_the_iocs_own_evaluation(study: tuple) -> None:
    manifest, result = study
    (name,) = result["subjects"]
    per_subject = result["per_subject"][name]
    generating = per_subject["generating"]
    # Independent of the study's code path: the IOC's inner evaluator at the true weights, on
    # conditions rebuilt from the comparison's measured paths.
    measured = per_subject["compare"]["measured"]
    record = manifest["subjects"][0]
    subject = Subject.from_anthropometry(record["mass"], record["height"])
    conditions = [
        Condition(c, np.radians(m["theta0_deg"]), m["duration"], list(np.asarray(m["paths"])))
        for c, m in measured.items()
    ]
    evaluator = InnerEvaluator(
        subject, conditions, [Phi1(c.paths) for c in conditions], InnerConfig()
    )
    records = evaluator.solve_all(weights_vector(weights=generating["weights"]))
    assert all(r.converged for r in records)
    assert generating["phi"] == pytest.approx(np.mean([r.phi for r in records]), rel=1e-4)


def test_recovery_reports_both_phis_and_whether_the_fit_explains_the_data_as_well(
    study: tuple,
) -> None:
    _, result = study
    rec = result["recovery"]
    (entry,) = rec["per_subject"].values()
    assert entry["phi_true"] > 0 and entry["phi_fitted"] > 0
    assert entry["fits_as_well_as_truth"] == (entry["phi_fitted"] <= entry["phi_true"] * 1.000001)
    # the search covers the generating mix: it must do at least about as well as the truth
    assert entry["phi_fitted"] <= 1.05 * entry["phi_true"]
    missed = not entry["recovered_within_5pp"]
    assert rec["missed"] == int(missed)
    assert rec["missed_fitting_as_well_as_truth"] == int(missed and entry["fits_as_well_as_truth"])
    # the gap by its definition: per cost, the fitted and the true contributions each averaged
    # over conditions, then the largest absolute difference
    (name,) = result["subjects"]
    fitted = result["per_subject"][name]["ioc"]["contributions"]
    true = result["per_subject"][name]["generating"]["contributions"]
    gap = max(
        abs(np.mean([fitted[c][k] for c in fitted]) - np.mean([true[c][k] for c in true]))
        for k in true[next(iter(true))]
    )
    assert entry["max_abs_difference_pp"] == pytest.approx(100 * gap)
