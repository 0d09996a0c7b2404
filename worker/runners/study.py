"""study: one subject's IOC + comparison per part, then the study-level aggregate
(``reachlab.study``)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from backend.conditions import condition_trials
from backend.models import Job, JobPart, Result, Subject, Trial
from backend.science import subject_model
from backend.settings import get_settings
from worker.runners.common import (
    JobFailed,
    NotReady,
    by_condition,
    release,
    subject_trials,
)


def run(
    session: Session,
    job: Job,
    part: JobPart,
    *,
    progress: Callable[[dict], None],
    should_stop: Callable[[], bool],
) -> dict[str, Any]:
    from reachlab.study import aggregate, run_subject

    p = job.params
    if part.part == "aggregate":
        rows = session.scalars(
            select(Result).where(Result.job_id == job.id, Result.part != "aggregate")
        ).all()
        others = session.scalar(
            select(func.count())
            .select_from(JobPart)
            .where(JobPart.job_id == job.id, JobPart.part != "aggregate")
        )
        if len(rows) < (others or 0):
            raise NotReady
        names = [r.payload["subject"]["name"] for r in rows]
        release(session)
        return aggregate(
            {
                (n if names.count(n) == 1 else f"{n}#{r.payload['subject']['id']}"): r.payload
                for n, r in zip(names, rows, strict=True)
            }
        )
    subject_id = int(part.part.split("/", 1)[1])
    subject_row = session.get(Subject, subject_id)
    if subject_row is None:
        raise JobFailed(f"subject {subject_id} was deleted")
    trials = subject_trials(session, subject_id, Trial.analysis)
    grouped_trials = by_condition(trials)
    grouped = condition_trials(trials)
    options = {"max_evaluations": p["max_evaluations"]} if p.get("max_evaluations") else None
    subject = subject_model(subject_row)
    # Any subject with a known generating mix (validated on write: schemas.GeneratingMix, the
    # form run_subject takes) gets the recovery evaluation.
    generating = (subject_row.attributes or {}).get("generating_mix")
    name = subject_row.name
    release(session)
    out = run_subject(
        subject,
        grouped_trials,
        ioc_method=p["ioc_method"],
        metric=p["metric"],
        target=p["target"],
        models=p.get("models"),
        ioc_options=options,
        generating=generating,
        progress=progress,
        should_stop=should_stop,
        max_wall_time=get_settings().solve_max_wall_time,
    )
    out["subject"] = {"id": subject_id, "name": name}
    out["condition_trials"] = grouped
    return out
