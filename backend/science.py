"""The bridge from stored rows to ``reachlab`` objects, shared by the API and the worker."""

from __future__ import annotations

import math
from typing import Any

from backend.models import Subject as SubjectRow
from backend.models import Trial as TrialRow


def jsonable(obj: Any) -> Any:
    """JSON-safe copy: NumPy to Python, and NaN/inf to null (PostgreSQL's JSON rejects NaN)."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [jsonable(v) for v in obj]
    if isinstance(obj, bool) or obj is None or isinstance(obj, str | int):
        return obj
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if hasattr(obj, "tolist"):  # numpy arrays and scalars
        return jsonable(obj.tolist())
    if hasattr(obj, "to_dict"):
        return jsonable(obj.to_dict())
    return str(obj)


def subject_model(row: SubjectRow | None, *, plane: str = "vertical") -> Any:
    """reachlab Subject from a subjects row (the library's default subject when there is none)."""
    from reachlab.arm import Subject

    if row is None:
        return Subject.from_anthropometry(plane=plane)
    return Subject.from_anthropometry(
        row.mass,
        row.height,
        upper_arm_length=row.upper_arm_length,
        forearm_hand_length=row.forearm_hand_length,
        plane=plane,
    )


def analyse(
    content: bytes,
    filename: str,
    *,
    static: bytes | None = None,
    static_filename: str | None = None,
    marker_map: dict[str, str] | None = None,
    subject: SubjectRow | None = None,
    bar_distance: float | None = None,
) -> Any:
    """reachlab.analysis.load_trial on uploaded bytes; raises ReachlabError on a bad file."""
    from reachlab.analysis import load_trial

    return load_trial(
        content,
        filename=filename,
        static=static,
        static_filename=static_filename,
        marker_map=marker_map,
        subject=subject_model(subject) if subject is not None else None,
        bar_distance=bar_distance,
    )


def reanalyse(trial: TrialRow, subject: SubjectRow | None) -> Any:
    """The TrialAnalysis of a stored trial, rebuilt from its original bytes (for IOC)."""
    return analyse(
        trial.content,
        trial.filename,
        static=trial.static_content,
        static_filename=trial.static_filename,
        marker_map=trial.marker_map,
        subject=subject,
        bar_distance=trial.bar_distance,
    )
