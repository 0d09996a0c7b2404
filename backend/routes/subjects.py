"""Subjects: anthropometry, measured segment lengths and free-form attributes.

Each route's database work, serialisation included, is one ``run_in_session`` hop.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path, Query, Request, Response, status
from sqlalchemy import delete, func, select
from sqlalchemy.orm import Session

from backend.auth import audit
from backend.cache import cached_json
from backend.db import run_in_session
from backend.deps import CallerDep, WriteAccess
from backend.models import Job, Subject, Trial
from backend.problems import not_found
from backend.responses import json_bytes, json_response
from backend.rows import locked
from backend.schemas import (
    MAX_ID,
    SubjectCreate,
    SubjectList,
    SubjectOut,
    SubjectUpdate,
)

router = APIRouter(prefix="/subjects", tags=["subjects"])
SubjectId = Annotated[int, Path(ge=1, le=MAX_ID)]


def get_subject_or_404(session: Session, subject_id: int) -> Subject:
    subject = session.get(Subject, subject_id)
    if subject is None:
        raise not_found("subject", subject_id)
    return subject


@router.post(
    "", status_code=status.HTTP_201_CREATED, response_model=SubjectOut, dependencies=[WriteAccess]
)
async def create_subject(body: SubjectCreate, caller: CallerDep) -> Response:
    def create(session: Session) -> Response:
        subject = Subject(**body.model_dump())
        session.add(subject)
        session.flush()
        audit(session, caller, "create", "subject", subject.id)
        session.commit()
        return Response(
            json_bytes(SubjectOut, subject),
            status_code=status.HTTP_201_CREATED,
            media_type="application/json",
            headers={"Location": f"/subjects/{subject.id}"},
        )

    return await run_in_session(create)


@router.get("", response_model=SubjectList)
async def list_subjects(
    request: Request,
    limit: Annotated[int, Query(ge=1, le=1000)] = 100,
    offset: Annotated[int, Query(ge=0, le=MAX_ID)] = 0,
) -> Response:
    def load(session: Session) -> bytes:
        total = session.scalar(select(func.count()).select_from(Subject)) or 0
        query = select(Subject).order_by(Subject.id).limit(limit).offset(offset)
        rows = session.scalars(query).all()
        page = {"items": rows, "total": total, "limit": limit, "offset": offset}
        return json_bytes(SubjectList, page)

    return await cached_json(request, ("subjects", limit, offset), ("subjects",), load)


@router.get("/{subject_id}", response_model=SubjectOut)
async def get_subject(request: Request, subject_id: SubjectId) -> Response:
    return await cached_json(
        request,
        ("subject", subject_id),
        ("subjects",),
        lambda session: json_bytes(SubjectOut, get_subject_or_404(session, subject_id)),
    )


@router.patch("/{subject_id}", response_model=SubjectOut, dependencies=[WriteAccess])
async def update_subject(subject_id: SubjectId, body: SubjectUpdate, caller: CallerDep) -> Response:
    def update(session: Session) -> Response:
        subject = locked(session, Subject, subject_id, "subject")
        changes = body.model_dump(exclude_unset=True)
        for required in ("name", "mass", "height", "attributes"):
            if required in changes and changes[required] is None:
                changes.pop(required)  # null cannot clear a required field: "unchanged"
        for key, value in changes.items():
            setattr(subject, key, value)
        audit(session, caller, "update", "subject", subject_id, {"fields": sorted(changes)})
        session.flush()
        out = json_response(SubjectOut, subject)  # under the lock, as the commit will leave it
        session.commit()
        return out

    return await run_in_session(update)


@router.delete("/{subject_id}", status_code=status.HTTP_204_NO_CONTENT, dependencies=[WriteAccess])
async def delete_subject(subject_id: SubjectId, caller: CallerDep) -> Response:
    """A participant's withdrawal: deletes the subject with its trials, its jobs and every
    study job that included it (their parts, results and reports go with them)."""

    def withdraw(session: Session) -> None:
        subject = locked(session, Subject, subject_id, "subject")
        jobs = _jobs_using(session, subject_id)
        trials = session.scalar(select(func.count()).where(Trial.subject_id == subject_id)) or 0
        if jobs:
            # job_parts and results follow by their ON DELETE CASCADE; a worker still running
            # one of these parts finds no row and stops.
            session.execute(delete(Job).where(Job.id.in_(jobs)))
        session.delete(subject)
        audit(session, caller, "delete", "subject", subject_id, {"trials": trials, "jobs": jobs})
        session.commit()

    await run_in_session(withdraw)
    return Response(status_code=status.HTTP_204_NO_CONTENT)


def _jobs_using(session: Session, subject_id: int) -> list[int]:
    """Jobs of the subject, and study jobs whose params list it (they carry no subject_id)."""
    own = set(session.scalars(select(Job.id).where(Job.subject_id == subject_id)))
    for job_id, params in session.execute(select(Job.id, Job.params).where(Job.kind == "study")):
        if subject_id in ((params or {}).get("subject_ids") or []):
            own.add(job_id)
    return sorted(own)
