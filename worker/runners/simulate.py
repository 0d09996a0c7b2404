"""simulate: one model x posture OCP (``reachlab.ocp.simulate``)."""

from __future__ import annotations

from typing import Any

from sqlalchemy.orm import Session

from backend.models import Job, JobPart
from backend.science import subject_model
from backend.settings import get_settings
from worker.runners.common import (
    release,
    subject_row,
)


def run(session: Session, job: Job, part: JobPart, **_: Any) -> dict[str, Any]:
    from reachlab.ocp import simulate

    p = job.params
    target: Any = tuple(p["end_point"]) if p.get("target") == "point" else "bar"
    subject = subject_model(subject_row(session, job))
    release(session)
    solution = simulate(
        part.model or "hybrid",
        part.condition or "P1",
        subject=subject,
        duration=p.get("duration"),
        target=target,
        nodes=p.get("nodes"),
        energy=p.get("energy", "smooth"),
        max_wall_time=get_settings().solve_max_wall_time,
    )
    return solution.to_dict()
