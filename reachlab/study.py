"""A whole study: per-subject IOC and model comparison, then the study-level results.

``run_subject`` is the unit of work (one subject's trials -> IOC + comparison of all models); the
service fans it out over workers.  ``aggregate`` turns the per-subject results into the paper's
study-level results: Table 2 movement features with the one-way ANOVA of posture, Table 3 IOC
errors, the contributions of Fig. 6B, Δpaths of Fig. 8 and the RP/MV/sIPC/r² of Fig. 9 over
subjects, and — when the generating mix is known (a synthetic study) — whether it was recovered.
"""

from __future__ import annotations

import csv
import dataclasses
import json
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from reachlab.arm import Subject
from reachlab.compare import PARAMETERS, compare_models, measured_condition
from reachlab.costs import COST_NAMES
from reachlab.errors import ParameterError

TABLE2_FEATURES = ("md", "pv", "mean_velocity", "tpv", "vpeak_vmean", "cd", "rp", "mv_deg", "sipc")


def run_subject(
    subject: Subject,
    trials_by_condition: Mapping[str, Sequence[Mapping[str, Any]]],
    *,
    ioc_method: str = "fast",
    metric: str = "phi1",
    target: str = "bar",
    models: Sequence[str] | None = None,
    ioc_options: Mapping[str, Any] | None = None,
    generating: Mapping[str, Any] | None = None,
    uncertainty: Mapping[str, Any] | None = None,
    progress: Callable[[dict], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
    max_wall_time: float | None = None,
) -> dict[str, Any]:
    """IOC and model comparison of one subject from its trial analyses grouped by condition.

    ``uncertainty``: ``{"bootstrap": B, "level": 0.9, "profile": bool, "cross_validate": bool,
    "seed": int}`` adds the ``reachlab.ioc.uncertainty`` reports under those keys.

    ``trials_by_condition`` maps a condition label to ``TrialAnalysis.to_dict()`` objects.
    ``generating`` (a synthetic subject's ``{"weights": {name: α}, "atypical": bool}``) adds the
    true contributions, from the optimal movements of that mix in the same conditions, for
    ``aggregate`` to compare with (flagged per condition when that solve did not converge).
    ``max_wall_time``: the wall-clock cap of each IPOPT run (s).
    """
    from reachlab.ioc import run_ioc

    if not trials_by_condition:
        raise ParameterError("the subject has no trials")
    measured = [measured_condition(name, trials) for name, trials in trials_by_condition.items()]

    def sub_progress(offset: float, share: float) -> Callable[[dict], None] | None:
        if progress is None:
            return None
        return lambda p: progress({**p, "fraction": offset + share * float(p.get("fraction", 0))})

    conditions = ioc_conditions(measured, target)
    fit = run_ioc(
        subject,
        conditions,
        metric=metric,
        method=ioc_method,
        target=target,
        progress=sub_progress(0.0, 0.6),
        should_stop=should_stop,
        max_wall_time=max_wall_time,
        **dict(ioc_options or {}),
    )
    ioc = fit.to_dict()
    if uncertainty:
        from reachlab.ioc.uncertainty.assess import assess

        ioc.update(
            assess(subject, conditions, fit, **dict(uncertainty), ioc_options=ioc_options,
                   should_stop=should_stop)
        )  # fmt: skip
    comparison = compare_models(
        subject,
        measured,
        models=models,
        target=target,
        progress=sub_progress(0.6, 0.4),
        should_stop=should_stop,
        max_wall_time=max_wall_time,
    )
    features = {
        name: {
            key: float(
                np.mean([t["features"][key] for t in trials if t["features"].get(key) is not None])
            )
            for key in TABLE2_FEATURES
        }
        for name, trials in trials_by_condition.items()
    }
    out = {"ioc": ioc, "compare": comparison, "features": features}
    if generating:
        out["generating"] = {
            "atypical": bool(generating.get("atypical", False)),
            **_true_contributions(
                subject, measured, generating["weights"], target, metric, max_wall_time
            ),
        }
        threshold = generating_threshold(ioc, conditions, out["generating"])
        if threshold is not None:
            ioc["identifiability"]["generating_phi_threshold"] = threshold
    return out


def ioc_conditions(measured: Sequence[Any], target: str = "bar") -> list[Any]:
    """The IOC conditions of ``run_subject`` from its measured conditions (``measured_condition``
    of each condition's trials): what a fit of this subject, and its assessment, compare with."""
    # the same conditions, with the end point only for the point target
    return [
        dataclasses.replace(m, end_point=m.end_point if target == "point" else None)
        for m in measured
    ]


def _true_contributions(
    subject: Subject,
    measured: Sequence[Any],
    weights: Mapping[str, float],
    target: str,
    metric: str,
    max_wall_time: float | None = None,
) -> dict[str, Any]:
    """The generating mix predicted in the measured conditions, measured as the recordings are
    (``reachlab.ioc.measured``: its planned durations are then the generating ones, not the
    trimmed measured ones): its contributions, and the IOC's
    metric Φ of its movements against the recordings (if the fitted mix reaches a Φ as low,
    the recordings cannot tell the two mixes apart: a recovery gap is then the data's, not the
    search's).  A condition whose solve did not converge is listed in ``not_converged``: its
    contributions are those of a non-optimal movement, not the truth."""
    from reachlab.costs import weights_vector
    from reachlab.ioc.measured import predict
    from reachlab.ioc.metrics import make_metric
    from reachlab.ocp import get_solver

    alpha = weights_vector(weights=dict(weights))
    solver = get_solver(target=target, max_wall_time=max_wall_time)
    contributions = {}
    phis = {}
    hands = {}
    not_converged = []
    planned = {}
    for m in measured:
        sol, hand, matched = predict(solver, alpha, subject, m, point_target=target == "point")
        contributions[m.name] = dict(zip(COST_NAMES, sol.contributions.tolist(), strict=True))
        if matched is not None:
            planned[m.name] = matched.nuisance.to_dict()
        if sol.converged:
            hands[m.name] = hand
            phis[m.name] = make_metric(metric, list(m.paths)).errors(hands[m.name]).phi
        else:
            not_converged.append(m.name)
    phi = float(np.mean(list(phis.values()))) if len(phis) == len(measured) else None
    return {
        "weights": dict(weights),
        "contributions": contributions,
        "phi": phi,
        "converged": not not_converged,
        "not_converged": not_converged,
        "planned": planned,
        # its time-normalised fingertip paths: the profile's threshold for it is its own
        # (``generating_threshold``)
        "hands": {name: h.tolist() for name, h in hands.items()},
    }


def generating_threshold(
    ioc: Mapping[str, Any], conditions: Sequence[Any], generating: Mapping[str, Any]
) -> float | None:
    """The identifiability profile's threshold for the generating mix itself: Φ* + its own
    noise term (``reachlab.ioc.excess``), or None when the profile did not use
    per-mix noise terms or a condition's solve of the mix did not converge."""
    from reachlab.ioc.excess import ExcessNoise

    ident = ioc.get("identifiability") or {}
    hands = generating.get("hands") or {}
    if not ident.get("noise_per_mix"):
        return None
    noise = ExcessNoise.from_uncertainty(ioc.get("uncertainty") or {}, float(ioc["phi"]))
    if noise is None:
        return None
    if any(c.name not in hands for c in conditions):
        return None
    own = noise.scorer(conditions)([np.asarray(hands[c.name]) for c in conditions])
    return float(ioc["phi"]) + own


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


def ue_adl_manifest(data_dir: str | Path) -> dict[str, Any]:
    """A study manifest for the UE-ADL layout (``subjects.csv`` + ``ADLxxx/ADLxxxFRn.csv``).

    Each participant's forward reaches form one condition, read with the participant's static
    trial: the right-arm ones ("FR"), or the left-arm ones ("FL", read as the left arm, mirrored)
    for a participant without right-arm reaches.  The model arm's segment lengths are measured
    from the markers of the arm that moved; the tape measures of that arm (subjects.csv has both
    sides') are kept in the record as ``tape_mm``.
    """
    root = Path(data_dir).resolve()
    subjects, trials = [], []
    with (root / "subjects.csv").open(newline="") as fh:
        for row in csv.DictReader(fh):
            name = row["participant"]
            static = root / name / f"{name}_static.csv"
            side, code = "right", "FR"
            reaches = sorted((root / name).glob(f"{name}FR[0-9].csv"))
            if not reaches:
                side, code = "left", "FL"
                reaches = sorted((root / name).glob(f"{name}FL[0-9].csv"))
            if not reaches:
                continue
            subjects.append(
                {
                    "name": name,
                    "mass": float(row["mass_kg"]),
                    "height": float(row["height_m"]),
                    "lengths": "measured",
                    "arm": side,
                    "tape_mm": {
                        part: float(row[f"{side}_{part}_mm"])
                        for part in ("upper_arm", "lower_arm")
                        if row.get(f"{side}_{part}_mm")
                    },
                }
            )
            trials += [
                {
                    "file": str(f),
                    "static": str(static),
                    "subject": name,
                    "condition": code,
                    "trial": k + 1,
                    "arm": side,
                }
                for k, f in enumerate(reaches)
            ]
    if not subjects:
        raise ParameterError(f"{root}: no UE-ADL participants with forward-reach trials")
    # the reaches touch a target on the table: point targets, no bar
    return {"format": "vicon_csv", "source": str(root), "subjects": subjects, "trials": trials,
            "task": "point"}  # fmt: skip


def load_manifest(study_dir: str | Path) -> dict[str, Any]:
    """``study.json`` of a synthetic study, or a manifest made for the UE-ADL layout."""
    root = Path(study_dir)
    if (root / "study.json").is_file():
        return json.loads((root / "study.json").read_text())
    if (root / "subjects.csv").is_file():
        return ue_adl_manifest(root)
    raise ParameterError(
        f"{root}: neither a study.json manifest (write one with `reachlab synth`) nor the UE-ADL "
        "layout (subjects.csv and ADLxxx folders)"
    )


def _analyse_file(
    job: tuple[str, str | None, str, float, float, str | None, str | None],
) -> tuple[str, dict]:
    from reachlab.analysis import load_trial

    path, static, name, mass, height, up, arm = job
    subject = Subject.from_anthropometry(mass, height)
    return name, load_trial(path, static=static, subject=subject, up=up, arm=arm).to_dict()


def subject_from_record(record: Mapping[str, Any], trials: Sequence[Mapping[str, Any]]) -> Subject:
    """The model arm of a manifest subject: Winter's table, or the marker-measured lengths."""
    if record.get("lengths") != "measured":
        return Subject.from_anthropometry(record["mass"], record["height"])
    lengths = [t["segment_lengths"] for t in trials if t.get("segment_lengths")]
    return Subject.from_anthropometry(
        record["mass"],
        record["height"],
        upper_arm_length=float(np.median([seg["upper_arm"] for seg in lengths])),
        forearm_hand_length=float(np.median([seg["forearm_hand"] for seg in lengths])),
    )


def _subject_job(job: tuple[str, Mapping[str, Any], list, dict]) -> tuple[str, dict]:
    """One subject, read and fitted in one worker process: only the file names go in and only
    the result comes back (no analyses pickled through the parent)."""
    name, record, files, options = job
    trials: dict[str, list[dict]] = {}
    for file_job, condition in files:
        trials.setdefault(condition, []).append(_analyse_file(file_job)[1])
    subject = subject_from_record(record, [t for ts in trials.values() for t in ts])
    generating = {k: record[k] for k in ("weights", "atypical") if k in record}
    return name, run_subject(subject, trials, generating=generating or None, **options)


def run_study_dir(
    study_dir: str | Path,
    *,
    processes: int = 1,
    subjects: Sequence[str] | None = None,
    progress: Callable[[str], None] | None = None,
    up: str | None = None,
    arm: str | None = None,
    **options: Any,
) -> dict[str, Any]:
    """Run a study: a folder written by ``reachlab.synth.write_study`` or in the UE-ADL layout.

    Trials are read through the same readers as any upload, with the vertical axis and arm
    ``up`` / ``arm`` when given, else the manifest's (synth records them; a manifest from before
    the ``up`` key was written Z up), else the format's convention and the arm that moved.
    Subjects run in ``processes`` worker processes (CasADi solvers are not thread-safe).
    """
    from concurrent.futures import ProcessPoolExecutor

    root = Path(study_dir)
    manifest = load_manifest(root)
    records = {r["name"]: r for r in manifest["subjects"]}
    chosen = list(records) if subjects is None else [s for s in subjects if s in records]
    if not chosen:
        raise ParameterError(f"{root}: none of the requested subjects is in the study")
    file_jobs = [
        (
            str(root / t["file"]),
            t.get("static"),
            t["file"],
            records[t["subject"]]["mass"],
            records[t["subject"]]["height"],
            up or manifest.get("up", "z" if manifest.get("format") in ("trc", "c3d") else None),
            arm or t.get("arm") or manifest.get("arm"),
        )
        for t in manifest["trials"]
        if t["subject"] in chosen
    ]
    condition_of = {t["file"]: (t["subject"], t["condition"]) for t in manifest["trials"]}
    files: dict[str, list] = {s: [] for s in chosen}
    for file_job in file_jobs:
        subject_name, condition = condition_of[file_job[2]]
        files[subject_name].append((file_job, condition))
    jobs = [(s, records[s], files[s], options) for s in chosen]
    results: dict[str, dict] = {}
    with ProcessPoolExecutor(max_workers=max(1, processes)) as pool:
        for name, result in pool.map(_subject_job, jobs):
            results[name] = result
            if progress is not None:
                progress(f"{name}: {len(files[name])} trials read, IOC and model comparison done")
    results = {s: results[s] for s in chosen}
    study = aggregate(results)
    study["per_subject"] = results
    return study
