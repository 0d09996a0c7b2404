"""Conditions of a subject's trials: a trial's label when the user gave one, else its
start-posture group (``reachlab.ioc.group_by_posture``, the CLI's rule), stored on the row.

``regroup_subject`` recomputes the groups of a subject's unlabelled trials; call it whenever
the subject's set of unlabelled trials changes (upload, relabel, delete, re-analysis), inside
the same transaction (it flushes the caller's pending changes first).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from sqlalchemy import select, update
from sqlalchemy.orm import Session
from sqlalchemy.orm.util import identity_key

from backend.models import Trial


def regroup_subject(session: Session, subject_id: int) -> dict[int, str | None]:
    """Set ``posture_group`` of every trial of the subject: its group when unlabelled, None when
    labelled (the label wins).  Returns ``{trial id: group}``.

    The grouping is a clustering of all the subject's unlabelled starts (one new trial can move
    others), so every trial is looked at, but only the columns it needs: no trial row (with its
    analysis) is loaded, and only the rows whose group changes are written."""
    from reachlab.ioc import group_by_posture

    session.flush()  # the caller's pending trial (upload, relabel) is among the rows read
    rows = session.execute(
        select(Trial.id, Trial.condition, Trial.posture_group, Trial.analysis["theta0"])
        .where(Trial.subject_id == subject_id)
        .order_by(Trial.id)  # S1, S2, ... follow the order of upload
    ).all()
    unlabelled = [
        (tid, th) for tid, label, _, raw in rows if not label and (th := _theta0(raw)) is not None
    ]
    groups = group_by_posture([th for _, th in unlabelled]) if unlabelled else []
    new: dict[int, str | None] = {tid: None for tid, *_ in rows}
    new.update((tid, g) for (tid, _), g in zip(unlabelled, groups, strict=True))
    bulk = []
    for tid, _, old, _ in rows:
        if old == new[tid]:
            continue
        loaded = session.identity_map.get(identity_key(Trial, tid))
        if loaded is not None:  # the caller's row: its attribute too (flushed with the commit)
            loaded.posture_group = new[tid]
        else:
            bulk.append({"id": tid, "posture_group": new[tid]})
    if bulk:
        session.execute(update(Trial), bulk)
    return new


def _theta0(value: object) -> np.ndarray | None:
    try:
        theta = np.asarray(value, dtype=float).reshape(2)
    except (TypeError, ValueError):
        return None
    return theta if np.isfinite(theta).all() else None


def condition_trials(trials: Iterable[Trial]) -> dict[str, list[int]]:
    """``{condition: [trial ids]}`` in the trials' order (what each job result lists)."""
    out: dict[str, list[int]] = {}
    for t in trials:
        out.setdefault(t.condition_used or "", []).append(t.id)
    return out
