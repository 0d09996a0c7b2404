"""Jobs end to end: a uvicorn server and a Celery worker (processes, as docker-compose.yml runs
them) on PostgreSQL and Redis.  Results are checked against the library run in this process."""

from __future__ import annotations

import csv
import io
import time
from pathlib import Path

import httpx
import pytest

from tests.service.conftest import (
    db_rows,
    poll_job,
    problem_ok,
    ue_adl_files,
    ue_adl_subject,
    wait_for,
)

pytestmark = [pytest.mark.service, pytest.mark.slow]


def upload_subject(client: httpx.Client, shared: Path, n: int = 1, condition: str = "FR"):
    subject = client.post("/subjects", json=ue_adl_subject(shared)).json()
    files = ue_adl_files(shared, n=n)
    ids = []
    for path in files["trials"]:
        r = client.post(
            "/trials",
            data={"subject_id": str(subject["id"]), "condition": condition},
            files={
                "file": (path.name, path.read_bytes()),
                "static": (files["static"].name, files["static"].read_bytes()),
            },
        )
        assert r.status_code == 201, r.text
        ids.append(r.json()["id"])
    return subject, ids


def test_simulate_job(server, running_worker, shared_data) -> None:
    from reachlab.arm import Subject
    from reachlab.ocp import simulate

    with server.client() as client:
        subject, _ = upload_subject(client, shared_data)
        params = {"models": ["hybrid", "angle_jerk"], "conditions": ["P2"]}
        r = client.post(
            "/jobs", json={"kind": "simulate", "subject_id": subject["id"], "params": params}
        )
        assert r.status_code == 202, r.text
        assert r.headers["location"] == f"/jobs/{r.json()['id']}"
        job = poll_job(client, r.json()["id"])
        assert job["status"] == "succeeded", job
        assert job["parts_total"] == job["parts_done"] == 2
        assert job["progress"]["fraction"] == 1.0 and job["attempts"] == 1
        assert job["worker"].startswith(running_worker.name)

        result = client.get(f"/jobs/{job['id']}/result").json()
        assert result["complete"] and len(result["items"]) == 2
        by_model = {item["model"]: item for item in result["items"]}
        arm = Subject.from_anthropometry(subject["mass"], subject["height"])
        for model in params["models"]:
            payload = by_model[model]["payload"]
            direct = simulate(model, "P2", subject=arm)  # the library, in this process
            assert payload["converged"] is direct.converged is True
            assert payload["cost"] == pytest.approx(direct.cost, rel=1e-5)
            assert payload["endpoint"]["y"] == pytest.approx(direct.endpoint[1], abs=1e-5)
            assert len(payload["trajectory"]["t"]) == len(direct.t)

        table = list(csv.DictReader(io.StringIO(client.get(f"/jobs/{job['id']}/result.csv").text)))
        assert sorted(row["model"] for row in table) == sorted(params["models"])
        for row in table:
            assert float(row["cost"]) == pytest.approx(by_model[row["model"]]["payload"]["cost"])

        listed = client.get("/jobs", params={"kind": "simulate", "status": "succeeded"}).json()
        assert job["id"] in [j["id"] for j in listed["items"]]
        # A finished job cannot be cancelled.
        problem_ok(client.delete(f"/jobs/{job['id']}"), 409)


def test_ioc_job(server, running_worker, shared_data) -> None:
    with server.client() as client:
        subject, trial_ids = upload_subject(client, shared_data, n=2)
        params = {
            "method": "bilevel",
            "target": "point",
            "costs": ["angle_acceleration", "energy"],
            # long enough to be seen running: the worker writes progress at most every 0.5 s,
            # and 6 evaluations of one condition ran in under that on a quiet machine
            "max_evaluations": 20,
        }
        r = client.post(
            "/jobs", json={"kind": "ioc", "subject_id": subject["id"], "params": params}
        )
        assert r.status_code == 202, r.text
        job_id = r.json()["id"]
        seen: list[dict] = []

        def finished() -> dict | None:
            job = client.get(f"/jobs/{job_id}").json()
            seen.append(job["progress"])
            return job if job["status"] in ("succeeded", "failed", "cancelled") else None

        job = wait_for(finished, 180, "the IOC job", every=0.3)
        assert job["status"] == "succeeded", job
        payload = client.get(f"/jobs/{job_id}/result").json()["items"][0]["payload"]
        assert payload["trial_ids"] == trial_ids
        assert payload["method"] == "bilevel" and payload["n_solves"] >= 1
        phis = [h["phi"] for h in payload["history"] if h.get("phi") is not None]
        assert phis and payload["phi"] == pytest.approx(min(phis))  # the best evaluation kept
        assert set(payload["weights"]) >= {"angle_acceleration", "energy"}
        # Progress came from the library's callback through the jobs table while it ran.
        assert any(p.get("message") and p.get("fraction", 0) > 0 for p in seen[:-1]), seen[-3:]


def test_cancel_stops_between_solves(server, running_worker, pg_url) -> None:
    with server.client() as client:
        params = {
            "models": ["hybrid", "energy", "torque", "angle_jerk"],
            "conditions": ["P1", "P3", "P4", "P5"],
        }
        job = client.post("/jobs", json={"kind": "simulate", "params": params}).json()
        wait_for(
            lambda: client.get(f"/jobs/{job['id']}").json()["parts_done"] >= 1, 120, "a first part"
        )
        r = client.delete(f"/jobs/{job['id']}")
        assert r.status_code == 200 and r.json()["status"] == "cancelled"
        at_cancel = r.json()["parts_done"]
        assert client.delete(f"/jobs/{job['id']}").json()["status"] == "cancelled"  # idempotent

        def stopped_parts() -> bool:  # queued parts are skipped, not solved
            rows = db_rows(pg_url, "SELECT status FROM job_parts WHERE job_id = :j", j=job["id"])
            return all(s in ("done", "cancelled") for (s,) in rows)

        wait_for(stopped_parts, 30, "the worker to drop the cancelled job's parts")
        results = db_rows(pg_url, "SELECT count(*) FROM results WHERE job_id = :j", j=job["id"])
        assert results[0][0] <= at_cancel + 1  # at most the solve that was running
        assert results[0][0] < 16
        final = client.get(f"/jobs/{job['id']}").json()
        assert final["status"] == "cancelled" and final["finished_at"]


def test_compare_and_study_jobs(server, running_worker, shared_data) -> None:
    """compare: models against a subject's trials; study: one part per subject (fan-out),
    then the aggregate part, sent when the subject parts are done."""
    with server.client() as client:
        subject, trial_ids = upload_subject(client, shared_data, n=2)
        other = client.post("/subjects", json=ue_adl_subject(shared_data, "ADL002")).json()
        folder = shared_data / "ue_adl" / "ADL002"
        for i in (1, 2):
            r = client.post(
                "/trials",
                data={"subject_id": str(other["id"]), "condition": "FR"},
                files={
                    "file": (f"ADL002FR{i}.csv", (folder / f"ADL002FR{i}.csv").read_bytes()),
                    "static": ("s.csv", (folder / "ADL002_static.csv").read_bytes()),
                },
            )
            assert r.status_code == 201, r.text
        # A known generating mix (any subject may carry one): its study part gets the true
        # contributions, and the aggregate the recovery check; the other subject neither.
        mix = {"weights": {"angle_acceleration": 1.0}, "atypical": False}
        r = client.patch(f"/subjects/{subject['id']}", json={"attributes": {"generating_mix": mix}})
        assert r.status_code == 200, r.text
        compare = client.post(
            "/jobs",
            json={
                "kind": "compare",
                "subject_id": subject["id"],
                "params": {"models": ["angle_jerk"]},
            },
        ).json()
        study = client.post(
            "/jobs",
            json={
                "kind": "study",
                "params": {
                    "subject_ids": [subject["id"], other["id"]],
                    "models": ["angle_jerk"],
                    "max_evaluations": 3,
                },
            },
        ).json()
        assert study["parts_total"] == 3  # two subjects + the aggregate

        done = poll_job(client, compare["id"], timeout=180)
        assert done["status"] == "succeeded", done
        payload = client.get(f"/jobs/{compare['id']}/result").json()["items"][0]["payload"]
        assert payload["trial_ids"] == trial_ids and payload["models"] == ["angle_jerk"]
        assert payload["delta_paths"]["angle_jerk"]["FR"] > 0  # an area between two paths

        # A fan-out job's progress is the share of all its parts: under 100 % until the last.
        running_fractions = []
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline:
            seen = client.get(f"/jobs/{study['id']}").json()
            if seen["status"] in ("succeeded", "failed", "cancelled"):
                break
            if seen["status"] == "running":
                running_fractions.append(seen["progress"]["fraction"])
            time.sleep(0.2)
        assert running_fractions and max(running_fractions) < 1.0
        done = poll_job(client, study["id"], timeout=240)
        assert done["status"] == "succeeded", done
        items = {i["part"]: i for i in client.get(f"/jobs/{study['id']}/result").json()["items"]}
        assert set(items) == {f"subject/{subject['id']}", f"subject/{other['id']}", "aggregate"}
        aggregate = items["aggregate"]["payload"]
        assert len(aggregate["subjects"]) == 2
        known = items[f"subject/{subject['id']}"]["payload"]["generating"]
        assert known["weights"] == mix["weights"] and known["atypical"] is False
        assert set(known["contributions"]) == {"FR"}
        assert known["contributions"]["FR"]["angle_acceleration"] == pytest.approx(1.0)
        assert "generating" not in items[f"subject/{other['id']}"]["payload"]
        recovery = aggregate["recovery"]
        assert set(recovery["per_subject"]) == {subject["name"]}
        assert recovery["typical_total"] == 1
        # The aggregate was made from the subject parts: it finished after both of them.
        assert items["aggregate"]["created_at"] >= max(
            items[k]["created_at"] for k in items if k != "aggregate"
        )
        # The study report: HTML with its figures and the tables as CSV, from the aggregate.
        report = client.get(f"/jobs/{study['id']}/report.html")
        assert report.status_code == 200 and "text/html" in report.headers["content-type"]
        assert "Fig. 6B" in report.text and "plotly" in report.text.lower()
        table3 = client.get(f"/jobs/{study['id']}/report/table3.csv").text.splitlines()
        assert table3[0] == "subject,error_cm" and len(table3) == 3
        not_study = client.get(f"/jobs/{compare['id']}/report.html")
        assert not_study.status_code == 409
        assert not_study.headers["content-type"].startswith("application/problem+json")
