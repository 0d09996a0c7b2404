"""Requests racing a delete of what they touch, on the real server and PostgreSQL: each answers
what happened to it (a 404 when its row went first), never a 500.

Before ``backend.rows`` (every route locks what it changes, in one order): a PATCH of a subject
being deleted was a StaleDataError, a GET of a trial's file being deleted an
ObjectDeletedError, a DELETE of a job whose subject was being deleted "Could not refresh
instance".  Each round starts its requests at one barrier, from their own connections; the rows
they race on are written straight to the database (the race is about rows, not readings).
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import httpx
import pytest

from tests.service.conftest import db_rows

pytestmark = pytest.mark.service

ROUNDS = 20  # each pair failed within a few rounds before the fix
FILE = b"race\n" * 1000


@pytest.fixture(scope="module")
def rows(pg_url: str) -> Iterator[Callable[..., list[int]]]:
    """``rows(kind, n, subject_id)``: n trials or jobs of the subject made in the database."""
    from sqlalchemy.orm import Session

    from backend.db import make_engine
    from backend.models import Job, Trial

    engine = make_engine(pg_url)

    def make(kind: str, n: int, subject_id: int) -> list[int]:
        with Session(engine) as session:
            if kind == "trial":
                made: list[Any] = [
                    Trial(subject_id=subject_id, filename=f"r{i}.trc", size=len(FILE),
                          sha256=f"{i:064x}", content=FILE, fmt="trc", rate=100.0,
                          n_frames=1000, analysis={}, features={})
                    for i in range(n)
                ]  # fmt: skip
            else:
                made = [
                    Job(kind="simulate", subject_id=subject_id, params={}, status="queued",
                        progress={"fraction": 0.0, "message": "queued"}, parts_total=1)
                    for _ in range(n)
                ]  # fmt: skip
            session.add_all(made)
            session.commit()
            return [row.id for row in made]

    yield make
    engine.dispose()


def _race(server, requests: list) -> list[httpx.Response]:
    """The requests sent at once, each on its own (already open) connection: (method, path),
    or a function of the client that sends one."""
    clients = [server.client() for _ in requests]
    barrier = threading.Barrier(len(requests), timeout=60)
    for client in clients:
        client.get("/health")  # connected before the barrier: the requests leave together

    def send(i: int) -> httpx.Response:
        barrier.wait()
        if callable(requests[i]):
            return requests[i](clients[i])
        method, path = requests[i]
        if method == "PATCH":
            return clients[i].patch(path, json={"notes": f"round {i}"})
        return clients[i].request(method, path)

    try:
        with ThreadPoolExecutor(len(requests)) as pool:
            return list(pool.map(send, range(len(requests))))
    finally:
        for client in clients:
            client.close()


def _subject(client: httpx.Client) -> int:
    r = client.post("/subjects", json={"name": "race", "mass": 70, "height": 1.7})
    assert r.status_code == 201, r.text
    return r.json()["id"]


def _check(answers: list[httpx.Response], allowed: dict[str, set[int]]) -> None:
    for r in answers:
        assert r.status_code in allowed[r.request.method], (
            r.request.method,
            r.request.url.path,
            r.status_code,
            r.text[:300],
        )
        if r.status_code >= 400:
            assert r.headers["content-type"].startswith("application/problem+json")


def test_patch_racing_delete_of_a_subject(server) -> None:
    with server.client() as client:
        for _ in range(ROUNDS):
            sid = _subject(client)
            answers = _race(
                server, [("DELETE", f"/subjects/{sid}")] + [("PATCH", f"/subjects/{sid}")] * 4
            )
            _check(answers, {"DELETE": {204}, "PATCH": {200, 404}})
            assert client.get(f"/subjects/{sid}").status_code == 404


def test_file_download_racing_delete_of_its_trial(server, rows, pg_url) -> None:
    with server.client() as client:
        sid = _subject(client)
        for _ in range(ROUNDS):
            (tid,) = rows("trial", 1, sid)
            answers = _race(
                server, [("DELETE", f"/trials/{tid}")] + [("GET", f"/trials/{tid}/file")] * 4
            )
            _check(answers, {"DELETE": {204}, "GET": {200, 404}})
            assert all(r.content == FILE for r in answers if r.status_code == 200)
        assert db_rows(pg_url, "SELECT count(*) FROM trials WHERE subject_id = :s", s=sid) == [(0,)]


def test_job_cancel_racing_delete_of_its_subject(server, rows, pg_url) -> None:
    with server.client() as client:
        for _ in range(ROUNDS):
            sid = _subject(client)
            jobs = rows("job", 4, sid)
            answers = _race(
                server, [("DELETE", f"/subjects/{sid}")] + [("DELETE", f"/jobs/{j}") for j in jobs]
            )
            subject, cancels = answers[0], answers[1:]
            assert subject.status_code == 204, subject.text
            _check(cancels, {"DELETE": {200, 404}})
            assert all(r.json()["status"] == "cancelled" for r in cancels if r.status_code == 200)
            assert db_rows(pg_url, "SELECT count(*) FROM jobs WHERE subject_id = :s", s=sid) == [
                (0,)
            ]


def test_upload_racing_delete_of_its_subject(server, shared_data, pg_url) -> None:
    """The subject deleted while its upload is being read: the upload is a 422 naming the
    subject (it was a foreign-key error, a 500), or a 201 when it was stored first (the delete
    then takes it along)."""
    from tests.service.conftest import ue_adl_files

    files = ue_adl_files(shared_data)
    form = {
        "file": ("reach.csv", files["trials"][0].read_bytes()),
        "static": ("static.csv", files["static"].read_bytes()),
    }
    with server.client() as client:
        for _ in range(ROUNDS // 4):
            sid = _subject(client)

            def upload(c: httpx.Client, sid: int = sid) -> httpx.Response:
                return c.post("/trials", data={"subject_id": str(sid)}, files=form)

            up, gone = _race(server, [upload, ("DELETE", f"/subjects/{sid}")])
            assert gone.status_code == 204, gone.text
            assert up.status_code in (201, 422), (up.status_code, up.text[:300])
            if up.status_code == 422:
                assert f"subject_id {sid} does not exist" in up.json()["detail"], up.text
            sql = "SELECT count(*) FROM trials WHERE subject_id = :s"
            assert db_rows(pg_url, sql, s=sid) == [(0,)]


def _waiting_on_locks(engine: Any) -> int:
    from sqlalchemy import text

    with engine.connect() as conn:
        return conn.scalar(
            text(
                "SELECT count(*) FROM pg_stat_activity "
                "WHERE datname = current_database() AND wait_event_type = 'Lock'"
            )
        )


def _until(condition: Callable[[], bool], what: str, timeout: float = 60.0) -> None:
    import time

    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.02)


def test_worker_claim_queued_behind_a_cancel_does_not_deadlock(server, pg_url) -> None:
    """The interleaving that deadlocked, made deterministic: a cancel (DELETE /jobs) holds the
    job row and goes on to its parts while a worker claims one of them.  The worker must wait
    for the job row before it touches a part; claiming the part first (as workers did) held the
    part the cancel waits for while waiting for the job the cancel holds, and PostgreSQL killed
    one of the two.  A third transaction holds the job row so that the cancel, then the claim,
    queue behind it in that order; pg_stat_activity tells when each is waiting."""
    from sqlalchemy import select
    from sqlalchemy.orm import Session

    from backend.db import make_engine
    from backend.models import Job, JobPart
    from worker.tasks import _claim

    engine = make_engine(pg_url)
    try:
        with Session(engine) as session:
            job = Job(kind="simulate", params={}, status="queued", parts_total=2,
                      progress={"fraction": 0.0, "message": "queued"})  # fmt: skip
            session.add(job)
            session.flush()
            session.add_all(JobPart(job_id=job.id, part=p, status="queued") for p in ("a", "b"))
            session.commit()
            job_id = job.id
        assert _waiting_on_locks(engine) == 0
        holder = Session(engine)
        holder.execute(select(Job.id).where(Job.id == job_id).with_for_update())
        with ThreadPoolExecutor(2) as pool, server.client() as client:
            cancel = pool.submit(client.delete, f"/jobs/{job_id}")
            _until(lambda: _waiting_on_locks(engine) >= 1, "the cancel to wait for the job row")

            def claim() -> int | None:
                with Session(engine) as session:
                    return _claim(session, job_id, "a", "w@host")

            claimed = pool.submit(claim)
            _until(lambda: _waiting_on_locks(engine) >= 2, "the claim to wait behind it")
            holder.commit()
            holder.close()
            answer = cancel.result(timeout=60)
            assert claimed.result(timeout=60) is None  # the part was cancelled first
        assert answer.status_code == 200, answer.text
        assert answer.json()["status"] == "cancelled"
        with Session(engine) as session:
            parts = session.execute(
                select(JobPart.part, JobPart.status, JobPart.attempts)
                .where(JobPart.job_id == job_id)
                .order_by(JobPart.part)
            ).all()
        assert [tuple(p) for p in parts] == [("a", "cancelled", 0), ("b", "cancelled", 0)]
    finally:
        engine.dispose()
