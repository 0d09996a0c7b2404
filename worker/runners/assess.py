"""The parts that assess a fit (``reachlab.ioc.uncertainty``): one bootstrap resample per part,
one simulation of the bias check per part, the cross-validation, and the assessment that
aggregates them (with the profile when asked).

``<fit>/bootstrap/<k>`` re-fits resample k from the fit part's stored optimum, seeded by
``(seed, k)``: the same numbers as ``reachlab ioc --bootstrap`` for that seed.
``<fit>/bias/<k>`` fits simulation k of the fit's recordings from scratch, as ``reachlab ioc
--bias`` does.  The inputs (subject, conditions) are loaded by the calling runner, exactly as for
the fit.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.models import Job, Result
from worker.runners.common import JobFailed, release


def _payload(session: Session, job_id: int, part: str) -> dict[str, Any]:
    row = session.scalar(select(Result).where(Result.job_id == job_id, Result.part == part))
    if row is None:  # the prerequisites are checked before a part runs
        raise JobFailed(f"part {part} has no stored result")
    return row.payload


# The inputs of the last fit this worker process assessed: its resamples share them (re-reading
# 100 trial files costs seconds, a resample about as much).  Keyed by job and fit part (an ioc
# job's one fit, or a study's subject), so that every part a process runs of one fit sees the
# trials as its first part read them.
_INPUTS: dict[tuple[int, str], tuple[Any, list[Any]]] = {}


def _shared_inputs(
    job_id: int, fit_part: str, load: Callable[[], tuple[Any, list[Any]]]
) -> tuple[Any, list[Any]]:
    key = (job_id, fit_part)
    if key not in _INPUTS:
        _INPUTS.clear()
        _INPUTS[key] = load()
    return _INPUTS[key]


def run_assessment_part(
    session: Session,
    job: Job,
    fit_part: str,
    what: str,
    inputs: Callable[[], tuple[Any, list[Any]]],
    *,
    fit_of: Callable[[dict[str, Any]], dict[str, Any]] = lambda payload: payload,
    progress: Callable[[dict], None],
    should_stop: Callable[[], bool],
) -> dict[str, Any]:
    """``what`` is the part key after ``<fit_part>/``.  ``inputs()`` loads (subject, conditions)
    as the fit saw them; ``fit_of`` finds the IocResult dict in the fit part's payload."""
    from reachlab.costs import COST_NAMES
    from reachlab.ioc.result import IocResult
    from reachlab.ioc.uncertainty.assess import after_bootstrap
    from reachlab.ioc.uncertainty.bias import bias_fit, summarise_bias
    from reachlab.ioc.uncertainty.bootstrap import (
        aggregate_bootstrap,
        bootstrap_resample,
        bootstrap_setup,
    )
    from reachlab.ioc.uncertainty.crossval import cross_validate, cross_validation_summary
    from reachlab.study import generating_threshold

    p = job.params
    nodes = p.get("nodes")
    if what == "cross_validation":  # independent of the fit: every fold fits from the r-start
        subject, conditions = _shared_inputs(job.id, fit_part, inputs)
        release(session)
        return cross_validate(
            subject, conditions, costs=p.get("costs") or COST_NAMES, metric=p["metric"],
            target=p["target"], nodes=nodes, max_evaluations=p.get("max_evaluations"),
            progress=progress, should_stop=should_stop,
        )  # fmt: skip
    full_payload = _payload(session, job.id, fit_part)
    fit_payload = fit_of(full_payload)
    fit = IocResult.from_dict(fit_payload)
    if what.startswith("bootstrap/"):
        subject, conditions = _shared_inputs(job.id, fit_part, inputs)
        release(session)
        setup = bootstrap_setup(subject, conditions, fit, nodes=nodes)
        index = int(what.removeprefix("bootstrap/"))
        progress({"fraction": 0.0, "message": f"bootstrap resample {index}"})
        # one token per fit: a worker process running several of its resamples solves α* once
        return bootstrap_resample(setup, index, seed=p["seed"], token=f"job{job.id}/{fit_part}")
    if what.startswith("bias/"):
        subject, conditions = _shared_inputs(job.id, fit_part, inputs)
        release(session)
        index = int(what.removeprefix("bias/"))
        progress({"fraction": 0.0, "message": f"bias check: simulation {index}"})
        options = {"nodes": nodes, "max_evaluations": p.get("max_evaluations")}
        return bias_fit(subject, conditions, fit, index, seed=p["seed"], ioc_options=options)
    if what != "assessment":
        raise JobFailed(f"unknown part {fit_part}/{what}")
    simulated = session.scalars(
        select(Result.payload).where(
            Result.job_id == job.id, Result.part.like(f"{fit_part}/bias/%")
        )
    ).all()
    rows = session.scalars(
        select(Result.payload).where(
            Result.job_id == job.id, Result.part.like(f"{fit_part}/bootstrap/%")
        )
    ).all()
    cv = session.scalar(
        select(Result.payload).where(
            Result.job_id == job.id, Result.part == f"{fit_part}/cross_validation"
        )
    )
    out: dict[str, Any] = {}
    if p.get("bootstrap"):  # a profile always comes with resamples (its noise floor)
        uncertainty = aggregate_bootstrap(
            list(rows), level=p["level"], requested=p["bootstrap"], seed=p["seed"]
        )
        subject, conditions = _shared_inputs(job.id, fit_part, inputs)
        release(session)
        # the CLI's assess runs the same: processing bias, profile, the reported intervals
        out.update(
            after_bootstrap(
                subject, conditions, fit, uncertainty, profile=bool(p.get("profile")),
                nodes=nodes, progress=progress, should_stop=should_stop,
            )
        )  # fmt: skip
        # a synthetic study subject: the profile's threshold for its generating mix itself
        generating = full_payload.get("generating") if isinstance(full_payload, dict) else None
        if generating and "identifiability" in out:
            judged = {**fit_payload, **out}
            threshold = generating_threshold(judged, conditions, generating)
            if threshold is not None:
                out["identifiability"]["generating_phi_threshold"] = threshold
    if p.get("bias"):  # as the CLI's assess: the bias, and the intervals corrected for it
        out["bias"] = summarise_bias(
            list(simulated), fit.mean_contributions(), p["level"], requested=p["bias"],
            uncertainty=out.get("uncertainty", {}),
        )  # fmt: skip
    if cv is not None:
        out["cross_validation"] = cv
        out["cross_validation_summary"] = cross_validation_summary(cv)
    return out
