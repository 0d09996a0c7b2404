"""A running part's heartbeat: proof of life written from a thread while the part computes.

``part_heartbeat(job_id, part)`` writes ``job_parts.heartbeat_at`` (and the job's own
``heartbeat_at``) every ``heartbeat_interval`` s.  The thread lives in the process that runs the
part, so a kill -9 of the worker or its pool process stops it with the computation: the
sweeper (``worker.sweeper.sweep_parts``) then sees the part silent and sends it again after
``part_stale_after`` s, minutes before the broker's visibility timeout or the job-level
``stale_after`` would.  The library's long calls release the GIL often enough for the thread
to run (an IPOPT solve of 8 s: beats at most 0.5 s late).
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Iterator
from contextlib import contextmanager

from sqlalchemy import update

from backend.db import new_session
from backend.models import Job, JobPart, utcnow
from backend.settings import get_settings

log = logging.getLogger("reachlab.heartbeat")


def beat(job_id: int, part: str) -> None:
    """One heartbeat of a running part (and its job) in a short transaction: the job row
    first, in the routes' lock order (a part first deadlocked with a cancel)."""
    now = utcnow()
    with new_session() as s:
        s.execute(
            update(Job).where(Job.id == job_id, Job.status == "running").values(heartbeat_at=now)
        )
        s.execute(
            update(JobPart)
            .where(JobPart.job_id == job_id, JobPart.part == part, JobPart.status == "running")
            .values(heartbeat_at=now)
        )
        s.commit()


@contextmanager
def part_heartbeat(job_id: int, part: str, interval: float | None = None) -> Iterator[None]:
    """Beats every ``interval`` s (``heartbeat_interval``) for as long as the block runs."""
    every = interval or get_settings().heartbeat_interval
    stop = threading.Event()

    def loop() -> None:
        while not stop.wait(every):
            try:
                beat(job_id, part)
            except Exception:  # the database is away: beat again later, never stop the part
                log.exception("heartbeat of job %s part %s not recorded", job_id, part)

    thread = threading.Thread(target=loop, name=f"heartbeat-{job_id}-{part}", daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join(timeout=every + 10)
