"""How a route loads the rows it changes: one way for every route, so that a row deleted by
another request at the same moment is a 404, never a 500.

``locked`` reads the row with ``SELECT ... FOR UPDATE``: it stays locked until the route's
commit, so nothing deletes or changes it in between (an UPDATE or DELETE of a row that vanished
meanwhile was SQLAlchemy's ``StaleDataError``; a lazy load of a deferred column of one,
``ObjectDeletedError``; a refresh, "Could not refresh instance").  A request that waited for
the lock of a delete reads no row once the delete commits (PostgreSQL re-reads the row after
the wait, READ COMMITTED) and answers 404.

The order of locks is the same everywhere, subject, then its trials, then a job, so two
requests never wait for each other in a circle (a deadlock PostgreSQL would end with an error):

- a trial is locked after its subject (``locked_trial``): ``regroup_subject`` rewrites the
  subject's other trials, so two changes of one subject's trials run one after the other;
- a row that references a subject (a new trial or job) is written under a share lock of it
  (``shared=True``): a delete of the subject waits for it, or it for the delete, which then
  leaves nothing to reference (a 422 naming the subject instead of a foreign-key error).

SQLite ignores ``FOR UPDATE``; it lets one transaction write at a time anyway.
"""

from __future__ import annotations

from typing import TypeVar

from sqlalchemy import select
from sqlalchemy.orm import Session
from sqlalchemy.orm.interfaces import ORMOption

from backend.models import Base, Subject, Trial
from backend.problems import not_found

M = TypeVar("M", bound=Base)


def lock(
    session: Session, model: type[M], row_id: int, *options: ORMOption, shared: bool = False
) -> M | None:
    """The row locked until the commit (``shared``: FOR KEY SHARE, which only a delete or a
    key change waits for), or None when it does not exist (any more)."""
    query = select(model).where(model.id == row_id).options(*options)  # type: ignore[attr-defined]
    query = query.with_for_update(read=shared, key_share=shared)
    # populate_existing: a row this session had already loaded is read again, not trusted
    return session.scalars(query.execution_options(populate_existing=True)).first()


def locked(session: Session, model: type[M], row_id: int, what: str, *options: ORMOption) -> M:
    """The row locked until the commit, or a 404 naming ``what``."""
    row = lock(session, model, row_id, *options)
    if row is None:
        raise not_found(what, row_id)
    return row


def locked_trial(session: Session, trial_id: int, *options: ORMOption) -> Trial:
    """The trial locked after its subject (the order every route takes them in), or a 404."""
    subject_id = session.scalar(select(Trial.subject_id).where(Trial.id == trial_id))
    if subject_id is None or lock(session, Subject, subject_id) is None:
        raise not_found("trial", trial_id)
    trial = lock(session, Trial, trial_id, *options)
    if trial is None:  # deleted before its subject's lock came
        raise not_found("trial", trial_id)
    return trial


__all__ = ["lock", "locked", "locked_trial"]
