"""study: one subject's IOC + comparison per part, then the study-level aggregate
(``reachlab.study``)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from backend.conditions import condition_trials
from backend.models import Job, JobPart, Result, Subject, Trial
from backend.science import side_of, subject_model
from backend.settings import get_settings
from worker.runners.assess import run_assessment_part
from worker.runners.common import (
    JobFailed,
    NotReady,
    by_condition,
    job_provenance,
    measured_conditions,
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
    from reachlab.study import run_subject

    p = job.params
    if part.part == "aggregate":
        return _aggregate(session, job)
    fit_part, _, what = part.part.partition("/")[2].partition("/")
    subject_id = int(fit_part)
    if what:  # subject/<id>/bootstrap/<k>, .../cross_validation, .../assessment
        return run_assessment_part(
            session, job, f"subject/{subject_id}", what,
            lambda: _inputs(session, subject_id, p["target"]), fit_of=lambda pl: pl["ioc"],
            progress=progress, should_stop=should_stop,
        )  # fmt: skip
    subject_row = session.get(Subject, subject_id)
    if subject_row is None:
        raise JobFailed(f"subject {subject_id} was deleted")
    trials = subject_trials(session, subject_id, Trial.analysis)
    grouped_trials = by_condition(trials)
    grouped = condition_trials(trials)
    options = {k: p[k] for k in ("max_evaluations", "costs") if p.get(k)} or None
    subject = subject_model(subject_row, side=side_of(t.analysis for t in trials))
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
    out["provenance"] = {**job_provenance(job, trials), "subject": name}
    return out


def _inputs(session: Session, subject_id: int, target: str) -> tuple[Any, list[Any]]:
    """(subject, IOC conditions) of one study subject, as ``run_subject`` builds them."""
    from reachlab.study import ioc_conditions

    row = session.get(Subject, subject_id)
    if row is None:
        raise JobFailed(f"subject {subject_id} was deleted")
    trials = subject_trials(session, subject_id, Trial.analysis)
    side = side_of(t.analysis for t in trials)
    return subject_model(row, side=side), ioc_conditions(measured_conditions(trials), target)


def _aggregate(session: Session, job: Job) -> dict[str, Any]:
    from reachlab.aggregate import aggregate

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
    by_part = {r.part: r.payload for r in rows}
    fits = [r for r in rows if r.part.count("/") == 1]  # subject/<id>: the subject's fit
    for r in fits:  # a subject's assessment goes with its IOC, as run_subject(uncertainty=) has it
        r.payload["ioc"].update(by_part.get(f"{r.part}/assessment", {}))
    names = [r.payload["subject"]["name"] for r in fits]
    # the study's block: its parameters and every subject part's inputs (results from before
    # provenance have none)
    blocks = [r.payload["provenance"] for r in fits if r.payload.get("provenance")]
    provenance = job_provenance(job, [], parts=blocks)
    release(session)
    out = aggregate(
        {
            (n if names.count(n) == 1 else f"{n}#{r.payload['subject']['id']}"): r.payload
            for n, r in zip(names, fits, strict=True)
        }
    )
    out["provenance"] = provenance
    return out
