"""What the runners share: the job's subject and trials from the database, and the two
exceptions a runner raises to the task entry (``worker.tasks.run_part``)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session, undefer

from backend.models import Job, Subject, Trial


class JobFailed(Exception):
    """A permanent failure of the job (bad parameters, missing data): no retry."""


class NotReady(Exception):
    """The study's aggregate ran before every subject part finished: it runs again later."""


def subject_row(session: Session, job: Job) -> Subject | None:
    return session.get(Subject, job.subject_id) if job.subject_id is not None else None


def release(session: Session) -> None:
    """End the read transaction before a long library call: no connection idles in a
    transaction (holding locks and a snapshot) for the length of a solve."""
    session.commit()


def subject_trials(
    session: Session, subject_id: int | None, *load: Any, ids: list[int] | None = None
) -> list[Trial]:
    """The subject's trials by id: ``ids``, or all of them (each has a condition: its label, else
    its start-posture group, ``Trial.condition_used``).

    ``load`` names the deferred columns the caller reads (``Trial.analysis``, ``Trial.content``...).
    """
    query = select(Trial).where(Trial.subject_id == subject_id)
    query = query.where(Trial.id.in_(ids)) if ids else query
    return list(session.scalars(query.order_by(Trial.id).options(*(undefer(c) for c in load))))


def job_trials(session: Session, job: Job, *load: Any) -> list[Trial]:
    trials = subject_trials(session, job.subject_id, *load, ids=job.params.get("trial_ids"))
    if not trials:
        raise JobFailed(f"subject {job.subject_id} has no trials to fit")
    ungrouped = [t.id for t in trials if t.condition_used is None]
    if ungrouped:  # no label and no start posture to group by: never pooled silently
        raise JobFailed(f"trials {ungrouped} have no condition: give them a label")
    return trials


def by_condition(trials: list[Trial]) -> dict[str, list[dict]]:
    """The trials' stored analyses grouped by condition label, in the trials' order."""
    groups: dict[str, list[dict]] = {}
    for t in trials:
        groups.setdefault(t.condition_used or "", []).append(t.analysis)
    return groups


def measured_conditions(trials: list[Trial]) -> list[Any]:
    from reachlab.compare import measured_condition

    return [measured_condition(name, analyses) for name, analyses in by_condition(trials).items()]


def job_provenance(job: Job, trials: Sequence[Trial], parts: Sequence[dict] = ()) -> dict[str, Any]:
    """The result's provenance block (``reachlab.provenance``): the job's parameters, and of
    each trial its stored file's sha256, how it was read and the condition it formed.
    ``parts``: the blocks of the parts a study's aggregate combines (their inputs are its own)."""
    from backend.conditions import condition_trials
    from reachlab.provenance import provenance

    files = [
        {"file": t.filename, "trial_id": t.id, "sha256": t.sha256, "bytes": t.size,
         **({"static": t.static_filename, "static_sha256": t.static_sha256}
            if t.static_sha256 else {})}
        for t in trials
    ]  # fmt: skip
    settings = {
        str(t.id): {"onset_rule": t.onset_rule or "paper", "up": t.up, "arm": t.arm,
                    "marker_map": t.marker_map, "bar_distance": t.bar_distance}
        for t in trials
    }  # fmt: skip
    grouping: dict[str, Any] = {
        "rule": "the trial's label, else its start-posture group (reachlab.ioc.group_by_posture)",
        "conditions": condition_trials(trials),
    }
    for block in parts:
        files += block.get("inputs") or []
        settings.update(block.get("analysis") or {})
        grouping.setdefault("subjects", {}).update(
            {block.get("subject", "?"): block.get("grouping", {}).get("conditions")}
        )
    out = provenance(
        trials=files,
        seeds={"bootstrap": job.params.get("seed", 0), "starts": job.params.get("starts", 1)},
        analysis=settings,
        grouping=grouping,
        options=job.params,
    )
    out["job"] = {"id": job.id, "kind": job.kind, "subject_id": job.subject_id}
    return out
