"""The stale-job sweeper: re-enqueues the parts of jobs that went silent.

Two clocks, every ``REACHLAB_SWEEP_INTERVAL`` s:

- a running part whose heartbeat (``worker.heartbeat``, every few seconds while it computes) is
  older than ``REACHLAB_PART_STALE_AFTER`` s lost its worker (kill -9, power loss, a machine
  gone for good): that part is sent again, minutes after the loss, whatever the task time limit;
- a job is stale when it is queued or running and its heartbeat is older than
  ``REACHLAB_STALE_AFTER`` seconds (its message was lost with a Redis restart, or it was created
  while the broker was down): its unfinished parts are sent again.

Every worker runs the loop; the conditional UPDATE on the heartbeat lets only one of them claim
a given part or job per period.
"""

from __future__ import annotations

import logging
import threading
from datetime import timedelta

from sqlalchemy import func, select, update

from backend.db import new_session
from backend.dispatch import enqueue, unfinished_parts
from backend.models import Job, JobPart, utcnow
from backend.settings import get_settings

log = logging.getLogger("reachlab.sweeper")


def sweep() -> list[int]:
    """One pass; returns the ids of the jobs re-enqueued."""
    settings = get_settings()
    now = utcnow()
    cutoff = now - timedelta(seconds=settings.stale_after)
    swept = []
    with new_session() as session:
        stale = session.scalars(
            select(Job.id).where(
                Job.status.in_(("queued", "running")),
                Job.heartbeat_at < cutoff,
                Job.cancel_requested.is_(False),
            )
        ).all()
        for job_id in stale:
            claimed = session.execute(
                update(Job)
                .where(Job.id == job_id, Job.heartbeat_at < cutoff)
                .values(heartbeat_at=now)
            )
            session.commit()
            if claimed.rowcount != 1:
                continue  # another worker's sweeper took it
            parts = unfinished_parts(session, job_id)
            if enqueue(job_id, parts):
                log.warning("re-enqueued stale job %s (%d parts)", job_id, len(parts))
                swept.append(job_id)
    return swept


def sweep_parts() -> list[tuple[int, str]]:
    """One pass over running parts; returns the (job id, part) of those sent again."""
    now = utcnow()
    cutoff = now - timedelta(seconds=get_settings().part_stale_after)
    last_beat = func.coalesce(JobPart.heartbeat_at, JobPart.started_at)  # rows from before 0003
    swept = []
    with new_session() as session:
        stale = session.execute(
            select(JobPart.id, JobPart.job_id, JobPart.part, JobPart.worker)
            .join(Job, Job.id == JobPart.job_id)
            .where(
                JobPart.status == "running",
                last_beat < cutoff,
                Job.status.in_(("queued", "running")),
                Job.cancel_requested.is_(False),
            )
        ).all()
        for part_id, job_id, part, worker in stale:
            # The claim restarts the part's clock: sent once per part_stale_after, not per sweep.
            claimed = session.execute(
                update(JobPart)
                .where(JobPart.id == part_id, JobPart.status == "running", last_beat < cutoff)
                .values(heartbeat_at=now)
            )
            session.commit()
            if claimed.rowcount != 1:
                continue  # another worker's sweeper took it, or it just finished
            if enqueue(job_id, [part]):
                log.warning("re-sent job %s part %s: no heartbeat from %s", job_id, part, worker)
                swept.append((job_id, part))
    return swept


def recover_own(hostname: str) -> list[int]:
    """At start-up: parts still 'running' under this worker's node name died with its previous
    incarnation (kill -9, power loss); send them again now instead of waiting for the sweep."""
    with new_session() as session:
        rows = session.execute(
            select(JobPart.job_id, JobPart.part)
            .join(Job, Job.id == JobPart.job_id)
            .where(
                JobPart.status == "running",
                JobPart.worker == hostname,
                Job.status.in_(("queued", "running")),
                Job.cancel_requested.is_(False),
            )
        ).all()
        jobs: dict[int, list[str]] = {}
        for job_id, part in rows:
            jobs.setdefault(job_id, []).append(part)
        for job_id, parts in jobs.items():
            session.execute(update(Job).where(Job.id == job_id).values(heartbeat_at=utcnow()))
            session.commit()
            if enqueue(job_id, parts):
                log.warning("recovered job %s parts %s from a previous %s", job_id, parts, hostname)
    return list(jobs)


def start_sweeper_thread(hostname: str | None = None) -> threading.Thread:
    interval = get_settings().sweep_interval

    def loop() -> None:
        stop = threading.Event()
        if hostname:
            try:
                recover_own(hostname)
            except Exception:
                log.exception("recovery of %s's parts failed", hostname)
        while not stop.wait(interval):
            for one in (sweep_parts, sweep):
                try:
                    one()
                except Exception:  # keep sweeping through DB or broker outages
                    log.exception("%s failed", one.__name__)

    thread = threading.Thread(target=loop, name="reachlab-sweeper", daemon=True)
    thread.start()
    return thread
