"""Engine and sessions, for every process (API, workers, scripts): no web framework here (the
routes' ``SessionDep`` is in ``backend.deps``; ``backend.problems`` turns ``DatabaseBusy`` into
a 503 problem).

The engine is made lazily and per process: a Celery prefork child (or any forked process) must
not reuse the parent's connection pool, so ``get_engine`` rebuilds it when the PID changes.

API routes do their database work through ``run_in_session``: one thread hop that opens the
session, does the work (serialisation included) and closes it, so a pool connection is held
only while a thread runs with it.  At most ``db_threads`` such hops run at once (the pool has as
many connections, so a hop never waits for one); a request waits at most ``db_wait`` s for its
turn, then gets a 503 with Retry-After instead of queueing without bound.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, TypeVar

import anyio
import anyio.to_thread
from anyio import CapacityLimiter
from anyio.lowlevel import RunVar
from sqlalchemy import Engine, create_engine, event
from sqlalchemy import exc as sa_exc
from sqlalchemy.engine import make_url
from sqlalchemy.orm import Session, sessionmaker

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
        # Routes never wait for a connection (run_in_session bounds them to the pool's size);
        # what does (workers, scripts, /health) waits no longer than a request would.
        pool_timeout=settings.db_wait,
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


T = TypeVar("T")


_db_limiter: RunVar[CapacityLimiter] = RunVar("reachlab_db_limiter")
_unlimited: RunVar[CapacityLimiter] = RunVar("reachlab_unlimited")


def db_limiter() -> CapacityLimiter:
    """The event loop's limit on concurrent database hops (``db_threads``).  Its own, not
    anyio's default limiter: file responses, uploads' parsing and /health never queue behind
    database work, nor database work behind them."""
    try:
        return _db_limiter.get()
    except LookupError:
        limiter = CapacityLimiter(get_settings().db_threads)
        _db_limiter.set(limiter)
        return limiter


def _no_limit() -> CapacityLimiter:
    try:
        return _unlimited.get()
    except LookupError:
        limiter = CapacityLimiter(math.inf)
        _unlimited.set(limiter)
        return limiter


class DatabaseBusy(Exception):
    """No database turn (or pool connection) within ``db_wait``: the API answers 503 with
    Retry-After (``backend.problems``)."""


def busy(detail: str) -> DatabaseBusy:
    return DatabaseBusy(detail)


async def run_in_session(
    work: Callable[[Session], T], ready: Callable[[], T | None] | None = None
) -> T:
    """``work(session)`` on one worker thread: all of a route's DB work costs one thread hop,
    where a sync route with a session dependency and a response model costs four (dependency
    in, endpoint, response validation, dependency out) and holds its connection across them,
    each a wait for a thread: under a crowd, threads waited for connections held by requests
    that waited for a thread (pool timeouts, 500s, minutes of backlog).

    The wait for a turn is bounded (503 + Retry-After) and cancellable: a request whose client
    has gone (``backend.disconnect``) never starts its work.  Once started the work runs to its
    end (a commit is never cut in half).  ``ready()``, asked once the turn has come, may give
    the answer without the work (one another request has just made: ``backend.cache``)."""
    limiter = db_limiter()
    wait = get_settings().db_wait
    with anyio.move_on_after(wait) as waited:
        await limiter.acquire()
    if waited.cancelled_caught:
        raise busy(f"the database is busy: no turn within {wait:g} s, try again shortly")
    if ready is not None and (done := ready()) is not None:
        limiter.release()
        return done

    def call() -> T:
        try:
            with new_session() as session:
                return work(session)
        except sa_exc.TimeoutError:  # the pool shared with /health and scripts ran dry
            raise busy("no database connection free, try again shortly") from None

    try:
        return await anyio.to_thread.run_sync(call, limiter=_no_limit())
    finally:
        limiter.release()


def dispose_inherited() -> None:
    """Forget (without closing) engines created by a parent process before a fork."""
    pid = os.getpid()
    for key in [k for k in _engines if k[0] != pid]:
        _engines.pop(key).dispose(close=False)
