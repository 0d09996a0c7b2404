"""The stale-job sweeper: re-enqueues the parts of jobs that went silent.

A job is stale when it is queued or running and its heartbeat is older than
``REACHLAB_STALE_AFTER`` seconds (its message was lost with a Redis restart, or its worker died
entirely and the broker has not redelivered).  Every worker runs the loop; the conditional
UPDATE on the heartbeat lets only one of them claim a given job per period.
"""

from __future__ import annotations

import logging
import threading
from datetime import timedelta
from typing import Any

from sqlalchemy import select, update

from backend.db import new_session
from backend.dispatch import enqueue, unfinished_parts
from backend.models import Job, utcnow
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


def start_sweeper_thread(app: Any) -> threading.Thread:
    interval = get_settings().sweep_interval

    def loop() -> None:
        stop = threading.Event()
        while not stop.wait(interval):
            try:
                sweep()
            except Exception:  # keep sweeping through DB or broker outages
                log.exception("sweep failed")

    thread = threading.Thread(target=loop, name="reachlab-sweeper", daemon=True)
    thread.start()
    return thread
