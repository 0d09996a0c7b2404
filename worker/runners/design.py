"""design: which recordings would tell rival cost mixes apart (``reachlab.design``)."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

from sqlalchemy.orm import Session

from backend.models import Job, JobPart, Trial
from backend.science import subject_model
from backend.settings import get_settings
from worker.runners.common import (
    job_provenance,
    measured_conditions,
    release,
    subject_row,
    subject_trials,
)


def run(
    session: Session,
    job: Job,
    part: JobPart,
    *,
    progress: Callable[[dict], None],
    **_: Any,
) -> dict[str, Any]:
    from reachlab.design import Noise, design, workspace_grid

    p = job.params
    subject = subject_model(subject_row(session, job))
    trials: list[Trial] = []
    noise = None
    if p.get("noise_mm") is not None:
        noise = Noise(sd_m=p["noise_mm"] / 1000.0, source=f"stated: {p['noise_mm']:g} mm")
    elif job.subject_id is not None:
        # a study's residuals: the subject's grouped trials about their conditions' mean paths
        trials = [
            t
            for t in subject_trials(session, job.subject_id, Trial.analysis)
            if t.condition_used is not None
        ]
        conds = measured_conditions(trials) if trials else []
        if any(len(c.paths) >= 2 for c in conds):
            noise = Noise.from_conditions(conds)
    release(session)
    if p.get("floor_mm"):
        noise = dataclasses.replace(noise or Noise(), floor_m=p["floor_mm"] / 1000.0)
    candidates = workspace_grid(
        subject, shoulder_deg=p["shoulder_deg"], elbow_deg=p["elbow_deg"],
        durations=p["durations"],
    )  # fmt: skip
    out = design(
        p["rivals"], subject, candidates, budget=p["budget"], n_conditions=p["conditions"],
        min_trials=p["min_trials"], noise=noise, costs=p.get("costs"), level=p["level"],
        nodes=p.get("nodes"), max_wall_time=get_settings().solve_max_wall_time,
        progress=progress,
    )  # fmt: skip
    out["provenance"] = job_provenance(job, trials)
    return out
