"""A whole study: per-subject IOC and model comparison, then the study-level results.

``run_subject`` is the unit of work (one subject's trials -> IOC + comparison of all models, and
a synthetic subject's true contributions); the service fans it out over workers.
``run_study_dir`` runs a study folder (``reachlab.manifest``) and ``reachlab.aggregate`` turns
the per-subject results into the study-level ones.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from reachlab.aggregate import TABLE2_FEATURES, aggregate
from reachlab.arm import Subject
from reachlab.compare import compare_models, measured_condition
from reachlab.costs import COST_NAMES
from reachlab.errors import ParameterError
from reachlab.manifest import load_manifest
from reachlab.modes import Target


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
    point = Target.of(target) is Target.POINT
    return [
        dataclasses.replace(m, end_point=m.end_point if point else None) for m in measured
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
    point = Target.of(target) is Target.POINT
    for m in measured:
        sol, hand, matched = predict(solver, alpha, subject, m, point_target=point)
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
    # Φ*: the profile's own, the lowest Φ seen (the best mix's when a pure cost was reported)
    phi_star = float(ident.get("phi_optimum", ioc["phi"]))
    noise = ExcessNoise.from_uncertainty(ioc.get("uncertainty") or {}, phi_star)
    if noise is None:
        return None
    if any(c.name not in hands for c in conditions):
        return None
    own = noise.scorer(conditions)([np.asarray(hands[c.name]) for c in conditions])
    return phi_star + own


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
