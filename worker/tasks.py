"""The Celery task entry: claim a part, run its kind's runner (``worker.runners``), store the result
and the progress.

One task runs one part of a job (``run_part(job_id, part)``).  It is idempotent on
``(job_id, part)``: a part already done is skipped, and the unique constraint on results makes a
second row impossible when two deliveries race (a redelivery after ``kill -9``, a sweep).
"""

from __future__ import annotations

import logging
import math
import time
from typing import Any

from celery.exceptions import TimeLimitExceeded
from sqlalchemy import case, func, select, update
from sqlalchemy.exc import IntegrityError, OperationalError
from sqlalchemy.orm import Session

from backend.db import new_session
from backend.dispatch import enqueue, prerequisites
from backend.models import TERMINAL, Job, JobPart, Result, utcnow
from backend.science import jsonable
from backend.settings import get_settings
from reachlab.errors import ReachlabError
from worker.celery_app import app
from worker.heartbeat import part_heartbeat
from worker.outcomes import record_outcome
from worker.runners import KINDS
from worker.runners.common import JobFailed, NotReady

log = logging.getLogger("reachlab.worker")


class Cancelled(Exception):
    """The job row asks to stop."""


# --- small database helpers (each its own short transaction) -----------------------------


def _lock_job(session: Session, job_id: int) -> None:
    """Lock the job row first, as the API's routes do (backend/rows.py: subject, trials, job,
    then its parts): a worker transaction that updated a part before its job deadlocked with
    a cancel that holds the job and waits for the parts."""
    session.execute(select(Job.id).where(Job.id == job_id).with_for_update())


def _cancelled(session: Session, job_id: int) -> bool:
    row = session.execute(select(Job.status, Job.cancel_requested).where(Job.id == job_id)).first()
    return row is None or row.cancel_requested or row.status in TERMINAL


def _fail_job(job_id: int, part: str, message: str) -> None:
    with new_session() as s:
        now = utcnow()
        _lock_job(s, job_id)
        s.execute(
            update(JobPart)
            .where(JobPart.job_id == job_id, JobPart.part == part)
            .values(status="failed", finished_at=now)
        )
        s.execute(
            update(Job)
            .where(Job.id == job_id, Job.status.in_(("queued", "running")))
            .values(status="failed", error=message[:10_000], finished_at=now, heartbeat_at=now)
        )
        s.commit()


def _mark_part(job_id: int, part: str, status: str) -> None:
    with new_session() as s:
        s.execute(
            update(JobPart)
            .where(
                JobPart.job_id == job_id,
                JobPart.part == part,
                JobPart.status.in_(("queued", "running")),
            )
            .values(status=status, finished_at=utcnow())
        )
        s.commit()


def _num(value: Any, kind: type) -> Any:
    try:
        out = kind(value)
    except (TypeError, ValueError, OverflowError):
        return None
    return out if kind is int or math.isfinite(out) else None


def clean_progress(info: dict[str, Any]) -> dict[str, Any]:
    """The library's progress dict in the API's shape (fraction, message, iteration, phi)."""
    fraction = _num(info.get("fraction"), float)
    return {
        "fraction": min(1.0, max(0.0, fraction)) if fraction is not None else 0.0,
        "message": str(info.get("message") or "")[:500],
        "iteration": _num(info.get("iteration"), int),
        "phi": _num(info.get("phi"), float),
    }


def _set_progress(job_id: int, progress: dict[str, Any]) -> None:
    try:
        with new_session() as s:
            s.execute(
                update(Job)
                .where(Job.id == job_id, Job.status == "running")
                .values(progress=clean_progress(progress), heartbeat_at=utcnow())
            )
            s.commit()
    except Exception:  # progress is best effort: never let it break the computation
        log.exception("progress of job %s not recorded", job_id)


class _Throttle:
    """Calls ``fn`` at most every ``interval`` seconds (progress writes, cancellation reads)."""

    def __init__(self, interval: float) -> None:
        self.interval = interval
        self.last = float("-inf")

    def due(self) -> bool:
        now = time.monotonic()
        if now - self.last >= self.interval:
            self.last = now
            return True
        return False


# --- the task -------------------------------------------------------------------------------


def _claim(session: Session, job_id: int, part: str, host: str) -> int | None:
    """Mark the part running and count the attempt; None when there is nothing to do."""
    now = utcnow()
    _lock_job(session, job_id)
    claimed = session.execute(
        update(JobPart)
        .where(
            JobPart.job_id == job_id,
            JobPart.part == part,
            JobPart.status.in_(("queued", "running")),
        )
        .values(
            attempts=JobPart.attempts + 1,
            status="running",
            worker=host,
            started_at=now,
            heartbeat_at=now,
        )
    )
    if claimed.rowcount == 0:
        session.rollback()
        return None
    attempts = session.scalar(
        select(JobPart.attempts).where(JobPart.job_id == job_id, JobPart.part == part)
    )
    session.execute(
        update(Job)
        .where(Job.id == job_id, Job.status.in_(("queued", "running")))
        .values(
            status="running",
            started_at=func.coalesce(Job.started_at, now),
            worker=host,
            heartbeat_at=now,
            attempts=case((Job.attempts < attempts, attempts), else_=Job.attempts),
        )
    )
    session.commit()
    return attempts


def _store(job_id: int, part: JobPart, kind: str, payload: dict[str, Any], host: str) -> None:
    """Result row + part done + job counter in one transaction; a duplicate is a no-op."""
    with new_session() as s:
        now = utcnow()
        _lock_job(s, job_id)
        if _cancelled(s, job_id):
            s.rollback()
            _mark_part(job_id, part.part, "cancelled")
            return
        s.add(
            Result(
                job_id=job_id,
                part=part.part,
                kind=kind,
                model=part.model,
                condition=part.condition,
                payload=jsonable(payload),
                worker=host,
            )
        )
        stored = True
        try:
            s.flush()
        except IntegrityError:
            s.rollback()  # another delivery stored it first: keep that one
            log.info("job %s part %s: result already stored", job_id, part.part)
            stored = False
        s.execute(
            update(JobPart)
            .where(JobPart.job_id == job_id, JobPart.part == part.part)
            .values(status="done", finished_at=now)
        )
        done = (
            select(func.count())
            .select_from(JobPart)
            .where(JobPart.job_id == job_id, JobPart.status == "done")
            .scalar_subquery()
        )
        s.execute(update(Job).where(Job.id == job_id).values(parts_done=done, heartbeat_at=now))
        job = s.get(Job, job_id)
        assert job is not None
        s.refresh(job)
        if stored:  # a duplicate delivery was counted by the first one
            record_outcome(job, part.part, payload)
        fraction = job.parts_done / job.parts_total if job.parts_total else 1.0
        if job.status == "running":
            job.progress = {
                **(job.progress or {}),
                "fraction": fraction,
                "message": f"{job.parts_done}/{job.parts_total} parts done (last: {part.part})",
            }
        s.execute(
            update(Job)
            .where(Job.id == job_id, Job.status == "running", Job.parts_done >= Job.parts_total)
            .values(status="succeeded", finished_at=now, error=None)
        )
        s.commit()


class PartTask(app.Task):  # type: ignore[name-defined,misc]
    """Fails the job when a part's task fails outside its own handling: the hard time limit
    (this hook then runs in the worker's main process, the pool process being killed) or a
    database error that outlived its retries."""

    def on_failure(self, exc: Exception, task_id: str, args: Any, kwargs: Any, einfo: Any) -> None:
        if len(args) < 2:
            return
        job_id, part = args[0], args[1]
        if isinstance(exc, TimeLimitExceeded):
            limit = get_settings().task_time_limit
            message = f"{part}: killed at the hard time limit ({limit} s)"
        else:
            message = f"{part}: {type(exc).__name__}: {exc}"
        try:
            _fail_job(job_id, part, message)
        except Exception:  # the database may be what failed: the sweeper takes over
            log.exception("could not record the failure of job %s part %s", job_id, part)


@app.task(
    name="reachlab.run_part",
    base=PartTask,
    bind=True,
    autoretry_for=(OperationalError,),
    retry_backoff=2,
    max_retries=3,
)
def run_part(self: Any, job_id: int, part_key: str) -> str:
    settings = get_settings()
    # The Celery node name (unique per worker): a restarted worker of the same name knows that
    # parts still marked running under it died with its previous incarnation.
    host = self.request.hostname or "unknown"
    with new_session() as session:
        job = session.get(Job, job_id)
        if job is None:
            return "no such job"
        if job.status in TERMINAL or job.cancel_requested:
            if job.status == "cancelled" or job.cancel_requested:
                _mark_part(job_id, part_key, "cancelled")
            return "skipped"
        attempts = _claim(session, job_id, part_key, host)
        if attempts is None:
            return "already done"
        if attempts > settings.max_attempts:
            _fail_job(
                job_id,
                part_key,
                f"part {part_key} was started {attempts - 1} times without finishing "
                "(worker lost each time); giving up",
            )
            return "gave up"
        session.refresh(job)
        part = session.scalars(
            select(JobPart).where(JobPart.job_id == job_id, JobPart.part == part_key)
        ).one()
        runner = KINDS.get(job.kind)
        if runner is None:
            _fail_job(job_id, part_key, f"job kind {job.kind!r} is not available in this worker")
            return "failed"

        write_due, stop_due = _Throttle(0.5), _Throttle(1.0)
        stop_flag = False
        timed_out = False
        limit = settings.task_time_limit
        deadline = time.monotonic() + limit - max(2.0, 0.1 * limit)

        total, done_before = max(job.parts_total or 1, 1), job.parts_done or 0

        def progress(info: dict[str, Any]) -> None:
            if write_due.due():
                if total > 1:  # a fan-out job: this part's fraction is a share of the whole
                    share = min(1.0, float(info.get("fraction") or 0.0))
                    info = {
                        **info,
                        "fraction": min(1.0, (done_before + share) / total),
                        "message": f"{part_key}: {info.get('message', '')}",
                    }
                _set_progress(job_id, info)

        def should_stop() -> bool:
            nonlocal stop_flag, timed_out
            if not stop_flag and time.monotonic() > deadline:
                stop_flag = timed_out = True  # stop cleanly before the hard time limit
            if not stop_flag and stop_due.due():
                try:
                    with new_session() as s:
                        stop_flag = _cancelled(s, job_id)
                except Exception:  # the database is away: keep computing, ask again later
                    log.exception("cancellation check of job %s failed", job_id)
            return stop_flag

        waiting = False  # sent before its prerequisites were done (a sweep re-sends them all)
        try:
            with part_heartbeat(job_id, part_key):  # the sweeper's sign that this part lives
                if not _prerequisites_done(session, job_id, part_key):
                    waiting = True
                    raise NotReady
                payload = runner(session, job, part, progress=progress, should_stop=should_stop)
        except NotReady:
            with new_session() as s:  # back to the queue: its last prerequisite sends it
                s.execute(
                    update(JobPart)
                    .where(JobPart.job_id == job_id, JobPart.part == part_key)
                    .values(status="queued", attempts=JobPart.attempts - 1)
                )
                s.commit()
                # its last prerequisite may have finished while this part was claimed (and so
                # not sent it): send it now rather than wait for the sweeper
                statuses = _part_statuses(s, job_id)
            if waiting and all(statuses[p] == "done" for p in prerequisites(part_key, statuses)):
                enqueue(job_id, [part_key], job.kind)
            return "not ready"
        except (ReachlabError, JobFailed) as exc:
            _fail_job(job_id, part_key, f"{part_key}: {exc}")
            return "failed"
        except OperationalError:
            raise  # the database went away: Celery retries (bounded)
        except Exception as exc:
            log.exception("job %s part %s crashed", job_id, part_key)
            _fail_job(job_id, part_key, f"{part_key}: internal error {type(exc).__name__}: {exc}")
            return "failed"
    if timed_out:
        _fail_job(job_id, part_key, f"{part_key}: stopped at the task time limit ({limit} s)")
        return "failed"
    if stop_flag:
        _mark_part(job_id, part_key, "cancelled")
        return "cancelled"
    _store(job_id, part, job.kind, payload, host)
    _send_ready(job_id, part_key, job.kind)
    return "done"


def _part_statuses(session: Session, job_id: int) -> dict[str, str]:
    rows = session.execute(select(JobPart.part, JobPart.status).where(JobPart.job_id == job_id))
    return dict(rows.tuples().all())


def _prerequisites_done(session: Session, job_id: int, part_key: str) -> bool:
    """False for a part sent before its prerequisites are done: it goes back to the queue and
    the last prerequisite sends it again."""
    statuses = _part_statuses(session, job_id)
    return all(statuses[p] == "done" for p in prerequisites(part_key, statuses))


def _send_ready(job_id: int, finished: str, kind: str) -> None:
    """Send the queued parts that waited for ``finished`` and have all their prerequisites
    done now (two last prerequisites may both send one: a part is idempotent)."""
    with new_session() as s:
        statuses = _part_statuses(s, job_id)
    ready = []
    for part, status in statuses.items():
        needs = prerequisites(part, statuses)
        if status == "queued" and finished in needs and all(statuses[p] == "done" for p in needs):
            ready.append(part)
    if ready:
        enqueue(job_id, ready, kind)
