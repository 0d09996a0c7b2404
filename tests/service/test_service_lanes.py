"""Interactive work never waits behind batch work: a study's parts go to the batch lane, a
simulate to the interactive lane, each consumed by its own worker (docker-compose.yml's worker
command with REACHLAB_WORKER_QUEUES, as the `worker` and `worker-interactive` services run it)."""

from __future__ import annotations

import os
import secrets
from collections.abc import Iterator
from datetime import datetime
from pathlib import Path

import httpx
import pytest

from tests.service.conftest import (
    Server,
    Worker,
    poll_job,
    start_together,
    ue_adl_files,
    ue_adl_subject,
    wait_for,
)

pytestmark = [pytest.mark.service, pytest.mark.slow]


@pytest.fixture(scope="module")
def lanes(service_env: dict, logs: Path) -> Iterator[tuple[Server, Worker, Worker]]:
    # A queue of its own: the session's two-lane worker (other modules) must not take our jobs.
    env = {**service_env, "REACHLAB_QUEUE": f"reachlab-lanes-{secrets.token_hex(3)}"}
    tag = os.getpid()
    server = Server(env, logs / "lanes-api.log")
    batch = Worker({**env, "REACHLAB_WORKER_QUEUES": "batch"}, logs / "batch.log", f"batch-{tag}")
    inter = Worker(
        {**env, "REACHLAB_WORKER_QUEUES": "interactive"}, logs / "inter.log", f"inter-{tag}"
    )
    try:
        start_together(server, batch, inter)
        yield server, batch, inter
    finally:
        for proc in (inter, batch, server):
            proc.stop()


def _t(stamp: str) -> float:
    return datetime.fromisoformat(stamp.replace("Z", "+00:00")).timestamp()


def _subject(client: httpx.Client, shared: Path, name: str) -> int:
    subject = client.post("/subjects", json=ue_adl_subject(shared, name)).json()
    files = ue_adl_files(shared, name, n=2)
    for path in files["trials"]:
        r = client.post(
            "/trials",
            data={"subject_id": str(subject["id"]), "condition": "FR"},
            files={
                "file": (path.name, path.read_bytes()),
                "static": (files["static"].name, files["static"].read_bytes()),
            },
        )
        assert r.status_code == 201, r.text
    return subject["id"]


def test_interactive_job_does_not_wait_behind_a_study(lanes, shared_data) -> None:
    server, batch, inter = lanes
    with server.client() as client:
        ids = [_subject(client, shared_data, n) for n in ("ADL001", "ADL002")]
        study = client.post(
            "/jobs",
            json={
                "kind": "study",
                "params": {"subject_ids": ids, "models": ["angle_jerk"], "max_evaluations": 6},
            },
        ).json()
        wait_for(
            lambda: client.get(f"/jobs/{study['id']}").json()["status"] == "running",
            60,
            "the study to start",
        )
        sim = client.post(
            "/jobs", json={"kind": "simulate", "params": {"models": ["angle_jerk"]}}
        ).json()
        done = poll_job(client, sim["id"], timeout=120)
        assert done["status"] == "succeeded", done
        seen_study = client.get(f"/jobs/{study['id']}").json()
        # Discriminating only if the study was still busy on the only batch worker meanwhile.
        assert seen_study["status"] == "running", seen_study
        assert seen_study["parts_done"] < seen_study["parts_total"]
        assert done["worker"].startswith(inter.name), done
        solve = _t(done["finished_at"]) - _t(done["started_at"])
        total = _t(done["finished_at"]) - _t(done["created_at"])
        # Its own solve time plus a few seconds of queueing, not a study part's minutes.
        assert total <= solve + 5.0, (total, solve)
        print(f"\nlanes: simulate solved in {solve:.1f} s, done {total:.1f} s after submission")

        parts = client.get(f"/jobs/{study['id']}/result").json()["items"]
        assert all(p["worker"].startswith(batch.name) for p in parts), parts
        client.delete(f"/jobs/{study['id']}")  # no need to finish it
