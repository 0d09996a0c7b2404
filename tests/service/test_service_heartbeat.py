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
from pathlib import Path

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
# One short part, held at a gate the test opens (tests/service/gated_worker.py): it is killed
# mid-way however fast the solve is, and its beats go on until the test lets it finish.
GATED = {"models": ["hybrid"], "conditions": ["P1"]}


class GatedWorker(Worker):
    """A worker whose simulate parts wait for the file ``env["HB_GATE"]``."""

    def __init__(self, env: dict[str, str], log: Path, name: str) -> None:
        super().__init__(env, log, name)
        self.args[self.args.index("worker.celery_app")] = "tests.service.gated_worker"


@pytest.fixture
def own_service(
    service_env: dict, logs, tmp_path: Path
) -> Iterator[tuple[Server, Worker, dict, str]]:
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
    env["HB_GATE"] = str(tmp_path / "gate")  # created by the test: the parts may finish
    server = Server(env, logs / "api-heartbeat.log")
    victim = GatedWorker(env, logs / "hb-victim.log", f"hbvictim-{os.getpid()}")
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
    rescuer = GatedWorker(env, logs / "hb-rescuer.log", f"hbrescuer-{os.getpid()}")
    gate = Path(env["HB_GATE"])
    try:
        with server.client() as client:
            job = client.post("/jobs", json={"kind": "simulate", "params": GATED}).json()
            wait_for(lambda: _part_row(url, job["id"]), 120, "a running part")
            # The heartbeat advances while the part waits at the gate (the claim writes
            # heartbeat_at = started_at): it is killed after a beat, mid-way by construction.
            beating = wait_for(lambda: _beaten_row(url, job["id"]), BEAT * 12,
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
            # Then the rescuer's sweeper sends it again and the rescuer claims it (at the gate).
            again = wait_for(
                lambda: (r := _part_row(url, job["id"], part)) is not None and r[1] == 2 and r,
                STALE + 240,
                "the part claimed again",
            )
            recovered_in = time.time() - killed_at
            gate.touch()  # now it may finish
            done = poll_job(client, job["id"], timeout=300)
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
        # Re-sent because the heartbeat went stale: not before part_stale_after (the last beat
        # seen may be a beat before the last one: the silence is at least that long).
        silent = (started[0] - last_beat).total_seconds()
        assert silent >= STALE - 1, silent
        assert again[4].startswith(rescuer.name + "@") and started[1] == again[4], started
        assert f"re-sent job {job['id']} part {part}" in rescuer.log_text()
        print(f"\npart {part} claimed again {recovered_in:.1f} s after the kill, {silent:.1f} s "
              "after the last beat seen")  # fmt: skip
    finally:
        rescuer.stop()


def test_heartbeat_settings_refused_out_of_order() -> None:
    assert 3 * BEAT <= STALE  # the defaults themselves
    Settings(heartbeat_interval=10, part_stale_after=30, sweep_interval=29)
    with pytest.raises(ValueError, match="HEARTBEAT_INTERVAL"):
        Settings(heartbeat_interval=31, part_stale_after=90)  # under 3 beats per staleness
    with pytest.raises(ValueError, match="SWEEP_INTERVAL"):
        Settings(sweep_interval=90, part_stale_after=90)  # a stale part seen too late
