"""The stale-job sweeper: re-enqueues the parts of jobs that went silent.

The outbox, every pass (at least every ``OUTBOX_INTERVAL`` s): a job whose first tasks never
reached the broker (``Job.unsent``: it was down, or the API died after the commit) is sent as
soon as the broker answers again (``sweep_outbox``), not once it is stale.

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
import time
from datetime import datetime, timedelta

from sqlalchemy import func, select, update

from backend.db import new_session
from backend.dispatch import enqueue, initial_parts, mark_sent, unfinished_parts
from backend.models import Job, JobPart, utcnow
from backend.settings import get_settings

log = logging.getLogger("reachlab.sweeper")
OUTBOX_GRACE = 5.0  # s a new job is left to its API's own send
OUTBOX_INTERVAL = 2.0  # s between outbox passes (at most; the sweep interval when shorter)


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


def sweep_outbox() -> list[int]:
    """One pass over the outbox (jobs whose first tasks never reached the broker: it was down
    when the API sent them, or the API died in between); returns the ids of the jobs sent.

    A job younger than ``OUTBOX_GRACE`` s may still be in its API's hands; the claim (its
    heartbeat) gives it as long again before the next attempt.  The first failure ends the
    pass: the broker is still down, and each attempt waits for its connect timeout."""
    now = utcnow()
    cutoff = now - timedelta(seconds=OUTBOX_GRACE)
    sent = []
    with new_session() as session:
        waiting = session.execute(
            select(Job.id, Job.kind)
            .where(
                Job.unsent,
                Job.status == "queued",
                Job.cancel_requested.is_(False),
                Job.heartbeat_at < cutoff,
            )
            .order_by(Job.id)
        ).all()
        for job_id, kind in waiting:
            claimed = session.execute(
                update(Job)
                .where(Job.id == job_id, Job.unsent, Job.heartbeat_at < cutoff)
                .values(heartbeat_at=now)
            )
            session.commit()
            if claimed.rowcount != 1:
                continue  # another worker's sweeper took it, or its API sent it
            if not enqueue(job_id, initial_parts(kind, unfinished_parts(session, job_id)), kind):
                break
            mark_sent(session, job_id)
            log.warning("sent job %s from the outbox", job_id)
            sent.append(job_id)
    return sent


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


def recover_own(hostname: str, booted_at: datetime | None = None) -> dict[int, list[str]]:
    """At start-up: parts still 'running' under this worker's node name died with its previous
    incarnation (kill -9, power loss); send them again now instead of waiting for the sweep.
    Parts started at or after ``booted_at`` are this incarnation's own (it consumes from the
    queue while this runs): they are left alone.  Returns the parts sent, by job."""
    with new_session() as session:
        rows = session.execute(
            select(JobPart.job_id, JobPart.part)
            .join(Job, Job.id == JobPart.job_id)
            .where(
                JobPart.status == "running",
                JobPart.worker == hostname,
                Job.status.in_(("queued", "running")),
                Job.cancel_requested.is_(False),
                *([JobPart.started_at < booted_at] if booted_at is not None else []),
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
    return jobs


def start_sweeper_thread(
    hostname: str | None = None, booted_at: datetime | None = None
) -> threading.Thread:
    interval = get_settings().sweep_interval
    tick = min(interval, OUTBOX_INTERVAL)  # the outbox on every pass, the rest every interval

    def loop() -> None:
        stop = threading.Event()
        if hostname:
            try:
                recover_own(hostname, booted_at)
            except Exception:
                log.exception("recovery of %s's parts failed", hostname)
        last = time.monotonic()
        while not stop.wait(tick):
            due = time.monotonic() - last >= interval - 1e-3
            if due:
                last = time.monotonic()
            for one in (sweep_outbox, sweep_parts, sweep) if due else (sweep_outbox,):
                try:
                    one()
                except Exception:  # keep sweeping through DB or broker outages
                    log.exception("%s failed", one.__name__)

    thread = threading.Thread(target=loop, name="reachlab-sweeper", daemon=True)
    thread.start()
    return thread
