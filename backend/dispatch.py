"""Job planning and enqueueing, shared by the API (new jobs) and the sweeper (lost jobs)."""

from __future__ import annotations

import logging
from collections.abc import Iterable
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.models import Job, JobPart

log = logging.getLogger("reachlab.dispatch")
RUN_PART = "reachlab.run_part"
# Kinds whose parts are long and many (a study's subjects, bootstrap resamples) go to the batch
# lane; everything a user waits for at the screen (simulate, compare, a single ioc) to the
# interactive lane, which has workers of its own.
BATCH_KINDS = frozenset({"study", "bootstrap"})


# The parts that assess a fit (reachlab.ioc.uncertainty): "<fit>/bootstrap/<k>" needs the fit,
# "<fit>/cross_validation" nothing (it refits per fold), "<fit>/assessment" all of them.  <fit> is
# "ioc" for an ioc job, "subject/<id>" for a study's subject.
ASSESSING = ("/bootstrap/", "/cross_validation", "/assessment")


def lane(kind: str, part: str = "") -> str:
    batch = kind in BATCH_KINDS or any(a in part for a in ASSESSING)
    return "batch" if batch else "interactive"


def assessment_parts(fit: str, params: dict[str, Any]) -> list[str]:
    """The parts that assess the fit part ``fit`` as ``params`` ask (none by default)."""
    parts = [f"{fit}/bootstrap/{k}" for k in range(int(params.get("bootstrap") or 0))]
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
    fit, sep, _ = part.rpartition("/bootstrap/")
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
    the job stays queued in the table and the sweeper sends it again later.
    """
    from celery import group

    from backend.settings import get_settings
    from worker.celery_app import app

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
        log.warning("could not enqueue job %s (%s); the sweeper will retry", job_id, exc)
        return False
    return True


def unfinished_parts(session: Session, job_id: int) -> list[str]:
    rows = session.scalars(
        select(JobPart.part).where(
            JobPart.job_id == job_id, JobPart.status.in_(("queued", "running"))
        )
    )
    return list(rows)
