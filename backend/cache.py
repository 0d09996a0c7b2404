"""Answers of the read routes the dashboard polls, kept per process until their tables change.

A crowd of dashboards polls the same few answers (the jobs list, a job, the subjects, a
subject's trials) every second or two, and they change far less often than that.  So:

- **Which tables changed** comes from PostgreSQL itself: a statement-level trigger on
  ``subjects``, ``trials`` and ``jobs`` (migration 0005) sends ``NOTIFY reachlab_changes,
  '<table>'``, delivered only once the writing transaction commits, whoever wrote (a worker, the
  sweeper, another API process, psql).  ``ChangeFeed`` listens on a connection of its own, in a
  thread, and counts changes per table; it costs requests nothing.
- **An answer** (the body's bytes and its ETag, a hash of the bytes) is kept under the route's
  key with the versions of its tables read *before* the database was: an answer computed while a
  change landed is filed under the older version and never served again.
- **Conditional requests**: every answer carries ``ETag`` and ``Cache-Control: private,
  no-cache``, so a browser's HTTP cache revalidates each poll of the dashboard with
  ``If-None-Match`` and an unchanged answer is a bodiless 304.  The ETag is the content's hash,
  so it is the same in every API process (no false 304 behind a load balancer).

Staleness: another process's commit is seen once its notification arrives (milliseconds); this
process's own commits invalidate everything at once (``after_commit``), so a client reads its
own writes.  When the feed is down (connection lost; SQLite, which has no NOTIFY) nothing is
served from memory: every request reads the database, and 304s still spare the bytes.
"""

from __future__ import annotations

import hashlib
import logging
import threading
from collections import OrderedDict
from collections.abc import Callable, Hashable
from dataclasses import dataclass

import anyio
import psycopg
from sqlalchemy import event
from sqlalchemy.engine import make_url
from sqlalchemy.orm import Session
from starlette.requests import Request
from starlette.responses import Response
from starlette.types import ASGIApp, Receive, Scope, Send

from backend.db import run_in_session
from backend.security import security_headers
from backend.settings import get_settings

log = logging.getLogger("reachlab.api")

CHANNEL = "reachlab_changes"
TABLES = ("subjects", "trials", "jobs")
CACHE_CONTROL = "private, no-cache"  # may be stored, always revalidated (If-None-Match)
MAX_BYTES = 64 * 1024 * 1024  # per process; least recently used answers go first

Version = tuple[int, ...]


class ChangeFeed:
    """Per-table change counters fed by PostgreSQL's notifications (see the module doc)."""

    def __init__(self, dsn: str) -> None:
        self.dsn = dsn
        self.counts = dict.fromkeys(TABLES, 0)
        self.epoch = 0  # +1 on every (re)connection and on this process's own commits
        self.live = False
        self._lock = threading.Lock()  # counted from this thread and the database threads
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="reachlab-changes", daemon=True)

    def start(self) -> ChangeFeed:
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)

    def version(self, tables: tuple[str, ...]) -> Version | None:
        """The tables' version now; None while the feed is not listening (do not cache)."""
        if not self.live:
            return None
        return (self.epoch, *(self.counts[t] for t in tables))

    def invalidate(self) -> None:
        with self._lock:
            self.epoch += 1

    def _changed(self, table: str) -> None:
        with self._lock:
            if table in self.counts:
                self.counts[table] += 1
            else:  # a table this version does not know: drop everything
                self.epoch += 1

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                with psycopg.connect(self.dsn, autocommit=True, connect_timeout=5) as conn:
                    conn.execute(f"LISTEN {CHANNEL}")
                    self.invalidate()  # what changed while nobody listened is unknown
                    self.live = True
                    while not self._stop.is_set():
                        for note in conn.notifies(timeout=1.0):
                            self._changed(note.payload)
            except psycopg.Error as exc:
                log.warning("change feed lost (%s): answers are not cached until it is back", exc)
            finally:
                self.live = False
            self._stop.wait(1.0)


@dataclass(frozen=True, slots=True)
class Answer:
    body: bytes
    etag: str
    version: Version | None


def answer_of(body: bytes, version: Version | None = None) -> Answer:
    return Answer(body, f'W/"{hashlib.blake2b(body, digest_size=12).hexdigest()}"', version)


class AnswerCache:
    def __init__(self, max_bytes: int = MAX_BYTES) -> None:
        self.max_bytes = max_bytes
        self.size = 0
        self._items: OrderedDict[Hashable, Answer] = OrderedDict()
        self._lock = threading.Lock()  # filled from the database threads

    def get(self, key: Hashable, version: Version | None) -> Answer | None:
        if version is None:
            return None
        found = self._items.get(key)
        if found is None or found.version != version:
            return None
        with self._lock:
            if key in self._items:
                self._items.move_to_end(key)
        return found

    def put(self, key: Hashable, answer: Answer) -> None:
        if answer.version is None or len(answer.body) > self.max_bytes // 8:
            return
        with self._lock:
            old = self._items.pop(key, None)
            if old is not None:
                self.size -= len(old.body)
            self._items[key] = answer
            self.size += len(answer.body)
            while self.size > self.max_bytes:
                _, dropped = self._items.popitem(last=False)
                self.size -= len(dropped.body)

    def clear(self) -> None:
        with self._lock:
            self._items.clear()
            self.size = 0


_feed: ChangeFeed | None = None
answers = AnswerCache()
# (path, raw query string) of a request a route answered -> its key and tables, for ``FastPath``
_index: dict[tuple[str, bytes], tuple[Hashable, tuple[str, ...]]] = {}
MAX_INDEX = 10_000
# Answers being made (key -> their version and an event set once made or failed): a crowd
# asking for the same changed answer waits for the one request making it (single flight).
_making: dict[Hashable, tuple[Version, anyio.Event]] = {}


def start_feed(database_url: str) -> ChangeFeed | None:
    """The lifespan's: listen for changes (PostgreSQL only)."""
    global _feed
    url = make_url(database_url)
    if url.get_backend_name() != "postgresql":
        return None
    dsn = url.set(drivername="postgresql").render_as_string(hide_password=False)
    _feed = ChangeFeed(dsn).start()
    return _feed


def stop_feed() -> None:
    global _feed
    if _feed is not None:
        _feed.close()
        _feed = None
    answers.clear()


@event.listens_for(Session, "after_commit")
def _own_commit(_session: Session) -> None:
    # This process's writes are visible to its next request, not only once NOTIFY comes back.
    if _feed is not None:
        _feed.invalidate()


def respond(request: Request, answer: Answer) -> Response:
    headers = {"ETag": answer.etag, "Cache-Control": CACHE_CONTROL}
    given = request.headers.get("if-none-match")
    if given is not None and _matches(given, answer.etag):
        return Response(status_code=304, headers=headers)
    return Response(answer.body, media_type="application/json", headers=headers)


def _matches(given: str, etag: str) -> bool:
    """If-None-Match's weak comparison (RFC 9110 13.1.2)."""
    if given.strip() == "*":
        return True
    bare = etag.removeprefix("W/")
    return any(tag.strip().removeprefix("W/") == bare for tag in given.split(","))


async def cached_json(
    request: Request, key: Hashable, tables: tuple[str, ...], work: Callable[[Session], bytes]
) -> Response:
    """The JSON answer ``work(session)`` for ``key`` (the route and its validated parameters:
    the same for every caller allowed to read), from memory while ``tables`` are unchanged."""
    version = _feed.version(tables) if _feed is not None else None
    if version is not None:
        if len(_index) >= MAX_INDEX:
            _index.clear()
        _index[(request.url.path, request.scope.get("query_string", b""))] = (key, tables)
    hit = answers.get(key, version)
    if hit is None and version is not None:
        hit = await _made_by_another(key, version)
    if hit is None:
        done = anyio.Event()
        if version is not None:
            _making[key] = (version, done)
        try:
            # Those queued for a database turn when the answer is filed take it from memory.
            hit = await run_in_session(
                lambda session: answer_of(work(session), version),
                ready=lambda: answers.get(key, version),
            )
            answers.put(key, hit)
        finally:
            done.set()
            if _making.get(key, (None, None))[1] is done:
                del _making[key]
    return respond(request, hit)


async def _made_by_another(key: Hashable, version: Version) -> Answer | None:
    """The answer another request is making for ``key`` at this version, once made (None: no
    one is, or it failed: a 404, a 503, its client gone)."""
    making = _making.get(key)
    if making is None or making[0] != version:
        return None
    with anyio.move_on_after(get_settings().db_wait):
        await making[1].wait()
    return answers.get(key, version)


class FastPath:
    """The outermost layer: a GET whose exact path and query a route answered before, while
    the answer's tables are unchanged, is answered from memory without routing, parameter
    parsing or dependencies (most of a cached answer's CPU time).  The caller must still be
    allowed to read (``backend.auth``: the same checks as the routes' ``ReadAccess``); anything
    else (a miss, a 401, a large body a client wants gzipped) goes to the app as usual."""

    def __init__(self, app: ASGIApp, gzip_min_bytes: int) -> None:
        self.app = app
        self.gzip_min_bytes = gzip_min_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        found = None
        if scope["type"] == "http" and scope["method"] == "GET" and _feed is not None:
            found = _index.get((scope["path"], scope.get("query_string", b"")))
        answer = None
        if found is not None and _feed is not None:
            version = _feed.version(found[1])
            answer = answers.get(found[0], version)
            if answer is None and version is not None:
                answer = await _made_by_another(found[0], version)
        if answer is None or not await self._may_read(scope, answer):
            await self.app(scope, receive, send)
            return
        request = Request(scope)
        response = respond(request, answer)
        response.headers.update(security_headers())
        await response(scope, receive, send)

    async def _may_read(self, scope: Scope, answer: Answer) -> bool:
        from backend.auth import check_scope, current_caller
        from backend.problems import ApiProblem

        request = Request(scope)
        if len(answer.body) >= self.gzip_min_bytes and "gzip" in request.headers.get(
            "accept-encoding", ""
        ):
            return False
        try:
            check_scope(await current_caller(request), "read")
        except ApiProblem:
            return False  # the app answers it (401 / 403 problem)
        return True
