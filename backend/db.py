"""Engine and sessions.

The engine is made lazily and per process: a Celery prefork child (or any forked process) must
not reuse the parent's connection pool, so ``get_engine`` rebuilds it when the PID changes.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Annotated, Any, TypeVar

from fastapi import Depends
from sqlalchemy import Engine, create_engine, event
from sqlalchemy.engine import make_url
from sqlalchemy.orm import Session, sessionmaker
from starlette.concurrency import run_in_threadpool

from backend.settings import get_settings

_engines: dict[tuple[int, str], Engine] = {}


def _compact_json(value: Any) -> str:
    # JSON columns hold trajectories: the default ", " / ": " separators add ~5 % to every one
    return json.dumps(value, separators=(",", ":"))


def make_engine(url: str) -> Engine:
    parsed = make_url(url)
    if parsed.get_backend_name() == "sqlite":
        if parsed.database and parsed.database != ":memory:":
            Path(parsed.database).parent.mkdir(parents=True, exist_ok=True)
        engine = create_engine(
            url,
            connect_args={"timeout": 30, "check_same_thread": False},
            json_serializer=_compact_json,
        )

        @event.listens_for(engine, "connect")
        def _sqlite_pragmas(dbapi_conn: Any, _record: Any) -> None:
            # WAL lets the API read while a worker writes; foreign keys are off by default.
            cur = dbapi_conn.cursor()
            cur.execute("PRAGMA journal_mode=WAL")
            cur.execute("PRAGMA foreign_keys=ON")
            cur.execute("PRAGMA busy_timeout=30000")
            cur.close()

        return engine
    settings = get_settings()
    return create_engine(
        url,
        pool_pre_ping=True,
        pool_size=settings.db_threads,
        max_overflow=settings.db_pool_overflow,
        json_serializer=_compact_json,
    )


def get_engine(url: str | None = None) -> Engine:
    url = url or get_settings().database_url
    key = (os.getpid(), url)
    if key not in _engines:
        _engines[key] = make_engine(url)
    return _engines[key]


_factories: dict[Engine, sessionmaker[Session]] = {}


def session_factory() -> sessionmaker[Session]:
    engine = get_engine()
    if engine not in _factories:
        _factories[engine] = sessionmaker(bind=engine, expire_on_commit=False)
    return _factories[engine]


def new_session() -> Session:
    return session_factory()()


def get_session() -> Iterator[Session]:
    with new_session() as session:
        yield session


SessionDep = Annotated[Session, Depends(get_session)]

T = TypeVar("T")


async def run_in_session(work: Callable[[Session], T]) -> T:
    """``work(session)`` on one worker thread, for ``async def`` read routes: all their DB work
    costs one thread hop, where a sync route with a session dependency and a response model
    costs four (dependency in, endpoint, response validation, dependency out)."""

    def call() -> T:
        with new_session() as session:
            return work(session)

    return await run_in_threadpool(call)


def dispose_inherited() -> None:
    """Forget (without closing) engines created by a parent process before a fork."""
    pid = os.getpid()
    for key in [k for k in _engines if k[0] != pid]:
        _engines.pop(key).dispose(close=False)
