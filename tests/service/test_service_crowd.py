"""A crowd of clients against a real API process on PostgreSQL, with default settings.

- a burst of concurrent list requests gets no 500 (a request that waited too long for its turn
  is a 503 + Retry-After), and /health answers within 1 s all along;
- the database work of a process is bounded (``db_threads`` hops at a time) and a request that
  waited ``db_wait`` s for its turn is a 503 + Retry-After problem, not a 500 after 30 s;
- a request whose client gave up never starts its database work.

The database work is held up for real where a test needs it: the test takes an ACCESS EXCLUSIVE
lock on the jobs table, so requests reading jobs block inside PostgreSQL, and ``pg_locks`` shows
which of them reached the database.  Those requests ask for distinct pages (``offset``): an
answer already in memory (backend/cache.py) would not need the database at all.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import time
from collections.abc import Coroutine, Iterator
from typing import Any, TypeVar

import psycopg
import pytest

from backend.settings import Settings
from tests.service.conftest import Server, create_pg_database, drop_pg_database

pytestmark = pytest.mark.service

DB_THREADS = Settings.model_fields["db_threads"].default
DB_WAIT = getattr(Settings.model_fields.get("db_wait"), "default", 5.0)
SUBJECTS, TRIALS_EACH, JOBS = 20, 20, 50
T = TypeVar("T")


def _run_async(coro: Coroutine[Any, Any, T]) -> T:
    """``asyncio.run`` on a thread of its own: the session's browser tests keep an event loop
    running on this one (Playwright's sync API), where asyncio.run is refused."""
    with concurrent.futures.ThreadPoolExecutor(1) as pool:
        return pool.submit(asyncio.run, coro).result()


@pytest.fixture(scope="module")
def crowd(service_env: dict, logs) -> Iterator[tuple[Server, str]]:
    """A server with default settings on a database of its own with realistic content."""
    name, url = create_pg_database(migrated=True)
    try:
        dsn = url.replace("+psycopg", "")
        _seed(dsn)
        env = {k: v for k, v in service_env.items() if k != "REACHLAB_DATABASE_URL"}
        env["REACHLAB_DATABASE_URL"] = url
        srv = Server(env, logs / "api-crowd.log")
        try:
            yield srv.start(), dsn
        finally:
            srv.stop()
    finally:
        drop_pg_database(name)


def _seed(dsn: str) -> None:
    progress = '{"fraction": 1.0, "message": "1/1 parts done"}'
    params = '{"models": ["hybrid"], "conditions": ["P1"], "nodes": 30}'
    features = '{"duration": 0.7, "peak_speed": 1.1, "path_length": 0.35}'
    with psycopg.connect(dsn) as conn:
        conn.execute(
            "INSERT INTO subjects (name, mass, height, attributes, created_at, updated_at) "
            "SELECT 'crowd-' || g, 60 + g, 1.7, '{\"group\": \"crowd\"}', now(), now() "
            "FROM generate_series(1, %s) g",
            (SUBJECTS,),
        )
        conn.execute(
            "INSERT INTO trials (subject_id, condition, filename, size, sha256, content, fmt, "
            "rate, n_frames, analysis, features, created_at) "
            "SELECT s.id, 'P' || (1 + g %% 5), 'trial.csv', 3, repeat('0', 64), 'abc', 'csv', "
            "100, 70, '{}', %s, now() FROM subjects s, generate_series(1, %s) g",
            (features, TRIALS_EACH),
        )
        conn.execute(
            "INSERT INTO jobs (kind, params, status, progress, attempts, cancel_requested, "
            "parts_total, parts_done, created_at, started_at, finished_at, heartbeat_at) "
            "SELECT 'simulate', %s, 'succeeded', %s, 1, false, 1, 1, now(), now(), now(), now() "
            "FROM generate_series(1, %s) g",
            (params, progress, JOBS),
        )


async def _get(port: int, path: str, timeout: float) -> tuple[int, dict[str, str], float]:
    """One GET on a fresh connection: (status, headers, seconds); status 0 = no answer."""
    t0 = time.perf_counter()
    writer = None
    try:
        async with asyncio.timeout(timeout):
            reader, writer = await asyncio.open_connection("127.0.0.1", port)
            writer.write(f"GET {path} HTTP/1.1\r\nHost: t\r\nConnection: close\r\n\r\n".encode())
            head = (await reader.readuntil(b"\r\n\r\n")).decode("latin-1").split("\r\n")
            headers = dict(line.lower().split(": ", 1) for line in head[1:] if ": " in line)
            await reader.readexactly(int(headers.get("content-length", "0")))
            return int(head[0].split()[1]), headers, time.perf_counter() - t0
    except (TimeoutError, OSError, asyncio.IncompleteReadError):
        return 0, {}, time.perf_counter() - t0
    finally:
        if writer is not None:
            writer.close()


def _lock_waiters(dsn: str) -> int:
    """Backends waiting for a lock on the jobs table: requests whose DB work has started."""
    with psycopg.connect(dsn, autocommit=True) as conn:
        row = conn.execute(
            "SELECT count(*) FROM pg_locks l JOIN pg_class c ON c.oid = l.relation "
            "WHERE c.relname = 'jobs' AND NOT l.granted AND l.database = "
            "(SELECT oid FROM pg_database WHERE datname = current_database())"
        ).fetchone()
    return int(row[0])


def test_burst_of_list_requests_no_500_and_health_answers(crowd) -> None:
    server, _ = crowd
    subject_ids = list(range(1, SUBJECTS + 1))
    paths = ["/subjects", "/jobs?limit=20", "/jobs"] + [
        f"/trials?subject_id={s}" for s in subject_ids
    ]
    clients, each = 60, 2

    async def run() -> tuple[list, list]:
        results: list = []
        health: list = []
        done = asyncio.Event()

        async def client(i: int) -> None:
            for k in range(each):
                results.append(await _get(server.port, paths[(i + k) % len(paths)], 60))

        async def probe() -> None:
            # During the burst, and a few probes more if it was over sooner (answers from
            # memory can take less time than three probes).
            while not done.is_set() or len(health) < 3:
                health.append(await _get(server.port, "/health", 10))
                await asyncio.sleep(0.2)

        prober = asyncio.create_task(probe())
        await asyncio.gather(*(client(i) for i in range(clients)))
        done.set()
        await prober
        return results, health

    results, health = _run_async(run())
    assert len(results) == clients * each
    bad = [(s, h.get("content-type")) for s, h, _ in results if s != 200]
    # Every request answered; a 503 (the machine too slow for db_wait) says when to retry.
    assert {s for s, _ in bad} <= {503}, bad[:5]
    assert all("retry-after" in h for s, h, _ in results if s == 503)
    assert len(bad) < len(results) / 2, f"{len(bad)} of {len(results)} requests refused"
    assert len(health) >= 3, health
    slow = [(s, round(dt, 2)) for s, _, dt in health if s != 200 or dt > 1.0]
    assert not slow, f"/health during the burst: {slow} of {len(health)} probes"


def test_bounded_wait_is_503_with_retry_after(crowd) -> None:
    """DB work held up in PostgreSQL: ``db_threads`` requests reach the database, the rest
    wait their turn and get a 503 + Retry-After after ``db_wait`` s, /health still answers."""
    server, dsn = crowd
    n = DB_THREADS + 4
    with psycopg.connect(dsn) as lock:
        lock.execute("LOCK TABLE jobs IN ACCESS EXCLUSIVE MODE")

        async def run() -> tuple[list, tuple]:
            requests = [
                asyncio.create_task(_get(server.port, f"/jobs?limit=20&offset={1 + i}", 60))
                for i in range(n)
            ]
            await asyncio.sleep(1.0)
            during = await _get(server.port, "/health", 10)
            # The waiting ones answer first (503 at db_wait); then let the others through.
            await asyncio.sleep(DB_WAIT + 1.0)
            assert _lock_waiters(dsn) == DB_THREADS
            lock.commit()
            return list(await asyncio.gather(*requests)), during

        results, during = _run_async(run())
    assert during[0] == 200 and during[2] < 1.0, during
    by_status = sorted(status for status, _, _ in results)
    assert by_status == [200] * DB_THREADS + [503] * (n - DB_THREADS), by_status
    for status, headers, dt in results:
        if status == 503:
            assert headers["retry-after"].isdigit()
            assert headers["content-type"].startswith("application/problem+json")
            assert DB_WAIT - 0.5 < dt < DB_WAIT + 5


def test_abandoned_requests_never_start(crowd) -> None:
    """Clients that give up while their requests wait for a database turn: once the database
    frees, none of those requests reaches it, and a new request is answered at once."""
    server, dsn = crowd
    n = 24  # more than any thread limit (16 before this design): some must wait for a turn
    with psycopg.connect(dsn) as lock:
        lock.execute("LOCK TABLE jobs IN ACCESS EXCLUSIVE MODE")

        async def run() -> None:
            # Clients that give up after 1.5 s (their connections close): DB_THREADS of the
            # requests are blocked inside PostgreSQL by then, the others wait for a turn.
            requests = [
                asyncio.create_task(_get(server.port, f"/jobs?limit=20&offset={100 + i}", 1.5))
                for i in range(n)
            ]
            results = await asyncio.gather(*requests)
            assert all(status == 0 for status, _, _ in results), results

        _run_async(run())
        started = _lock_waiters(dsn)
        assert 1 <= started <= DB_THREADS
        time.sleep(0.5)  # the server sees the disconnects
        lock.commit()  # the started requests finish (their answers go nowhere)...
        # ...and the lock is taken again at once: any abandoned request that starts now
        # blocks on it and shows in pg_locks.
        lock.execute("LOCK TABLE jobs IN ACCESS EXCLUSIVE MODE")
        time.sleep(2.0)
        late = _lock_waiters(dsn)
        lock.commit()
    assert late == 0, f"{late} abandoned requests reached the database after their clients left"
    status, _, dt = _run_async(_get(server.port, "/jobs?limit=20", 30))
    assert status == 200 and dt < 1.0, (status, dt)


def _conditional(server: Server, path: str, etag: str | None = None) -> tuple[int, dict, bytes]:
    import httpx

    headers = {"If-None-Match": etag} if etag else {}
    r = httpx.get(server.url + path, headers=headers, timeout=30)
    return r.status_code, dict(r.headers), r.content


def test_polls_are_304_until_their_table_changes(crowd) -> None:
    """Answers carry a content ETag; a poll sending it back is a bodiless 304 until the table
    behind the answer is written, by anyone (here psql-like, as a worker writes progress):
    then the next poll is a 200 with the new content, while answers of other tables stay 304."""
    import json

    server, dsn = crowd
    status, headers, body = _conditional(server, "/jobs/3")
    assert status == 200 and headers["etag"].startswith('W/"')
    assert headers["cache-control"] == "private, no-cache"
    job_tag = headers["etag"]
    subjects_tag = _conditional(server, "/subjects")[1]["etag"]
    status, headers, body = _conditional(server, "/jobs/3", job_tag)
    assert (status, body, headers["etag"]) == (304, b"", job_tag)
    # Kept in memory: answered while the jobs table cannot even be read.
    with psycopg.connect(dsn) as lock:
        lock.execute("LOCK TABLE jobs IN ACCESS EXCLUSIVE MODE")
        status, _, dt = _run_async(_get(server.port, "/jobs/3", 3.0))
        blocked, _, _ = _run_async(_get(server.port, "/jobs/4", 1.0))  # not in memory
    assert status == 200 and dt < 1.0, (status, dt)
    assert blocked == 0  # no answer: it waited for the table
    message = f"written outside the API {time.time()}"
    with psycopg.connect(dsn) as conn:
        conn.execute(
            "UPDATE jobs SET progress = %s WHERE id = 3",
            (json.dumps({"fraction": 0.5, "message": message}),),
        )
    deadline = time.monotonic() + 5.0  # the notification arrives within milliseconds
    while (answer := _conditional(server, "/jobs/3", job_tag))[0] == 304:
        assert time.monotonic() < deadline, "the write never reached the API's answers"
        time.sleep(0.05)
    status, headers, body = answer
    assert status == 200 and headers["etag"] != job_tag
    assert json.loads(body)["progress"]["message"] == message
    assert _conditional(server, "/subjects", subjects_tag)[0] == 304


def test_own_writes_are_read_at_once(crowd) -> None:
    """A client reads its own write in the very next request (no wait for the notification)."""
    import httpx

    server, _ = crowd
    with httpx.Client(base_url=server.url, timeout=30) as client:
        before = client.get("/subjects/2").json()
        for i in range(3):
            name = f"renamed-{i}-{time.time()}"
            assert client.patch("/subjects/2", json={"name": name}).status_code == 200
            assert client.get("/subjects/2").json()["name"] == name
            listed = client.get("/subjects", params={"limit": 1000}).json()["items"]
            assert {s["id"]: s["name"] for s in listed}[2] == name
        client.patch("/subjects/2", json={"name": before["name"]})


def test_answers_in_memory_still_need_a_key(crowd) -> None:
    """Last in this module (it turns keys on for its server): once a key exists, an answer
    kept in memory is a 401 without it and the same answer with it."""
    import httpx

    from backend.auth import new_secret, secret_hash

    server, dsn = crowd
    for _ in range(2):  # the second one is answered from memory
        open_tag = _conditional(server, "/subjects")[1]["etag"]
    secret = new_secret()  # a key row as reachlab-admin keys create writes it
    with psycopg.connect(dsn) as conn:
        conn.execute(
            "INSERT INTO api_keys (name, scope, secret_sha256, prefix, created_at) "
            "VALUES ('crowd', 'read', %s, %s, now())",
            (secret_hash(secret), secret[:8]),
        )
    deadline = time.monotonic() + 10.0  # "no key exists" is cached for a few seconds
    while (status := _conditional(server, "/subjects")[0]) == 200:
        assert time.monotonic() < deadline, "keys never enforced"
        time.sleep(0.2)
    assert status == 401
    assert _conditional(server, "/subjects", open_tag)[0] == 401  # no 304 without a key either
    r = httpx.get(
        server.url + "/subjects", headers={"Authorization": f"Bearer {secret}"}, timeout=30
    )
    assert r.status_code == 200 and r.headers["etag"] == open_tag
