"""Recovery in minutes: a worker killed for good (kill -9, never restarted) mid-part, with the
heartbeat settings at their defaults and the reliability chain at its defaults too (a 3300 s
time limit, the broker's redelivery after 3600 s, the job-level sweep after 3900 s), so only
the part heartbeat can bring the part back.  Only the sweep cadence is the tests' 1 s.

Its own database, queue, API process and workers: no other test's worker may sweep or run it.
"""

from __future__ import annotations

import os
import secrets
import threading
import time
from collections.abc import Iterator
from datetime import datetime

import pytest

from backend.settings import Settings
from tests.service.conftest import (
    Server,
    Worker,
    create_pg_database,
    db_rows,
    drop_pg_database,
    poll_job,
    wait_for,
)

pytestmark = [pytest.mark.service, pytest.mark.slow]

BEAT = Settings.model_fields["heartbeat_interval"].default
HB_REDIS_DB = 14  # the service tests use 5-10, the browser tests 13
STALE = Settings.model_fields["part_stale_after"].default
# Parts long enough to be killed in the middle of (a fresh process builds this NLP in the part):
# energy at 300 intervals, 21 s (P3) and 29 s (P4) in a fresh process on a quiet machine, so the
# first beat (5 s after the claim) comes well before the part ends.  At 100 intervals a part
# had become ~6 s as the engine got faster, and a beat at 5 s sometimes found it done already.
SLOW = {"models": ["energy"], "conditions": ["P3", "P4"], "nodes": 300}


@pytest.fixture
def own_service(service_env: dict, logs) -> Iterator[tuple[Server, Worker, dict, str]]:
    """API process and the victim worker, started side by side on a fresh database."""
    name, url = create_pg_database(migrated=True)
    env = {
        k: v
        for k, v in service_env.items()
        if k not in ("REACHLAB_TASK_TIME_LIMIT", "REACHLAB_VISIBILITY_TIMEOUT")
        and k not in ("REACHLAB_STALE_AFTER", "REACHLAB_DATABASE_URL", "REACHLAB_QUEUE")
    }
    env["REACHLAB_DATABASE_URL"] = url
    env["REACHLAB_QUEUE"] = f"reachlab-heartbeat-{os.getpid()}-{secrets.token_hex(2)}"
    # A Redis database of its own: kombu's unacked messages live in one hash per database, and
    # the session's workers (visibility timeout 44 s) would restore the killed worker's message
    # long before the heartbeat goes stale, hiding what this test is about.
    env["REACHLAB_BROKER_URL"] = env["REACHLAB_BROKER_URL"].rsplit("/", 1)[0] + f"/{HB_REDIS_DB}"
    server = Server(env, logs / "api-heartbeat.log")
    victim = Worker(env, logs / "hb-victim.log", f"hbvictim-{os.getpid()}")
    try:
        starting = threading.Thread(target=victim.start)
        starting.start()
        server.start()
        starting.join()
        assert victim.alive()
        yield server, victim, env, url
    finally:
        victim.stop()
        server.stop()
        drop_pg_database(name)
        import redis

        client = redis.Redis.from_url(env["REACHLAB_BROKER_URL"])
        client.flushdb()
        client.close()


def _part_row(url: str, job_id: int, part: str | None = None) -> tuple | None:
    """The first running part (by name), or ``part`` while it runs: a worker with several
    processes runs both parts at once."""
    rows = db_rows(
        url,
        "SELECT part, attempts, started_at, heartbeat_at, worker FROM job_parts "
        "WHERE job_id = :j AND status = 'running' ORDER BY part",
        j=job_id,
    )
    rows = [r for r in rows if part is None or r[0] == part]
    return rows[0] if rows else None


def _beaten_row(url: str, job_id: int) -> tuple | None:
    """The first running part (by name) whose heartbeat has advanced since its claim."""
    rows = db_rows(
        url,
        "SELECT part, attempts, started_at, heartbeat_at, worker FROM job_parts "
        "WHERE job_id = :j AND status = 'running' AND heartbeat_at > started_at ORDER BY part",
        j=job_id,
    )
    return rows[0] if rows else None


def test_killed_worker_part_resent_by_heartbeat(own_service, logs) -> None:
    server, victim, env, url = own_service
    rescuer = Worker(env, logs / "hb-rescuer.log", f"hbrescuer-{os.getpid()}")
    try:
        with server.client() as client:
            job = client.post("/jobs", json={"kind": "simulate", "params": SLOW}).json()
            wait_for(lambda: _part_row(url, job["id"]), 120, "a running part")
            # The heartbeat advances while a part computes (the claim writes heartbeat_at =
            # started_at): whichever running part beats first is the one killed mid-way.
            beating = wait_for(lambda: _beaten_row(url, job["id"]), BEAT * 4,
                               "a heartbeat after the claim")  # fmt: skip
            part = beating[0]
            assert beating[1] == 1
            victim.kill9()  # main process and pool: nothing acks, nothing rejects, no restart
            killed_at = time.time()
            last_beat: datetime = beating[3]

            rescuer.start()  # another worker, never the victim's node name
            # Until the heartbeat is stale the part is left alone (its worker may be alive).
            time.sleep(5)
            row = _part_row(url, job["id"], part)
            assert row is not None and row[0] == part and row[1] == 1, row

            done = poll_job(client, job["id"], timeout=STALE + 150)
            recovered_in = time.time() - killed_at
        assert done["status"] == "succeeded", done
        parts = dict(
            db_rows(url, "SELECT part, attempts FROM job_parts WHERE job_id = :j", j=job["id"])
        )
        assert parts[part] == 2, parts  # started again once, by the rescuer
        results = db_rows(url, "SELECT part FROM results WHERE job_id = :j", j=job["id"])
        assert sorted(p for (p,) in results) == sorted(parts)
        (started,) = db_rows(
            url,
            "SELECT started_at, worker FROM job_parts WHERE job_id = :j AND part = :p",
            j=job["id"],
            p=part,
        )
        # Re-sent because the heartbeat went stale: not before part_stale_after, soon after.
        silent = (started[0] - last_beat).total_seconds()
        assert STALE - 1 <= silent <= STALE + 30, silent
        assert started[1].startswith(rescuer.name + "@"), started
        assert f"re-sent job {job['id']} part {part}" in rescuer.log_text()
        assert recovered_in < STALE + 90, recovered_in  # the silence, then the part again
    finally:
        rescuer.stop()


def test_heartbeat_settings_refused_out_of_order() -> None:
    assert 3 * BEAT <= STALE  # the defaults themselves
    Settings(heartbeat_interval=10, part_stale_after=30, sweep_interval=29)
    with pytest.raises(ValueError, match="HEARTBEAT_INTERVAL"):
        Settings(heartbeat_interval=31, part_stale_after=90)  # under 3 beats per staleness
    with pytest.raises(ValueError, match="SWEEP_INTERVAL"):
        Settings(sweep_interval=90, part_stale_after=90)  # a stale part seen too late
