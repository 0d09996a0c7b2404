"""Jobs: simulate / ioc / compare / study, run by the Celery workers.

The row is committed before the tasks are sent (a task must find its row); the response is
``202 Accepted`` with ``Location``.  Status and progress are read from the table, never from
Celery.
"""

from __future__ import annotations

import math
import secrets
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Path, Query, Request, Response, status
from fastapi.exceptions import RequestValidationError
from sqlalchemy import Text, cast, func, select, update
from sqlalchemy.orm import Session, defer
from starlette.concurrency import run_in_threadpool

from backend.auth import audit
from backend.cache import cached_json
from backend.db import run_in_session
from backend.deps import CallerDep, WriteAccess
from backend.dispatch import enqueue, initial_parts, mark_sent, plan_parts
from backend.models import TERMINAL, Job, JobPart, Result, Subject, Trial, utcnow
from backend.plotlyjs import plotly_bundle
from backend.problems import ApiProblem, not_found
from backend.responses import json_bytes, json_response
from backend.rows import lock, locked
from backend.schemas import (
    MAX_ID,
    CompareJob,
    IocJob,
    JobCreate,
    JobKind,
    JobList,
    JobOut,
    JobResult,
    JobResultHead,
    JobStatus,
    ResultItemHead,
    SimulateJob,
    StudyJob,
)
from backend.science import subject_model
from backend.security import report_policy
from backend.targets import TrialFacts, resolve_target, trial_facts
from reachlab.tables import csv_records

router = APIRouter(prefix="/jobs", tags=["jobs"])
JobId = Annotated[int, Path(ge=1, le=MAX_ID)]


MAX_STUDY_RESAMPLES = 4000  # bootstrap parts of one study (20 subjects x B = 200); in the schema


def _unprocessable(detail: str) -> ApiProblem:
    return ApiProblem(422, detail, type_="urn:reachlab:problem:invalid-job", title="Invalid job")


def _check_trials(session: Session, body: IocJob | CompareJob) -> str:
    if body.subject_id is None:
        raise _unprocessable(f"a {body.kind} job needs subject_id")
    ids = body.params.trial_ids
    where = [Trial.subject_id == body.subject_id, *([Trial.id.in_(ids)] if ids else [])]
    facts, bar_x = trial_facts(session, where)
    if ids:
        missing = sorted(set(ids) - {f.id for f in facts})
        if missing:
            raise _unprocessable(f"trials {missing} do not exist or belong to another subject")
    elif not facts:
        raise _unprocessable(f"subject {body.subject_id} has no trial to fit")
    return _choose_target(body, facts, bar_x)


def _choose_target(
    body: IocJob | CompareJob | StudyJob, facts: list[TrialFacts], bar_x: dict[int, float]
) -> str:
    """The job's target from what was asked, the trials' task or their end points; the reason,
    stored with it."""
    try:
        body.params.target, reason = resolve_target(body.params.target, facts, bar_x)
    except ValueError as exc:
        raise _unprocessable(str(exc)) from None
    return reason


def _check_study(session: Session, body: StudyJob) -> str:
    # every trial has a condition: its label, else its start-posture group
    have = set(session.scalars(select(Trial.subject_id).distinct()))
    ids = body.params.subject_ids
    if ids is None:
        ids = sorted(have)
        if not ids:
            raise _unprocessable("no subject has trials")
    missing = sorted(set(ids) - have)
    if missing:
        raise _unprocessable(f"subjects {missing} do not exist or have no trials")
    body.params.subject_ids = list(dict.fromkeys(ids))
    facts, bar_x = trial_facts(session, [Trial.subject_id.in_(body.params.subject_ids)])
    reason = _choose_target(body, facts, bar_x)
    resamples = len(body.params.subject_ids) * body.params.bootstrap
    if resamples > MAX_STUDY_RESAMPLES:
        raise _unprocessable(
            f"{len(body.params.subject_ids)} subjects x bootstrap {body.params.bootstrap} = "
            f"{resamples} resamples, one job part each; at most {MAX_STUDY_RESAMPLES} per study"
        )
    return reason


def _check_end_point(session: Session, body: SimulateJob) -> None:
    """A point target the subject's arm cannot reach is refused now, naming the field, instead
    of a part that fails in the worker (the reachable annulus: |l1 - l2| < r < l1 + l2)."""
    point = body.params.end_point
    if body.params.target != "point" or point is None:
        return
    row = session.get(Subject, body.subject_id) if body.subject_id is not None else None
    subject = subject_model(row)
    r = math.hypot(*point)
    # The library refuses r > 0.999 L (reachlab.ocp.solver); the inner edge is θ2 = π.
    inner, outer = abs(subject.l1 - subject.l2) * 1.001, subject.L * 0.999
    if not inner < r < outer:
        whose = f"subject {row.id}'s" if row is not None else "the default subject's"
        raise RequestValidationError(
            [
                {
                    "loc": ("body", "params", "end_point"),
                    "msg": f"end point {list(point)} is {r:.3f} m from the shoulder, out of "
                    f"{whose} reach ({inner:.3f}-{outer:.3f} m)",
                    "type": "value_error",
                }
            ]
        )


def _get_job(session: Session, job_id: int) -> Job:
    job = session.get(Job, job_id)
    if job is None:
        raise not_found("job", job_id)
    return job


@router.post(
    "",
    status_code=status.HTTP_202_ACCEPTED,
    response_model=JobOut,
    dependencies=[WriteAccess],
)
async def create_job(body: JobCreate, caller: CallerDep) -> Response:
    """One model per kind, told apart by ``kind``: its ``params`` (all optional) are that kind's
    *Params schema.  The row stores them with every default filled in."""

    def create(session: Session) -> tuple[Job, bytes]:
        # a share lock: a delete of the subject waits for this job's row, or this for it
        if (
            body.subject_id is not None
            and lock(session, Subject, body.subject_id, shared=True) is None
        ):
            raise _unprocessable(f"subject_id {body.subject_id} does not exist")
        reason = None
        if isinstance(body, IocJob | CompareJob):
            reason = _check_trials(session, body)
        if isinstance(body, StudyJob):
            reason = _check_study(session, body)
        if isinstance(body, SimulateJob):
            _check_end_point(session, body)
        params = body.params.model_dump()
        if reason is not None:  # why this target: the trials' task, or that they did not say
            params["target_reason"] = reason
        parts = plan_parts(body.kind, params)
        job = Job(
            kind=body.kind,
            subject_id=body.subject_id,
            params=params,
            status="queued",
            progress={"fraction": 0.0, "message": "queued"},
            parts_total=len(parts),
            heartbeat_at=utcnow(),
            unsent=True,  # in the outbox until the broker has its tasks
        )
        job.parts = [JobPart(part=key, model=model, condition=cond) for key, model, cond in parts]
        session.add(job)
        session.flush()
        audit(session, caller, "create", "job", job.id, {"kind": job.kind})
        session.commit()  # the row first, then the message
        return job, json_bytes(JobOut, job)

    job, out = await run_in_session(create)
    # Broker I/O off the database's threads (it may retry for a second when Redis is away).
    keys = [part.part for part in job.parts]
    if await run_in_threadpool(enqueue, job.id, initial_parts(job.kind, keys), job.kind):
        await run_in_session(lambda session: mark_sent(session, job.id))
    return Response(
        out,
        status_code=status.HTTP_202_ACCEPTED,
        media_type="application/json",
        headers={"Location": f"/jobs/{job.id}"},
    )


@router.get("", response_model=JobList)
async def list_jobs(
    request: Request,
    status_: Annotated[JobStatus | None, Query(alias="status")] = None,
    kind: JobKind | None = None,
    subject_id: Annotated[int | None, Query(ge=1, le=MAX_ID)] = None,
    outcome: Literal["converged", "not_converged"] | None = None,
    limit: Annotated[int, Query(ge=1, le=1000)] = 100,
    offset: Annotated[int, Query(ge=0, le=MAX_ID)] = 0,
) -> Response:
    """Newest first; ``outcome=not_converged`` lists the jobs whose science did not converge."""
    query = select(Job)
    if outcome is not None:
        query = query.where(Job.outcome == outcome)
    if status_ is not None:
        query = query.where(Job.status == status_)
    if kind is not None:
        query = query.where(Job.kind == kind)
    if subject_id is not None:
        query = query.where(Job.subject_id == subject_id)

    def load(session: Session) -> bytes:
        total = session.scalar(select(func.count()).select_from(query.subquery())) or 0
        rows = session.scalars(query.order_by(Job.id.desc()).limit(limit).offset(offset)).all()
        page = {"items": rows, "total": total, "limit": limit, "offset": offset}
        return json_bytes(JobList, page)

    key = ("jobs", status_, kind, subject_id, outcome, limit, offset)
    return await cached_json(request, key, ("jobs",), load)


@router.get("/{job_id}", response_model=JobOut)
async def get_job(request: Request, job_id: JobId) -> Response:
    # Polled every second by every client watching a job.
    return await cached_json(
        request, ("job", job_id), ("jobs",), lambda s: json_bytes(JobOut, _get_job(s, job_id))
    )


@router.delete("/{job_id}", response_model=JobOut, dependencies=[WriteAccess])
async def cancel_job(job_id: JobId, caller: CallerDep) -> Response:
    """Cancels a queued or running job (workers stop at their next check, between solves)."""

    def cancel(session: Session) -> Response:
        job = locked(session, Job, job_id, "job")
        if job.status in ("succeeded", "failed"):
            raise ApiProblem(
                409,
                f"job {job_id} has already {job.status}",
                type_="urn:reachlab:problem:job-finished",
            )
        now = utcnow()
        session.execute(
            update(Job)
            .where(Job.id == job_id, Job.status.not_in(TERMINAL))
            .values(
                status="cancelled",
                cancel_requested=True,
                finished_at=now,
                progress={**(job.progress or {}), "message": "cancelled"},
            )
        )
        # parts not started are cancelled now: some are sent only when their prerequisites are
        # done (an assessment, a study's aggregate) and would otherwise stay queued for ever
        session.execute(
            update(JobPart)
            .where(JobPart.job_id == job_id, JobPart.status == "queued")
            .values(status="cancelled", finished_at=now)
        )
        audit(session, caller, "cancel", "job", job_id)
        session.flush()
        session.refresh(job)  # before the commit: the lock still keeps a delete out
        out = json_response(JobOut, job)
        session.commit()
        return out

    return await run_in_session(cancel)


def _results(session: Session, job_id: int) -> tuple[Job, list[Result]]:
    job = _get_job(session, job_id)
    rows = session.scalars(select(Result).where(Result.job_id == job_id).order_by(Result.id)).all()
    return job, list(rows)


@router.get("/{job_id}/result", response_model=JobResult)
async def get_result(job_id: JobId) -> Response:
    """The parts finished so far (all of them once ``complete``); each payload is the library's
    ``to_dict()``: OcpSolution for simulate, IocResult for ioc."""

    # A 20-subject study is ~40 MB of JSON: the payloads go out as the database's text, never
    # parsed and re-encoded (1.3 s of server CPU before).
    def load(session: Session) -> Response:
        job = _get_job(session, job_id)
        rows = session.execute(
            select(Result, cast(Result.payload, Text))
            .where(Result.job_id == job_id)
            .order_by(Result.id)
            .options(defer(Result.payload))
        ).all()
        items = b",".join(
            json_bytes(ResultItemHead, row, b'"payload":' + payload.encode())
            for row, payload in rows
        )
        head = {
            "job_id": job.id,
            "kind": job.kind,
            "status": job.status,
            "complete": len(rows) >= job.parts_total,
        }
        body = json_bytes(JobResultHead, head, b'"items":[' + items + b"]")
        return Response(body, media_type="application/json")

    return await run_in_session(load)


def _flatten(prefix: str, value: Any, out: dict[str, Any]) -> None:
    # Scalars only: trajectories (lists) belong in the JSON result, not in a table row.
    if isinstance(value, dict):
        for k, v in value.items():
            _flatten(f"{prefix}.{k}" if prefix else str(k), v, out)
    elif value is None or isinstance(value, str | int | float | bool):
        out[prefix] = value


@router.get(
    "/{job_id}/result.csv",
    response_class=Response,
    responses={200: {"content": {"text/csv": {}}, "description": "one row per part"}},
)
async def get_result_csv(job_id: JobId) -> Response:
    """One row per part: the scalar fields of each payload, nested keys joined by dots."""
    return await run_in_session(lambda session: _result_csv(*_results(session, job_id)))


def _result_csv(job: Job, rows: list[Result]) -> Response:
    records = []
    for row in rows:
        record: dict[str, Any] = {"part": row.part, "model": row.model, "condition": row.condition}
        _flatten("", row.payload, record)
        records.append(record)
    columns: list[str] = []
    for record in records:
        columns.extend(k for k in record if k not in columns)
    # Condition labels are the users': never a formula in a spreadsheet.
    text = csv_records(columns or ["part", "model", "condition"], records)
    return Response(
        text,
        media_type="text/csv",
        headers={"Content-Disposition": f'attachment; filename="job-{job.id}.csv"'},
    )


def _study_aggregate(session: Session, job_id: int) -> tuple[Job, dict[str, Any]]:
    job = _get_job(session, job_id)
    if job.kind != "study":
        raise ApiProblem(
            409,
            f"job {job_id} is a {job.kind} job: only study jobs have a report",
            type_="urn:reachlab:problem:no-report",
        )
    # Only the study-level row: the subject payloads are tens of MB together.
    aggregate = session.scalar(
        select(Result).where(Result.job_id == job_id, Result.part == "aggregate")
    )
    if aggregate is None:
        raise ApiProblem(
            409,
            f"study job {job_id} has not computed its study-level results yet",
            type_="urn:reachlab:problem:not-ready",
        )
    return job, aggregate.payload


@router.get(
    "/{job_id}/report.html",
    response_class=Response,
    responses={200: {"content": {"text/html": {}}, "description": "the study report"}},
)
async def get_study_report(job_id: JobId) -> Response:
    """A study's report: one self-contained HTML page with its figures and tables, under its
    own Content-Security-Policy (its two scripts by nonce, in a sandbox)."""
    from reachlab.report import html_report

    job, result = await run_in_session(lambda session: _study_aggregate(session, job_id))
    nonce = secrets.token_urlsafe(16)
    html = await run_in_threadpool(
        html_report,
        result,
        title=f"reachlab study (job {job.id})",
        nonce=nonce,
        plotlyjs=plotly_bundle()[1].decode(),  # the dashboard's: the partial bundle when there
    )
    return Response(
        html,
        media_type="text/html",
        headers={
            "Content-Disposition": f'inline; filename="study-{job.id}.html"',
            "Content-Security-Policy": report_policy(nonce),
        },
    )


@router.get(
    "/{job_id}/report/{table}.csv",
    response_class=Response,
    responses={200: {"content": {"text/csv": {}}, "description": "one study table"}},
)
async def get_study_table(
    job_id: JobId,
    table: Literal["table2", "table3", "contributions", "delta_paths"],
) -> Response:
    """A study table as CSV: Table 2 features with the ANOVA, Table 3 errors, the contributions
    per subject (Fig. 6B) or Δpaths per model (Fig. 8)."""
    from reachlab.report import csv_tables

    job, result = await run_in_session(lambda session: _study_aggregate(session, job_id))
    tables = await run_in_threadpool(csv_tables, result)
    return Response(
        tables[table],
        media_type="text/csv",
        headers={"Content-Disposition": f'attachment; filename="study-{job.id}-{table}.csv"'},
    )
