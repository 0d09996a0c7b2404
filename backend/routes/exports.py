"""Tidy (long) exports of a job's results as CSV or Parquet (``backend.tidy``)."""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Path, Response
from sqlalchemy import select
from sqlalchemy.orm import Session
from starlette.concurrency import run_in_threadpool

from backend import tidy
from backend.db import run_in_session
from backend.models import Job, Result
from backend.problems import ApiProblem, not_found
from backend.schemas import MAX_ID

router = APIRouter(prefix="/jobs", tags=["jobs"])
JobId = Annotated[int, Path(ge=1, le=MAX_ID)]
Table = Literal["features", "contributions"]
PARQUET = "application/vnd.apache.parquet"


def _table(session: Session, job_id: int, table: str) -> tuple[Job, list[dict], dict, dict]:
    job = session.get(Job, job_id)
    if job is None:
        raise not_found("job", job_id)
    if job.kind not in tidy.SOURCES[table]:
        kinds = sorted(tidy.SOURCES[table])
        raise ApiProblem(
            409,
            f"job {job_id} is a {job.kind} job: the {table} table comes from {kinds} jobs",
            type_="urn:reachlab:problem:no-such-table",
        )
    results = session.scalars(
        select(Result).where(Result.job_id == job_id).order_by(Result.id)
    ).all()
    records = tidy.rows(table, job.kind, job.id, job.subject_id, results)
    # A running or failed job's table holds the parts finished so far: say so, never imply
    # it is the whole result.
    complete = len(results) >= job.parts_total
    headers = {"X-Job-Status": job.status, "X-Job-Complete": "true" if complete else "false"}
    # what produced the rows: in a Parquet file's metadata; a CSV points at the JSON result
    headers["Link"] = f'</jobs/{job_id}/result>; rel="describedby"; type="application/json"'
    provenance = tidy.provenance_of((r.part, r.payload) for r in results)
    return job, records, headers, provenance


def _attachment(job: Job, table: str, ext: str) -> str:
    return f'attachment; filename="job-{job.id}-{table}.{ext}"'


@router.get(
    "/{job_id}/tidy/{table}.csv",
    response_class=Response,
    responses={200: {"content": {"text/csv": {}}, "description": "one observation per row"}},
)
async def get_tidy_csv(job_id: JobId, table: Table) -> Response:
    """``features``: one row per model x condition x feature (compare, study);
    ``contributions``: one row per cost x condition (ioc, study; simulate: x model).
    Columns are documented in backend/README.md; ``X-Job-Complete: false`` while parts are
    missing."""
    # One database hop (as every route: backend.db), the table built off the event loop.
    job, records, headers, _ = await run_in_session(lambda s: _table(s, job_id, table))
    headers["Content-Disposition"] = _attachment(job, table, "csv")
    body = await run_in_threadpool(tidy.to_csv, table, records)
    return Response(body, media_type="text/csv", headers=headers)


@router.get(
    "/{job_id}/tidy/{table}.parquet",
    response_class=Response,
    responses={200: {"content": {PARQUET: {}}, "description": "one observation per row"}},
)
async def get_tidy_parquet(job_id: JobId, table: Table) -> Response:
    """The same table as ``tidy/{table}.csv``, as Parquet with typed columns."""
    job, records, headers, prov = await run_in_session(lambda s: _table(s, job_id, table))
    headers["Content-Disposition"] = _attachment(job, table, "parquet")
    body = await run_in_threadpool(tidy.to_parquet, table, records, prov)
    return Response(body, media_type=PARQUET, headers=headers)
