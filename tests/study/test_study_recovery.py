"""Recovery of a known generating mix: the study compares the fitted mix with the generating one
on the IOC's own scale, Φ of each mix's movements against the same recordings."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from reachlab.aggregate import aggregate
from reachlab.arm import Subject
from reachlab.costs import weights_vector
from reachlab.ioc import Condition
from reachlab.ioc.inner import InnerConfig, InnerEvaluator
from reachlab.ioc.measured import Measurement
from reachlab.ioc.metrics import Phi1
from reachlab.study import run_study_dir
from reachlab.synth import write_study


@pytest.fixture(scope="module")
def study(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, dict]:
    out = tmp_path_factory.mktemp("recovery")
    manifest = write_study(out, n_subjects=1, trials=3, postures=("P1", "P2", "P4"), seed=5)
    return manifest, run_study_dir(out, models=["hybrid"])


@pytest.mark.slow
def test_phi_of_the_generating_mix_is_the_iocs_own_evaluation(study: tuple) -> None:
    manifest, result = study
    (name,) = result["subjects"]
    per_subject = result["per_subject"][name]
    generating = per_subject["generating"]
    # The IOC's own evaluator at the true weights, on conditions rebuilt from the comparison's
    # measured paths: the same solver and metric, so this checks that the study compares the
    # two mixes on the IOC's scale (conditions, paths, averaging), not the solver itself.
    measured = per_subject["compare"]["measured"]
    record = manifest["subjects"][0]
    subject = Subject.from_anthropometry(record["mass"], record["height"])
    conditions = [
        Condition(c, np.radians(m["theta0_deg"]), m["duration"], list(np.asarray(m["paths"])),
                  measurement=Measurement(**m["measurement"]))
        for c, m in measured.items()
    ]
    evaluator = InnerEvaluator(
        subject, conditions, [Phi1(c.paths) for c in conditions], InnerConfig()
    )
    records = evaluator.solve_all(weights_vector(weights=generating["weights"]))
    assert all(r.converged for r in records)
    assert generating["phi"] == pytest.approx(np.mean([r.phi for r in records]), rel=1e-4)


@pytest.mark.slow
def test_recovery_reports_both_phis_and_the_fit_is_as_good_as_the_truth(study: tuple) -> None:
    _, result = study
    (entry,) = result["recovery"]["per_subject"].values()
    assert entry["phi_true"] > 0 and entry["phi_fitted"] > 0
    # the search covers the generating mix: it must do at least about as well as the truth
    assert entry["phi_fitted"] <= 1.05 * entry["phi_true"]


@pytest.mark.slow
def test_recovery_gaps_and_counts_on_mixes_with_known_answers(study: tuple) -> None:
    """The real subject's result twice, its true mix replaced by the fitted one (gap 0, a truth
    that fits worse) and by the fitted one with 10 % of energy's share moved to hand jerk in every
    condition (gap 10 pp, a truth that fits better)."""
    _, result = study
    (name,) = result["subjects"]
    base = result["per_subject"][name]
    fitted = base["ioc"]["contributions"]

    def with_truth(shift: float, phi_ratio: float) -> dict:
        out = copy.deepcopy(base)
        out["generating"]["contributions"] = {
            c: {**v, "energy": v["energy"] - shift, "hand_jerk": v["hand_jerk"] + shift}
            for c, v in fitted.items()
        }
        out["generating"]["phi"] = phi_ratio * base["ioc"]["phi"]
        return out

    rec = aggregate({"same": with_truth(0.0, 2.0), "shifted": with_truth(0.1, 0.5)})["recovery"]
    same, shifted = rec["per_subject"]["same"], rec["per_subject"]["shifted"]
    assert same["max_abs_difference_pp"] == pytest.approx(0.0, abs=1e-9)
    assert same["recovered_within_5pp"] and same["fits_as_well_as_truth"]
    assert shifted["max_abs_difference_pp"] == pytest.approx(10.0)
    assert not shifted["recovered_within_5pp"] and not shifted["fits_as_well_as_truth"]
    assert (rec["typical_recovered"], rec["typical_total"]) == (1, 2)
    assert (rec["missed"], rec["missed_fitting_as_well_as_truth"]) == (1, 0)


@pytest.mark.slow
def test_a_truth_from_solves_that_did_not_converge_is_flagged_and_not_counted(
    study: tuple,
) -> None:
    """The generating mix solved with every IPOPT run capped at 1 µs: its "true" contributions
    are flagged, and the subject leaves the recovery counts instead of being scored on them."""
    from reachlab.compare import MeasuredCondition
    from reachlab.study import _true_contributions

    manifest, result = study
    (name,) = result["subjects"]
    base = result["per_subject"][name]
    record = manifest["subjects"][0]
    subject = Subject.from_anthropometry(record["mass"], record["height"])
    measured = [
        MeasuredCondition(c, np.radians(m["theta0_deg"]), m["duration"], np.asarray(m["paths"]))
        for c, m in base["compare"]["measured"].items()
    ]
    weights = base["generating"]["weights"]
    truth = _true_contributions(subject, measured, weights, "bar", "phi1", max_wall_time=1e-6)
    assert truth["converged"] is False and truth["not_converged"] == [m.name for m in measured]
    assert truth["phi"] is None
    assert base["generating"]["converged"] is True  # the real run's solves converged
    flagged = {**copy.deepcopy(base), "generating": {**base["generating"], **truth}}
    rec = aggregate({"real": base, "flagged": flagged})["recovery"]
    assert rec["per_subject"]["flagged"]["truth_converged"] is False
    assert rec["per_subject"]["real"]["truth_converged"] is True
    assert rec["truth_not_converged"] == 1
    assert rec["typical_total"] == (0 if rec["per_subject"]["real"]["atypical"] else 1)
