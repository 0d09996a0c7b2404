"""ioc: the subject's trials by condition, then ``reachlab.ioc.run_ioc``."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.conditions import condition_trials
from backend.models import Job, JobPart, Result, Trial
from backend.science import reanalyse, side_of, subject_model
from backend.settings import get_settings
from worker.runners.assess import run_assessment_part
from worker.runners.common import (
    JobFailed,
    job_provenance,
    job_trials,
    release,
    subject_row,
)


def inputs(session: Session, job: Job) -> tuple[Any, list[Any], list[Trial]]:
    """(subject, IOC conditions, trials) of an ioc job, as every one of its parts sees them."""
    from reachlab.ioc import conditions_from_trials

    row = subject_row(session, job)
    trials = job_trials(session, job, Trial.content, Trial.static_content)
    # TrialAnalysis objects, rebuilt from the stored original files (the library's contract).
    analyses = [reanalyse(t, row) for t in trials]
    labels = [t.condition_used for t in trials]
    point = job.params["target"] == "point"
    conditions = conditions_from_trials(analyses, labels, point_to_point=point)
    return subject_model(row, side=side_of(analyses)), conditions, trials


def run(
    session: Session,
    job: Job,
    part: JobPart,
    *,
    progress: Callable[[dict], None],
    should_stop: Callable[[], bool],
) -> dict[str, Any]:
    from reachlab.ioc import run_ioc

    if part.part != "ioc":  # ioc/bootstrap/<k>, ioc/cross_validation, ioc/assessment
        out = run_assessment_part(
            session, job, "ioc", part.part.removeprefix("ioc/"),
            lambda: inputs(session, job)[:2], progress=progress, should_stop=should_stop,
        )  # fmt: skip
        if part.part == "ioc/assessment":  # the job's result: the fit with its assessment
            out = {**session.scalar(select(Result.payload).where(
                Result.job_id == job.id, Result.part == "ioc")), **out}  # fmt: skip
        return out
    p = job.params
    subject, conditions, trials = inputs(session, job)
    kwargs: dict[str, Any] = {
        "metric": p["metric"],
        "method": p["method"],
        "fixed": p["fixed"],
        "starts": p["starts"],
        "target": p["target"],
        "progress": progress,
        "should_stop": should_stop,
        "max_wall_time": get_settings().solve_max_wall_time,
    }
    for key in ("costs", "max_evaluations", "nodes"):
        if p.get(key) is not None:
            kwargs[key] = p[key]
    release(session)
    result = run_ioc(subject, conditions, **kwargs)
    if result.status == "failed":  # no weights at all: a failed job, not a result
        raise JobFailed(f"IOC failed: {result.status_detail}")
    out = result.to_dict()
    out["trial_ids"] = [t.id for t in trials]
    out["condition_trials"] = condition_trials(trials)
    out["provenance"] = job_provenance(job, trials)
    return out
