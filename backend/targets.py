"""The target of an ioc / compare / study job: what the user asked for, else the trials' task,
else what the trials' measured end points show — never a bar on no evidence.

Pure rules on a few columns of the trial rows (the end point is in the stored features, so no
analysis or file is loaded); imports the models and the library's arm, nothing of the web.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.models import Subject, Trial
from backend.science import subject_model

# A vertical bar shows as conditions (start postures) ending at one forward distance and at
# different heights.  3 cm: a fingertip marker on a bar touched from different postures, plus
# the model's 0.85 L from anthropometry (the synthetic studies' conditions agree within 0.6 cm);
# 10 cm of height: more than a point target's scatter, far less than the bar's reachable
# half-height (0.53 L, about 0.4 m).
FORWARD_TOL_M = 0.03
HEIGHT_SPAN_MIN_M = 0.10


@dataclass(frozen=True)
class TrialFacts:
    """What the choice reads of one trial: its task and its measured end point (shoulder frame,
    x forward, y up; None when the analysis has none)."""

    id: int
    subject_id: int
    task: str | None
    condition: str
    end: tuple[float, float] | None


def ranges(ids: Iterable[int]) -> str:
    """Trial ids as a short list, runs of three or more as first-last: [1-5, 9, 10] (a study's
    reason may name thousands of trials)."""
    runs: list[list[int]] = []
    for i in sorted(set(ids)):
        if runs and runs[-1][-1] == i - 1:
            runs[-1].append(i)
        else:
            runs.append([i])
    parts = [f"{r[0]}-{r[-1]}" if len(r) > 2 else ", ".join(map(str, r)) for r in runs]
    return "[" + ", ".join(parts) + "]"


def bar_evidence(trials: Sequence[TrialFacts], bar_x: float) -> tuple[bool, str]:
    """Whether one subject's trials end on the model's bar (x = ``bar_x``), and the numbers.

    The rule: each condition's mean end point; their forward distances agree within
    FORWARD_TOL_M, lie within FORWARD_TOL_M of the model's bar (it takes no other distance),
    and their heights span at least HEIGHT_SPAN_MIN_M.  One condition cannot tell a bar from a
    point."""
    missing = [t.id for t in trials if t.end is None]
    if missing:
        return False, f"trials {ranges(missing)} have no measured end point"
    by_condition: dict[str, list[tuple[float, float]]] = {}
    for t in trials:
        by_condition.setdefault(t.condition, []).append(t.end)  # type: ignore[arg-type]
    if len(by_condition) < 2:
        (name,) = by_condition
        return False, (
            f"they are one condition ({name or 'unlabelled'}), and one end point cannot show a bar"
        )
    means = {c: tuple(sum(v) / len(v) for v in zip(*ends, strict=True)) for c, ends in
             by_condition.items()}  # fmt: skip
    xs, ys = [m[0] for m in means.values()], [m[1] for m in means.values()]
    spread, height = max(xs) - min(xs), max(ys) - min(ys)
    at = sum(xs) / len(xs)
    numbers = (
        f"the {len(means)} conditions' mean end points lie {min(xs):.3f}–{_m(max(xs))} forward "
        f"(spread {_m(spread)}, at most {_m(FORWARD_TOL_M)} on one bar) and span {_m(height)} "
        f"in height (at least {_m(HEIGHT_SPAN_MIN_M)} on a bar)"
    )
    if spread > FORWARD_TOL_M or height < HEIGHT_SPAN_MIN_M:
        return False, f"{numbers}: not one vertical bar"
    if abs(at - bar_x) > FORWARD_TOL_M:
        return False, (
            f"{numbers}: a bar at {_m(at)}, but the model's bar stands at 0.85 L = {_m(bar_x)} "
            "and takes no other distance"
        )
    return True, f"{numbers}: a bar at {_m(at)}, the model's bar at 0.85 L = {_m(bar_x)}"


def _m(value: float) -> str:
    return f"{value:.3f} m"


def resolve_target(
    explicit: str | None, trials: Sequence[TrialFacts], bar_x: Mapping[int, float]
) -> tuple[str, str]:
    """The target of a job on these trials and why, or a ValueError naming the trials when it
    cannot be chosen.  ``bar_x``: the model's bar distance of each subject.  An explicit target
    wins, then the trials' task; trials that do not say get the bar only when their end points
    show it (:func:`bar_evidence`, per subject), else point targets."""
    point = [t.id for t in trials if t.task == "point"]
    bar = [t.id for t in trials if t.task == "bar"]
    unsaid = [t.id for t in trials if t.task is None]
    if explicit == "bar" and point:
        raise ValueError(
            f"trials {ranges(point)} were recorded with point targets: target 'bar' would fit a "
            "bar they never had; give target 'point' or leave it out"
        )
    if explicit is not None:
        return explicit, "asked for"
    if point and bar:
        raise ValueError(
            f"the trials mix tasks (bar: {ranges(bar)}, point: {ranges(point)}): choose "
            "trial_ids of one task, or give target"
        )
    points = "point targets (each condition's measured end point)"
    if point:
        also = f"; trials {ranges(unsaid)} do not say theirs" if unsaid else ""
        return "point", f"the trials' task: {points}{also}"
    if not unsaid:
        return "bar", "the trials' task: a bar"
    # Per subject: each has its own arm (the bar's distance) and its own conditions.
    subjects = sorted({t.subject_id for t in trials if t.task is None})
    verdicts = []
    for sid in subjects:
        own = [t for t in trials if t.subject_id == sid and t.task != "point"]
        ok, why = bar_evidence(own, bar_x[sid])
        verdicts.append((ok, f"subject {sid}: {why}" if len(subjects) > 1 else why))
    rule = f"trials {ranges(unsaid)} do not say their task"
    if all(ok for ok, _ in verdicts):
        shown = "; ".join(why for _, why in verdicts)
        return "bar", f"{rule}; their end points show the bar ({shown})"
    against = "; ".join(why for ok, why in verdicts if not ok)
    if bar:
        raise ValueError(
            f"trials {ranges(bar)} say bar, but {rule} and their end points do not show one "
            f"({against}): set the task of trials {ranges(unsaid)}, or give target"
        )
    return "point", (
        f"{rule} and their end points do not show a bar ({against}), so {points}; set their "
        "task to 'bar' for the bar"
    )


def trial_facts(
    session: Session, where: Iterable[object]
) -> tuple[list[TrialFacts], dict[int, float]]:
    """The facts of the trials matching ``where`` (SQL conditions on Trial), and each of their
    subjects' bar distance (0.85 L, the left arm's lengths when every trial of it is a left
    reach, as the worker's model takes them)."""
    rows = session.execute(
        select(
            Trial.id, Trial.subject_id, Trial.task, Trial.condition, Trial.posture_group,
            Trial.features["end_x"], Trial.features["end_y"],
        ).where(*where).order_by(Trial.id)
    ).all()  # fmt: skip
    facts = [
        TrialFacts(tid, sid, task, label or group or "", _end(x, y))
        for tid, sid, task, label, group, x, y in rows
    ]
    ids = sorted({f.subject_id for f in facts})
    bar_x: dict[int, float] = {}
    for row in session.scalars(select(Subject).where(Subject.id.in_(ids))):
        side = None
        if row.left_upper_arm_length is not None or row.left_forearm_hand_length is not None:
            # only then does the side matter; the analysis column is large, so read it only here
            sides = set(session.scalars(
                select(Trial.analysis[("arm", "side")]).where(Trial.subject_id == row.id)
            ))  # fmt: skip
            side = "left" if sides == {"left"} else None
        bar_x[row.id] = subject_model(row, side=side).bar_x
    return facts, bar_x


def _end(x: object, y: object) -> tuple[float, float] | None:
    try:
        end = (float(x), float(y))  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return None
    return end if all(math.isfinite(v) for v in end) else None
