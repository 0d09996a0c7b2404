"""Trials: motion-capture uploads, processed by reachlab on arrival."""

from __future__ import annotations

import hashlib
import json
import logging
from typing import Annotated, Any, Literal

from fastapi import APIRouter, File, Form, Path, Query, Request, Response, UploadFile, status
from sqlalchemy import Text, and_, cast, func, or_, select
from sqlalchemy.orm import Session, undefer
from starlette.concurrency import run_in_threadpool

from backend.auth import audit
from backend.cache import cached_json
from backend.conditions import regroup_subject
from backend.db import run_in_session
from backend.deps import CallerDep, WriteAccess
from backend.models import Subject, Trial
from backend.problems import ApiProblem, not_found
from backend.responses import json_bytes, json_response
from backend.rows import lock, locked_trial
from backend.schemas import (
    ARM_DOC,
    MAX_ID,
    ONSET_DOC,
    TASK_DOC,
    UP_DOC,
    ArmSide,
    OnsetRule,
    Task,
    TrialDetail,
    TrialList,
    TrialOut,
    TrialUpdate,
    UpAxis,
)
from backend.science import analyse, jsonable
from backend.types import SafeStr, check_text
from reachlab.errors import ReachlabError

router = APIRouter(prefix="/trials", tags=["trials"])
log = logging.getLogger("reachlab.api")

TrialId = Annotated[int, Path(ge=1, le=MAX_ID)]


def _unprocessable(detail: str) -> ApiProblem:
    return ApiProblem(
        422, detail, type_="urn:reachlab:problem:unreadable-input", title="Unprocessable input"
    )


def _marker_map(text: str | None) -> dict[str, str] | None:
    if text is None or not text.strip():
        return None
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise _unprocessable(f"marker_map is not valid JSON: {exc}") from None
    except RecursionError:  # a marker map is flat: thousands of nested brackets are not one
        raise _unprocessable("marker_map is nested too deeply to be a marker map") from None
    if not isinstance(value, dict) or not all(
        isinstance(k, str) and isinstance(v, str) for k, v in value.items()
    ):
        raise _unprocessable('marker_map must be a JSON object of strings, e.g. {"elbow": "RELB"}')
    return value


def _file_name(upload: UploadFile, default: str) -> str:
    """The upload's base name, stored in a text column: no NUL (PostgreSQL refuses it)."""
    name = (upload.filename or default).rsplit("/", 1)[-1][:255]
    try:
        return check_text(name)
    except ValueError as exc:
        raise _unprocessable(f"file name {name!r}: {exc}") from None


def _load_trial_or_422(content: bytes, filename: str, **kwargs: Any) -> Any:
    try:
        return analyse(content, filename, **kwargs)
    except ReachlabError:  # sandbox.ReadersBusy too: its own handler answers 503
        raise
    except Exception as exc:
        # Uploaded bytes are the client's: a reader crash is still an unreadable file (logged
        # with its traceback so that the reader can be fixed), never a 500 with a half-made row.
        log.exception("reader failed on %s", filename)
        raise _unprocessable(f"{filename}: cannot be read ({type(exc).__name__}: {exc})") from None


def _reading(
    subject: Subject,
    content: bytes,
    filename: str,
    *,
    static: tuple[bytes, str] | None,
    marker_map: dict[str, str] | None,
    bar_distance: float | None,
    up: str | None,
    arm: str | None,
    onset_rule: str | None = None,
) -> dict[str, Any]:
    """The trial row's fields that come from reading the file(s) with these settings."""
    static_content, static_name = static if static is not None else (None, None)
    result = _load_trial_or_422(
        content,
        filename,
        static=static_content,
        static_filename=static_name,
        marker_map=marker_map,
        subject=subject,
        bar_distance=bar_distance,
        up=up,
        arm=arm,
        onset_rule=onset_rule,
    )
    analysis = jsonable(result.to_dict())
    return {
        "fmt": str(result.fmt),
        "rate": float(result.rate),
        "n_frames": int(result.n_frames),
        "marker_map": marker_map,
        "up": up,
        "arm": arm,
        "onset_rule": onset_rule,
        "analysis": analysis,
        "features": analysis.get("features") or {},
    }


def build_trial(
    subject: Subject,
    content: bytes,
    filename: str,
    *,
    static: tuple[bytes, str] | None = None,
    condition: str | None = None,
    marker_map: dict[str, str] | None = None,
    bar_distance: float | None = None,
    up: str | None = None,
    arm: str | None = None,
    onset_rule: str | None = None,
    task: str | None = None,
) -> Trial:
    """Analyse the file with reachlab and make its row (not added to any session yet)."""
    if task == "point" and bar_distance is not None:
        raise _unprocessable("bar_distance is the bar's: a trial of task 'point' has none")
    if task is None and bar_distance is not None:
        task = "bar"  # a bar distance says there was a bar
    static_content, static_name = static if static is not None else (None, None)
    fields = _reading(
        subject,
        content,
        filename,
        static=static,
        marker_map=marker_map,
        bar_distance=bar_distance,
        up=up,
        arm=arm,
        onset_rule=onset_rule,
    )
    return Trial(
        subject_id=subject.id,
        condition=_label(condition),
        filename=filename,
        size=len(content),
        sha256=hashlib.sha256(content).hexdigest(),
        content=content,
        static_filename=static_name,
        static_sha256=hashlib.sha256(static_content).hexdigest() if static_content else None,
        static_content=static_content,
        bar_distance=bar_distance,
        task=task,
        **fields,
    )


def _label(condition: str | None) -> str | None:
    return (condition.strip() or None) if condition else None


def _refuse_duplicate(session: Session, subject_id: int, sha256: str) -> None:
    """409 when the subject already has a trial of these bytes (counted twice by every job)."""
    existing = session.scalar(
        select(Trial.id)
        .where(Trial.subject_id == subject_id, Trial.sha256 == sha256)
        .order_by(Trial.id)
        .limit(1)
    )
    if existing is not None:
        raise ApiProblem(
            409,
            f"subject {subject_id} already has this file (sha256 {sha256[:12]}...) as trial "
            f"{existing}; send allow_duplicate=true to store it again",
            type_="urn:reachlab:problem:duplicate-trial",
            title="Duplicate trial",
            extensions={"existing_trial_id": existing},
        )


@router.post(
    "",
    status_code=status.HTTP_201_CREATED,
    response_model=TrialDetail,
    dependencies=[WriteAccess],
)
async def upload_trial(
    caller: CallerDep,
    file: Annotated[UploadFile, File(description="C3D, Vicon CSV, TRC or plain CSV")],
    subject_id: Annotated[int, Form(ge=1, le=MAX_ID)],
    condition: Annotated[SafeStr | None, Form(max_length=100)] = None,
    static: Annotated[UploadFile | None, File(description="static calibration trial")] = None,
    marker_map: Annotated[
        str | None, Form(max_length=10_000, description='JSON, e.g. {"elbow": "RELB"}')
    ] = None,
    bar_distance: Annotated[float | None, Form(gt=0.0, le=5.0, description="m")] = None,
    up: Annotated[Literal[UpAxis, ""] | None, Form(description=f"{UP_DOC}; empty: null")] = None,
    arm: Annotated[Literal[ArmSide, ""] | None, Form(description=f"{ARM_DOC}; empty: null")] = (
        None
    ),
    onset_rule: Annotated[
        Literal[OnsetRule, ""] | None, Form(description=f"{ONSET_DOC}; empty: null")
    ] = None,
    task: Annotated[Literal[Task, ""] | None, Form(description=f"{TASK_DOC}; empty: null")] = None,
    allow_duplicate: Annotated[
        bool, Form(description="store a file this subject already has (else 409)")
    ] = False,
) -> Response:
    # Short database hops around the analysis, which holds no connection while it runs.
    mapping = _marker_map(marker_map)
    filename = _file_name(file, "upload")
    content = await file.read()
    digest = hashlib.sha256(content).hexdigest()

    def find_subject(session: Session) -> Subject | None:
        subject = session.get(Subject, subject_id)
        if subject is not None and not allow_duplicate:  # a duplicate costs no reading
            _refuse_duplicate(session, subject_id, digest)
        return subject

    subject = await run_in_session(find_subject)
    if subject is None:
        raise _unprocessable(f"subject_id {subject_id} does not exist")
    static_pair = None
    if static is not None:
        static_pair = (await static.read(), _file_name(static, "static"))
    trial = await run_in_threadpool(
        build_trial,
        subject,
        content,
        filename,
        static=static_pair,
        condition=condition,
        marker_map=mapping,
        bar_distance=bar_distance,
        up=up or None,
        arm=arm or None,
        onset_rule=onset_rule or None,
        task=task or None,
    )

    def save(session: Session) -> Response:
        # Under the subject's row lock: two uploads of one file at once store one, and a
        # subject deleted during the reading is said so (not a foreign-key error).
        if lock(session, Subject, subject_id) is None:
            raise _unprocessable(f"subject_id {subject_id} does not exist (deleted meanwhile)")
        if not allow_duplicate:
            _refuse_duplicate(session, subject_id, trial.sha256)
        session.add(trial)
        regroup_subject(session, subject_id)  # the new trial may join or split a posture group
        audit(session, caller, "create", "trial", trial.id, {"subject_id": subject_id})
        session.commit()
        return Response(
            json_bytes(TrialDetail, trial),
            status_code=status.HTTP_201_CREATED,
            media_type="application/json",
            headers={"Location": f"/trials/{trial.id}"},
        )

    return await run_in_session(save)


@router.get("", response_model=TrialList)
async def list_trials(
    request: Request,
    subject_id: Annotated[int | None, Query(ge=1, le=MAX_ID)] = None,
    condition: Annotated[SafeStr | None, Query(max_length=100)] = None,
    limit: Annotated[int, Query(ge=1, le=1000)] = 100,
    offset: Annotated[int, Query(ge=0, le=MAX_ID)] = 0,
) -> Response:
    query = select(Trial)
    if subject_id is not None:
        query = query.where(Trial.subject_id == subject_id)
    if condition is not None:  # the condition jobs use: the label, else the posture group
        query = query.where(
            or_(
                Trial.condition == condition,
                and_(Trial.condition.is_(None), Trial.posture_group == condition),
            )
        )

    def load(session: Session) -> bytes:
        total = session.scalar(select(func.count()).select_from(query.subquery())) or 0
        rows = session.scalars(query.order_by(Trial.id).limit(limit).offset(offset)).all()
        page = {"items": rows, "total": total, "limit": limit, "offset": offset}
        return json_bytes(TrialList, page)

    key = ("trials", subject_id, condition, limit, offset)
    return await cached_json(request, key, ("trials",), load)


@router.get("/{trial_id}", response_model=TrialDetail)
async def get_trial(request: Request, trial_id: TrialId) -> Response:
    # The stored analysis (~40 kB of JSON) goes out as the database's text: parsing it into
    # Python and writing it back was two thirds of this route's time.
    def load(session: Session) -> bytes:
        row = session.execute(
            select(Trial, cast(Trial.analysis, Text)).where(Trial.id == trial_id)
        ).first()
        if row is None:
            raise not_found("trial", trial_id)
        trial, analysis = row
        return json_bytes(TrialOut, trial, b'"analysis":' + analysis.encode())

    return await cached_json(request, ("trial", trial_id), ("trials",), load)


@router.get(
    "/{trial_id}/file",
    response_class=Response,
    responses={200: {"content": {"application/octet-stream": {}}, "description": "the bytes"}},
)
async def get_trial_file(
    trial_id: TrialId,
    caller: CallerDep,
    which: Annotated[str, Query(pattern="^(movement|static)$")] = "movement",
) -> Response:
    """The original uploaded file, byte for byte (``which=static`` for the static trial)."""

    def load(session: Session) -> tuple[bytes, str]:
        # One statement with the bytes: a lazy load of them after a concurrent delete found
        # no row (ObjectDeletedError, a 500).
        trial = session.scalar(
            select(Trial)
            .where(Trial.id == trial_id)
            .options(undefer(Trial.content), undefer(Trial.static_content))
        )
        if trial is None:
            raise not_found("trial", trial_id)
        if which == "static":
            if trial.static_content is None:
                raise not_found("static file of trial", trial_id)
            found = trial.static_content, trial.static_filename or "static"
        else:
            found = trial.content, trial.filename
        audit(session, caller, "read_file", "trial", trial_id, {"which": which})
        session.commit()
        return found

    content, name = await run_in_session(load)
    safe = name.replace('"', "_").encode("ascii", "replace").decode()
    return Response(
        content,
        media_type="application/octet-stream",
        headers={"Content-Disposition": f'attachment; filename="{safe}"'},
    )


@router.patch("/{trial_id}", response_model=TrialDetail, dependencies=[WriteAccess])
async def update_trial(trial_id: TrialId, body: TrialUpdate, caller: CallerDep) -> Response:
    """Relabel, or read the stored file(s) again with another vertical axis, arm, onset rule or
    marker map: one transaction; a reading that fails is a 422 and leaves the trial as it was."""

    def update(session: Session) -> Response:
        # The re-reading runs inside this hop: the row stays locked until its new fields land.
        trial = locked_trial(
            session, trial_id, undefer(Trial.content), undefer(Trial.static_content)
        )
        given = body.model_fields_set
        reading = ("up", "arm", "onset_rule", "marker_map")
        if given & set(reading):
            settings = {
                key: getattr(body, key) if key in given else getattr(trial, key) for key in reading
            }
            static = None
            if trial.static_content is not None:
                static = (trial.static_content, trial.static_filename or "static")
            fields = _reading(
                trial.subject,
                trial.content,
                trial.filename,
                static=static,
                bar_distance=trial.bar_distance,
                **settings,
            )  # raises before anything is assigned
            for key, value in fields.items():
                setattr(trial, key, value)
        if "condition" in given:
            trial.condition = _label(body.condition)
        regroup_subject(session, trial.subject_id)  # a relabel or a new start posture
        audit(session, caller, "update", "trial", trial_id, {"fields": sorted(given)})
        session.flush()
        out = json_response(TrialDetail, trial)  # under the lock: its deferred columns load
        session.commit()
        return out

    return await run_in_session(update)


@router.delete("/{trial_id}", status_code=status.HTTP_204_NO_CONTENT, dependencies=[WriteAccess])
async def delete_trial(trial_id: TrialId, caller: CallerDep) -> Response:
    def delete(session: Session) -> None:
        trial = locked_trial(session, trial_id)
        subject_id = trial.subject_id
        audit(session, caller, "delete", "trial", trial_id, {"subject_id": subject_id})
        session.delete(trial)
        regroup_subject(session, subject_id)
        session.commit()

    await run_in_session(delete)
    return Response(status_code=status.HTTP_204_NO_CONTENT)
