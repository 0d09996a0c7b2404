"""The job queue, shared by the API (new jobs), the workers (a study's aggregate) and the sweeper
(lost jobs): the Celery app, the lanes, and enqueueing.

The Celery app is built here, not in ``worker/``, so that enqueueing never imports the worker's
modules (``worker.celery_app`` is only the ``celery -A`` entry point and its signal handlers).

Reliability settings (engineering notes): late acks plus reject-on-worker-lost so that a killed
task is redelivered, prefetch 1 for long tasks, a hard time limit below the broker's visibility
timeout (no second delivery of a task that is still running), and a stale-job sweeper, slower
than both, running in every worker (``worker.sweeper``).  No result backend: the jobs table holds
status, progress and results.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable
from functools import cache
from typing import Any

from celery import Celery, group
from kombu import Queue
from sqlalchemy import select, update
from sqlalchemy.orm import Session

from backend.models import Job, JobPart
from backend.settings import Settings, get_settings

log = logging.getLogger("reachlab.dispatch")
RUN_PART = "reachlab.run_part"
# Kinds whose parts are long and many (a study's subjects, bootstrap resamples) go to the batch
# lane; everything a user waits for at the screen (simulate, compare, a single ioc) to the
# interactive lane, which has workers of its own.
BATCH_KINDS = frozenset({"study", "bootstrap"})


# The parts that assess a fit (reachlab.ioc.uncertainty): "<fit>/bootstrap/<k>" and
# "<fit>/bias/<k>" need the fit, "<fit>/cross_validation" nothing (it refits per fold),
# "<fit>/assessment" all of them.  <fit> is "ioc" for an ioc job, "subject/<id>" for a study's
# subject.
ASSESSING = ("/bootstrap/", "/bias/", "/cross_validation", "/assessment")


def lane(kind: str, part: str = "") -> str:
    batch = kind in BATCH_KINDS or any(a in part for a in ASSESSING)
    return "batch" if batch else "interactive"


def assessment_parts(fit: str, params: dict[str, Any]) -> list[str]:
    """The parts that assess the fit part ``fit`` as ``params`` ask (none by default)."""
    parts = [f"{fit}/bootstrap/{k}" for k in range(int(params.get("bootstrap") or 0))]
    parts += [f"{fit}/bias/{k}" for k in range(int(params.get("bias") or 0))]
    if params.get("cross_validate"):
        parts.append(f"{fit}/cross_validation")
    return [*parts, f"{fit}/assessment"] if parts else []


def plan_parts(kind: str, params: dict[str, Any]) -> list[tuple[str, str | None, str | None]]:
    """(part key, model, condition) of each unit of work.  A simulation fans out per model x
    condition, a study per subject (then one aggregate part, sent when those are done); an ioc
    fit or a study subject asked for an assessment fans out its bootstrap resamples."""
    if kind == "simulate":
        return [(f"{m}/{c}", m, c) for m in params["models"] for c in params["conditions"]]
    if kind == "study":
        keys = []
        for i in params["subject_ids"]:
            keys += [f"subject/{i}", *assessment_parts(f"subject/{i}", params)]
        return [(k, None, None) for k in [*keys, "aggregate"]]
    keys = [kind, *assessment_parts(kind, params)] if kind == "ioc" else [kind]
    return [(k, None, None) for k in keys]


def prerequisites(part: str, parts: Iterable[str]) -> list[str]:
    """The parts that must be done before ``part`` runs (among the job's ``parts``)."""
    if part == "aggregate":
        return [p for p in parts if p != "aggregate"]
    for each in ("/bootstrap/", "/bias/"):
        fit, sep, _ = part.rpartition(each)
        if sep:
            return [fit]
    if part.endswith("/assessment"):
        fit = part.removesuffix("/assessment")
        return [p for p in parts if p == fit or (p.startswith(fit + "/") and p != part)]
    return []


def initial_parts(kind: str, parts: list[str]) -> list[str]:
    """The parts sent at once: those without prerequisites (a study's aggregate waits for its
    subjects, a bootstrap resample for its fit)."""
    return [p for p in parts if not prerequisites(p, parts)] or parts


def enqueue(job_id: int, parts: Iterable[str], kind: str | None = None) -> bool:
    """Send one task per part as a Celery group (no chord: the DB counts finished parts), on the
    queue of the part's lane (read from the jobs table when ``kind`` is not given).

    Called only after the job row is committed.  Returns False when the broker is unreachable:
    the job stays queued in the table and the sweeper sends it again (a new job at its next
    pass: it is in the outbox, ``Job.unsent``, until ``mark_sent``; others once stale).
    """
    app = celery_app()
    parts = list(parts)
    if not parts:
        return True
    if kind is None:
        from backend.db import new_session

        with new_session() as session:
            kind = session.scalar(select(Job.kind).where(Job.id == job_id)) or ""
    settings = get_settings()
    sigs = [
        app.signature(RUN_PART, args=(job_id, p), queue=settings.queue_name(lane(kind, p)))
        for p in parts
    ]
    try:
        group(sigs).apply_async()
    except Exception as exc:  # broker down: not fatal, the row is the job
        log.warning("could not enqueue job %s (%s); the sweeper will send it", job_id, exc)
        return False
    return True


def mark_sent(session: Session, job_id: int) -> None:
    """Take the job out of the outbox: its first tasks are with the broker."""
    session.execute(update(Job).where(Job.id == job_id, Job.unsent).values(unsent=False))
    session.commit()


def unfinished_parts(session: Session, job_id: int) -> list[str]:
    rows = session.scalars(
        select(JobPart.part).where(
            JobPart.job_id == job_id, JobPart.status.in_(("queued", "running"))
        )
    )
    return list(rows)


def broker_options(settings: Settings) -> dict[str, Any]:
    if settings.broker_url.startswith("filesystem"):
        # kombu's filesystem transport: one folder of message files shared by API and worker.
        folder = settings.broker_folder.resolve()
        for sub in ("queue", "processed"):
            (folder / sub).mkdir(parents=True, exist_ok=True)
        return {
            "data_folder_in": str(folder / "queue"),
            "data_folder_out": str(folder / "queue"),
            "processed_folder": str(folder / "processed"),
            "store_processed": False,
            "polling_interval": 0.2,
        }
    return {
        "visibility_timeout": settings.visibility_timeout,
        "socket_connect_timeout": 3,
        "socket_timeout": 10,
    }


def make_app(settings: Settings | None = None) -> Celery:
    settings = settings or get_settings()
    app = Celery("reachlab", broker=settings.broker_url, include=["worker.tasks"])
    app.conf.update(
        broker_transport_options=broker_options(settings),
        broker_connection_retry_on_startup=True,
        broker_connection_timeout=3,
        # Two lanes (lane above): a worker consumes REACHLAB_WORKER_QUEUES' lanes.
        task_default_queue=settings.queue_name("interactive"),
        task_queues=[Queue(name, routing_key=name) for name in settings.consumed_queues],
        task_serializer="json",
        accept_content=["json"],
        task_ignore_result=True,
        result_backend=None,
        task_acks_late=True,
        task_reject_on_worker_lost=True,
        # No soft limit: its exception can land in the middle of a database call (seen: a
        # psycopg connection left mid-query).  Long library calls stop through should_stop at
        # a deadline instead (worker.tasks); the hard limit is the backstop.
        task_time_limit=settings.task_time_limit,
        worker_prefetch_multiplier=1,
        worker_send_task_events=False,
        # Publishing while the broker is down must not hang an API request: the job row is
        # committed already and the sweeper enqueues it once the broker is back.
        task_publish_retry_policy={
            "max_retries": 2,
            "interval_start": 0,
            "interval_step": 0.5,
            "interval_max": 1,
        },
        broker_pool_limit=10,
        timezone="UTC",
    )
    return app


@cache
def celery_app() -> Celery:
    """The process's Celery app, built on first use from the settings of that moment (the API
    and the worker share it: ``worker.celery_app.app`` is this object)."""
    return make_app()
