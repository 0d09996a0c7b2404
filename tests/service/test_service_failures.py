"""Failures of real parts: kill -9 of a worker (its pool process, or all of it) in the middle of
a job, and a Redis restart that loses every message (a redis-server of the test's own).  Each
job still completes exactly once: one result row per part, the attempts counted in the jobs
table."""

from __future__ import annotations

import os
import re
import signal
import time
from datetime import timedelta

import pytest

from tests.service.conftest import (
    Server,
    Worker,
    db_rows,
    migrated_pg_database,
    poll_job,
    wait_for,
)

pytestmark = [pytest.mark.service, pytest.mark.slow]

# Parts that take a few seconds: a structure (nodes) no other test uses makes each fresh
# process build its NLP inside the part.
SLOW = {"models": ["angle_jerk"], "conditions": ["P3", "P4"], "nodes": 40}


def running_part(url: str, job_id: int) -> tuple[str, int] | None:
    rows = db_rows(
        url,
        "SELECT part, attempts FROM job_parts WHERE job_id = :j AND status = 'running'",
        j=job_id,
    )
    return rows[0] if rows else None


def assert_exactly_once(url: str, job: dict) -> dict[str, int]:
    assert job["status"] == "succeeded", job
    rows = db_rows(url, "SELECT part FROM results WHERE job_id = :j", j=job["id"])
    parts = [p for (p,) in rows]
    assert len(parts) == len(set(parts)) == job["parts_total"], parts
    return dict(db_rows(url, "SELECT part, attempts FROM job_parts WHERE job_id = :j", j=job["id"]))


def test_kill9_pool_process_mid_job(server, running_worker, pg_url) -> None:
    worker = running_worker
    with server.client() as client:
        job = client.post("/jobs", json={"kind": "simulate", "params": SLOW}).json()
        part, attempts = wait_for(lambda: running_part(pg_url, job["id"]), 120, "a running part")
        assert attempts == 1
        (child,) = worker.children()
        os.kill(child, signal.SIGKILL)  # kill -9 of the process solving the part
        job = poll_job(client, job["id"], timeout=180)
    attempts_by_part = assert_exactly_once(pg_url, job)
    assert attempts_by_part[part] == 2  # redelivered (reject_on_worker_lost) and run again
    assert job["attempts"] == 2
    assert "SIGKILL" in worker.log_text() or "WorkerLostError" in worker.log_text()
    assert worker.alive() and child not in worker.children()


def test_kill9_whole_worker_then_restart(server, worker, worker_factory, pg_url) -> None:
    worker.stop()  # this test's worker alone takes the job
    victim = worker_factory("wkill").start()
    try:
        with server.client() as client:
            job = client.post("/jobs", json={"kind": "simulate", "params": SLOW}).json()
            part, _ = wait_for(lambda: running_part(pg_url, job["id"]), 120, "a running part")
            victim.kill9()  # main process and pool: nothing acks, nothing rejects
            assert not victim.alive()
            time.sleep(1)
            assert client.get(f"/jobs/{job['id']}").json()["status"] == "running"
            victim.start()  # same node name: it re-sends the parts it was running
            job = poll_job(client, job["id"], timeout=180)
        attempts_by_part = assert_exactly_once(pg_url, job)
        assert attempts_by_part[part] == 2

        # The broker will deliver the killed task's message again (after its visibility
        # timeout): a second delivery of every part is a no-op, no second row.
        from celery import Celery

        from backend.dispatch import lane

        app = Celery(broker=victim.env["REACHLAB_BROKER_URL"])
        queue = f"{victim.env['REACHLAB_QUEUE']}.{lane('simulate')}"
        offset = len(victim.log_text())
        for key in attempts_by_part:
            app.send_task("reachlab.run_part", args=(job["id"], key), queue=queue)
        no_ops = re.compile(r"succeeded in [0-9.e-]+s: '(skipped|already done)'")
        wait_for(
            lambda: len(no_ops.findall(victim.log_text()[offset:])) >= len(attempts_by_part),
            60,
            "the duplicate deliveries",
        )
        app.close()
        assert attempts_by_part == assert_exactly_once(pg_url, job)
    finally:
        victim.stop()


def test_redis_restart_loses_no_job(own_broker, logs, pg_url) -> None:
    """A broker restart that loses every message (a redis-server of the test's own, with
    nothing on disk: the machine's Redis is never stopped): the job queued before it is sent
    again once stale, the job created while it was down from the outbox."""
    broker, env = own_broker
    api = Server(env, logs / "restart-api.log")
    try:
        api.start()
        with api.client() as client:
            params = {"models": ["hybrid", "angle_jerk"], "conditions": ["P1"]}
            lost = client.post("/jobs", json={"kind": "simulate", "params": params}).json()
            broker.stop()  # no worker has taken the message: it is gone with the broker
            t0 = time.monotonic()
            r = client.post("/jobs", json={"kind": "simulate", "params": params})
            assert r.status_code == 202  # the row is the job; the broker is not needed now
            assert time.monotonic() - t0 < 60  # the publish gives up (retries of ~1 s)
            while_down = r.json()
            health = client.get("/health")
            assert health.status_code == 503 and health.json()["broker"].startswith("error")
            assert health.json()["database"] == "ok"
            broker.start()  # the same port, empty

            # A worker with a short reliability chain: its sweeper re-sends silent jobs.
            short = {
                **env,
                "REACHLAB_TASK_TIME_LIMIT": "8",
                "REACHLAB_VISIBILITY_TIMEOUT": "9",
                "REACHLAB_STALE_AFTER": "10",
            }
            sweeper = Worker(short, logs / "wsweep.log", f"wsweep-{os.getpid()}")
            try:
                sweeper.start()
                for job in (lost, while_down):
                    done = poll_job(client, job["id"], timeout=180)
                    assert_exactly_once(pg_url, done)
                    assert done["attempts"] == 1
                assert f"re-enqueued stale job {lost['id']}" in sweeper.log_text()
                assert f"sent job {while_down['id']} from the outbox" in sweeper.log_text()
            finally:
                sweeper.stop()
    finally:
        api.stop()


def test_hard_time_limit_fails_the_job(server, worker, worker_factory, pg_url, tmp_path) -> None:
    """A part that outlives the hard time limit is killed and the job fails at once, with the
    reason, instead of waiting for the sweeper."""
    worker.stop()
    short = worker_factory("wlimit")
    short.env = {
        **worker.env,
        # an empty cache of compiled OCPs: one an earlier run left on disk loads in well
        # under the limit (the job then succeeded on a quiet machine)
        "REACHLAB_CACHE_DIR": str(tmp_path / "ocp-cache"),
        "REACHLAB_TASK_TIME_LIMIT": "2",
        "REACHLAB_VISIBILITY_TIMEOUT": "60",
        "REACHLAB_STALE_AFTER": "120",
    }
    short.start()
    try:
        with server.client() as client:
            # A structure no process has built yet, at the largest mesh: its build and solve
            # outlast 2 s (at 90 nodes they took under 2 s on a quiet machine)
            params = {"models": ["hybrid"], "conditions": ["P3"], "nodes": 400}
            job = client.post("/jobs", json={"kind": "simulate", "params": params}).json()
            done = poll_job(client, job["id"], timeout=60)
        assert done["status"] == "failed", done
        assert "hard time limit (2 s)" in done["error"]
        assert db_rows(pg_url, "SELECT count(*) FROM results WHERE job_id = :j", j=job["id"]) == [
            (0,)
        ]
        assert "Hard time limit" in short.log_text()
    finally:
        short.stop()


def test_start_up_recovery_leaves_the_parts_this_incarnation_claimed(make_client) -> None:
    """A restarted worker re-sends the parts its previous incarnation left 'running', not the
    ones it claimed from the queue since it started (those would run twice)."""
    from backend.db import new_session
    from backend.models import Job, JobPart, utcnow
    from worker.sweeper import recover_own

    with migrated_pg_database() as url:
        make_client(url, broker_url="filesystem://")  # the settings new_session and enqueue read
        booted = utcnow()
        before, after = booted - timedelta(minutes=5), booted + timedelta(seconds=1)
        with new_session() as session:
            job = Job(kind="simulate", params={}, status="running", parts_total=3)
            session.add(job)
            session.flush()
            for part, worker, started in [
                ("lost", "w@host", before),
                ("claimed-since", "w@host", after),
                ("someone-else", "v@host", before),
            ]:
                session.add(
                    JobPart(job_id=job.id, part=part, status="running", worker=worker,
                            started_at=started)
                )  # fmt: skip
            session.commit()
            job_id = job.id
        assert recover_own("w@host", booted) == {job_id: ["lost"]}
        # Without a boot time every part under the node name counts as lost.
        assert {job_id: sorted(p) for job_id, p in recover_own("w@host").items()} == {
            job_id: ["claimed-since", "lost"]
        }
