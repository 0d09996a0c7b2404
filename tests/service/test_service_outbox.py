"""A job sent while the broker is down: 202, kept in the outbox (``jobs.unsent``), and sent by
the sweeper within seconds of the broker's return, not once it is stale (``STALE_AFTER``, an
hour here: only the outbox can send it).

The broker is a redis-server this test starts on a free port, stops and starts again: the
machine's Redis, which other tests and engineers use, is never touched.  Every process it
starts runs in its own process group and is ended however the test ends.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from tests.service.conftest import Server, Worker, db_rows, poll_job

pytestmark = [pytest.mark.service, pytest.mark.slow]

PARAMS = {"models": ["hybrid"], "conditions": ["P1"]}


def test_a_job_sent_while_the_broker_is_down_runs_when_it_is_back(
    own_broker, logs: Path, pg_url: str
) -> None:
    broker, env = own_broker
    env = {**env, "REACHLAB_STALE_AFTER": "3600"}  # the stale-job sweep cannot be what sends it
    api = Server(env, logs / "outbox-api.log")
    worker = Worker(env, logs / "outbox-worker.log", f"woutbox-{os.getpid()}")
    try:
        api.start()
        worker.start()
        with api.client() as client:
            broker.stop()
            r = client.post("/jobs", json={"kind": "simulate", "params": PARAMS})
            assert r.status_code == 202, r.text  # the row is the job
            job_id = r.json()["id"]
            assert "could not enqueue job" in api.log_text()
            sql = "SELECT unsent, status FROM jobs WHERE id = :j"
            assert db_rows(pg_url, sql, j=job_id) == [(True, "queued")]
            broker.start()  # the same port, empty
            done = poll_job(client, job_id, timeout=300)
        assert done["status"] == "succeeded", done
        # sent from the outbox (the stale sweep waits an hour here), by this worker's sweeper or
        # by another's on the same database: under load either may be first, so not which one
        assert db_rows(pg_url, sql, j=job_id) == [(False, "succeeded")]
    finally:
        worker.stop()
        api.stop()


def test_a_job_sent_with_the_broker_up_leaves_the_outbox_at_once(own_broker, logs, pg_url):
    _, env = own_broker
    api = Server(env, logs / "outbox-api-up.log")
    try:
        api.start()
        with api.client() as client:
            r = client.post("/jobs", json={"kind": "simulate", "params": PARAMS})
            assert r.status_code == 202, r.text
            job_id = r.json()["id"]
            assert db_rows(pg_url, "SELECT unsent FROM jobs WHERE id = :j", j=job_id) == [(False,)]
            assert client.delete(f"/jobs/{job_id}").status_code == 200  # no worker here: drop it
    finally:
        api.stop()
