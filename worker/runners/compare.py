"""compare: every model against the subject's trials (``reachlab.compare``)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from sqlalchemy.orm import Session

from backend.conditions import condition_trials
from backend.models import Job, JobPart, Trial
from backend.science import side_of, subject_model
from backend.settings import get_settings
from worker.runners.common import (
    job_provenance,
    job_trials,
    measured_conditions,
    release,
    subject_row,
)


def run(
    session: Session,
    job: Job,
    part: JobPart,
    *,
    progress: Callable[[dict], None],
    should_stop: Callable[[], bool],
) -> dict[str, Any]:
    from reachlab.compare import compare_models

    p = job.params
    trials = job_trials(session, job, Trial.analysis)
    side = side_of(t.analysis for t in trials)  # a left-arm reach: the left arm's lengths
    subject = subject_model(subject_row(session, job), side=side)
    measured = measured_conditions(trials)
    release(session)
    out = compare_models(
        subject,
        measured,
        models=p.get("models"),
        target=p["target"],
        nodes=p.get("nodes"),
        bar_cost_models=p.get("bar_cost_models") or (),
        bar_step=p.get("bar_step", 0.03),
        progress=progress,
        should_stop=should_stop,
        max_wall_time=get_settings().solve_max_wall_time,
    )
    out["trial_ids"] = [t.id for t in trials]
    out["condition_trials"] = condition_trials(trials)
    out["provenance"] = job_provenance(job, trials)
    return out
