"""The study-level results from per-subject ones (``reachlab.study.run_subject``): Table 2's
movement features with the one-way ANOVA of posture, Table 3's IOC errors, the contributions of
Fig. 6B, Δpaths of Fig. 8, Fig. 9's RP/MV/sIPC/r² over subjects, what the uncertainty assessment
found per subject, and — when the generating mix is known — whether it was recovered."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from reachlab.compare import PARAMETERS
from reachlab.costs import COST_NAMES
from reachlab.errors import ParameterError

TABLE2_FEATURES = ("md", "pv", "mean_velocity", "tpv", "vpeak_vmean", "cd", "rp", "mv_deg", "sipc")


def _anova(by_condition: Mapping[str, Sequence[float]], parameter: str) -> dict | None:
    """One-way ANOVA of posture with Scheffé post-hoc; None where there is too little data."""
    from reachlab.stats import posture_anova

    try:
        return posture_anova(by_condition, parameter=parameter).to_dict()
    except ParameterError:
        return None


def _mean_sd(values: Sequence[float]) -> dict[str, float | None]:
    arr = np.array([v for v in values if v is not None and np.isfinite(v)], dtype=float)
    if arr.size == 0:
        return {"mean": None, "sd": None, "n": 0}
    return {
        "mean": float(arr.mean()),
        "sd": float(arr.std(ddof=1)) if arr.size > 1 else 0.0,
        "n": int(arr.size),
    }


def aggregate(subject_results: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """Study-level results from ``{subject name: run_subject(...) output}``.

    Subjects whose results carry their generating mix (synthetic ones) are checked for its
    recovery: the largest gap between fitted and true contributions, averaged over conditions.

    Nothing that did not converge is averaged in silently: a subject whose IOC failed has no
    contributions (``ioc_not_converged`` names every subject whose IOC is not "converged"), a
    truth from a non-converged solve is flagged (``truth_converged``) and left out of the
    recovery counts, and the Δpaths and Fig. 9 entries count the predictions left out
    (``n_not_converged``, summed over subjects).
    """
    subjects = list(subject_results)
    conditions = sorted({c for r in subject_results.values() for c in r["features"]})

    table2: dict[str, Any] = {}
    for key in TABLE2_FEATURES:
        by_condition = {
            c: [
                subject_results[s]["features"][c][key]
                for s in subjects
                if c in subject_results[s]["features"]
            ]
            for c in conditions
        }
        table2[key] = {
            "by_condition": {c: _mean_sd(v) for c, v in by_condition.items()},
            "anova": _anova(by_condition, key),
        }

    table3 = {}
    contributions: dict[str, dict[str, float]] = {}
    recovery: dict[str, Any] = {}
    ioc_not_converged: dict[str, Any] = {}
    for s in subjects:
        ioc = subject_results[s]["ioc"]
        table3[s] = ioc.get("table3_error")
        if ioc.get("status", "converged") != "converged":
            ioc_not_converged[s] = {"status": ioc["status"], "detail": ioc.get("status_detail")}
        per_cond = ioc.get("contributions", {})
        if not per_cond:  # a failed IOC has no weights: nothing to tabulate or compare
            continue
        mean_contrib = {
            name: float(np.mean([per_cond[c].get(name, 0.0) for c in per_cond]))
            if per_cond
            else 0.0
            for name in COST_NAMES
        }
        contributions[s] = mean_contrib
        truth_by_condition = subject_results[s].get("generating", {}).get("contributions")
        if truth_by_condition:
            truth = {
                name: float(np.mean([t[name] for t in truth_by_condition.values()]))
                for name in COST_NAMES
            }
            gap = max(abs(mean_contrib[n] - truth[n]) for n in COST_NAMES)
            phi_true = subject_results[s]["generating"].get("phi")
            phi_fit = ioc.get("phi")
            recovery[s] = {
                "true_contributions": truth,
                # False: some condition's solve of the generating mix did not converge, so the
                # "truth" is not that mix's optimum (left out of the counts below)
                "truth_converged": bool(subject_results[s]["generating"].get("converged", True)),
                "truth_not_converged": subject_results[s]["generating"].get("not_converged", []),
                "ioc_status": ioc.get("status", "converged"),
                "max_abs_difference_pp": 100 * gap,
                "recovered_within_5pp": bool(gap <= 0.05),
                "atypical": bool(subject_results[s]["generating"].get("atypical", False)),
                "phi_true": phi_true,
                "phi_fitted": phi_fit,
                # the search found a mix that explains the recordings at least as well
                "fits_as_well_as_truth": None
                if phi_true is None or phi_fit is None
                else bool(phi_fit <= phi_true * (1 + 1e-6)),
            }
            recovery[s].update(_uncertainty_check(ioc, truth, phi_true, gap <= 0.05))

    models = sorted({m for r in subject_results.values() for m in r["compare"]["models"]})

    def excluded(m: str) -> int:  # predictions of model m left out (not converged)
        return sum(len(subject_results[s]["compare"].get("not_converged", {}).get(m, []))
                   for s in subjects)  # fmt: skip

    delta_paths = {
        m: {
            **_mean_sd(
                [subject_results[s]["compare"]["delta_paths_mean_cm2"].get(m) for s in subjects]
            ),
            "n_not_converged": excluded(m),
        }
        for m in models
    }
    fig9: dict[str, Any] = {}
    for param in PARAMETERS:
        fig9[param] = {}
        for m in models:
            ds = [
                subject_results[s]["compare"]["parameters"][param][m]["d"]
                for s in subjects
                if m in subject_results[s]["compare"]["parameters"][param]
            ]
            rs = [
                subject_results[s]["compare"]["parameters"][param][m]["r"]
                for s in subjects
                if m in subject_results[s]["compare"]["parameters"][param]
            ]
            fig9[param][m] = {"d": _mean_sd(ds), "r": _mean_sd(rs), "n_not_converged": excluded(m)}

    out: dict[str, Any] = {
        "subjects": subjects,
        "conditions": conditions,
        "table2": table2,
        "table3_error_cm": {s: None if v is None else 100 * v for s, v in table3.items()},
        "contributions": contributions,
        "delta_paths_cm2": delta_paths,
        "fig9": fig9,
        "ioc_not_converged": ioc_not_converged,
    }
    out.update(_assessments(subject_results))
    if recovery:
        trusted = [r for r in recovery.values() if r["truth_converged"]]
        typical = [r for r in trusted if not r["atypical"]]
        out["recovery"] = {
            "per_subject": recovery,
            "typical_recovered": sum(r["recovered_within_5pp"] for r in typical),
            "typical_total": len(typical),
            "median_max_abs_difference_pp": float(
                np.median([r["max_abs_difference_pp"] for r in trusted])
            )
            if trusted
            else None,
            # of the subjects missed by more than 5 pp, those whose fitted mix explains the
            # recordings at least as well as the generating one (a limit of the data)
            "missed": sum(not r["recovered_within_5pp"] for r in trusted),
            "missed_fitting_as_well_as_truth": sum(
                not r["recovered_within_5pp"] and bool(r["fits_as_well_as_truth"]) for r in trusted
            ),
            # subjects whose generating mix did not converge in some condition: not counted
            "truth_not_converged": sum(not r["truth_converged"] for r in recovery.values()),
        }
        out["recovery"].update(_outcome_counts(recovery))
    return out


def _assessments(subject_results: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """Per subject, what ``reachlab.ioc.uncertainty`` assessed: the bootstrap intervals of the
    mean contributions, the identifiability ranges and the cross-validation (only the keys some
    subject has)."""
    out: dict[str, dict[str, Any]] = {
        "contribution_intervals": {}, "identifiability": {}, "cross_validation": {},
    }  # fmt: skip
    for s, r in subject_results.items():
        ioc = r.get("ioc") or {}
        if "contributions" in (ioc.get("uncertainty") or {}):
            out["contribution_intervals"][s] = ioc["uncertainty"]["contributions"]
        ident = ioc.get("identifiability") or {}
        ranges = {n: ident[n] for n in COST_NAMES if isinstance(ident.get(n), dict)}
        if ranges:
            out["identifiability"][s] = {
                n: {"min": v["min"], "max": v["max"]} for n, v in ranges.items()
            }
        if ioc.get("cross_validation"):
            out["cross_validation"][s] = ioc["cross_validation"]
    return {k: v for k, v in out.items() if v}


OUTCOMES = ("recovered", "missed_not_identifiable", "missed")
RANGE_TOLERANCE = 0.01  # profile ranges are spanned by verified mixes: inner bounds, ±1 pp


def _uncertainty_check(
    ioc: Mapping[str, Any], truth: Mapping[str, float], phi_true: float | None, recovered: bool
) -> dict[str, Any]:
    """Against the known truth: whether each reported interval (``reachlab.ioc.uncertainty.assess.
    reported_intervals``) covers the true contribution,
    and the outcome "recovered" / "missed_not_identifiable" (the true mix lies inside every
    identifiability range: the recordings cannot tell it from the fit) / "missed"."""
    out: dict[str, Any] = {}
    unc = ioc.get("uncertainty") or {}
    if "contributions" in unc:
        out["interval_covers"] = {
            n: bool(iv["low"] <= truth[n] <= iv["high"]) for n, iv in unc["contributions"].items()
        }
        out["interval_width_pp"] = {
            n: 100 * (iv["high"] - iv["low"]) for n, iv in unc["contributions"].items()
        }
    ident = ioc.get("identifiability") or {}
    ranges = {n: ident[n] for n in COST_NAMES if isinstance(ident.get(n), dict)}
    out["identifiability_assessed"] = len(ranges) == len(COST_NAMES)
    if out["identifiability_assessed"]:
        out["true_inside_ranges"] = all(
            ranges[n]["min"] - RANGE_TOLERANCE <= truth[n] <= ranges[n]["max"] + RANGE_TOLERANCE
            for n in COST_NAMES
        )
        # the truth's own threshold where the floor has a per-mix noise term (none: not judged)
        threshold = ident.get(
            "generating_phi_threshold",
            None if ident.get("noise_per_mix") else ident.get("phi_threshold"),
        )
        out["true_within_phi_floor"] = (
            None if phi_true is None or threshold is None else bool(phi_true <= threshold)
        )
    if recovered:
        out["outcome"] = "recovered"
    elif out.get("true_inside_ranges"):
        out["outcome"] = "missed_not_identifiable"
    else:
        out["outcome"] = "missed"
    return out


def _outcome_counts(recovery: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    outcomes = [r["outcome"] for r in recovery.values()]
    out: dict[str, Any] = {
        "outcomes": {k: outcomes.count(k) for k in OUTCOMES},
        "identifiability_assessed": sum(r["identifiability_assessed"] for r in recovery.values()),
    }
    covered = [r for r in recovery.values() if "interval_covers" in r]
    if covered:
        # coverage per cost, over the subjects whose true share of that cost is ≥ 5 %
        out["coverage"] = {}
        for n in COST_NAMES:
            rel = [r for r in covered if r["true_contributions"][n] >= 0.05]
            if rel:
                out["coverage"][n] = {
                    "covered": sum(r["interval_covers"][n] for r in rel),
                    "subjects": len(rel),
                    "share": sum(r["interval_covers"][n] for r in rel) / len(rel),
                    "median_width_pp": float(np.median([r["interval_width_pp"][n] for r in rel])),
                }
    return out
