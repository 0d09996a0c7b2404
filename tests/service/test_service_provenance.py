"""A job's result says what produced it: the provenance block of an ioc job and of a study's
aggregate (software versions, solver options, the stored files' sha256, how each trial was read,
the conditions the trials formed, the job's parameters)."""

from __future__ import annotations

import hashlib
import importlib.metadata
import io
import json
import os
import subprocess
import sys

import pytest

from reachlab.provenance import SCHEMA
from tests.service.conftest import poll_job
from tests.tiny_subject import tiny_study, upload_tiny

pytestmark = [pytest.mark.service, pytest.mark.slow]

FIT = {"method": "fast", "costs": ["angle_acceleration", "energy"], "nodes": 10}


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> dict:
    return tiny_study(tmp_path_factory.mktemp("tiny-provenance"))


def _sha(tiny: dict) -> dict[str, str]:
    """The uploaded files' sha256, computed here (not by the service)."""
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p, _ in tiny["files"]}


def test_an_ioc_result_and_a_study_aggregate_carry_their_provenance(
    server, running_worker, tiny
) -> None:
    with server.client() as client:
        subject_id = upload_tiny(client, tiny, "prov-ioc")
        job = client.post(
            "/jobs", json={"kind": "ioc", "subject_id": subject_id, "params": FIT}
        ).json()
        sid = upload_tiny(client, tiny, "prov-study")
        study = client.post(
            "/jobs",
            json={"kind": "study", "params": {"subject_ids": [sid], "models": ["hybrid"],
                                              "max_evaluations": 2}},
        ).json()  # fmt: skip
        done = poll_job(client, job["id"], timeout=300)
        assert done["status"] == "succeeded", done
        (item,) = client.get(f"/jobs/{job['id']}/result").json()["items"]
        finished = poll_job(client, study["id"], timeout=300)
        assert finished["status"] == "succeeded", finished
        parts = {
            i["part"]: i["payload"]
            for i in client.get(f"/jobs/{study['id']}/result").json()["items"]
        }
        parquet = client.get(f"/jobs/{job['id']}/tidy/contributions.parquet")
        csv = client.get(f"/jobs/{job['id']}/tidy/contributions.csv")
        report = client.get(f"/jobs/{study['id']}/report.html")
    result = item["payload"]
    prov = result["provenance"]
    assert prov["schema"] == SCHEMA
    assert prov["job"] == {"id": job["id"], "kind": "ioc", "subject_id": subject_id}
    assert {e["file"]: e["sha256"] for e in prov["inputs"]} == _sha(tiny)
    assert sorted(e["trial_id"] for e in prov["inputs"]) == sorted(result["trial_ids"])
    assert prov["grouping"]["conditions"] == result["condition_trials"]
    assert prov["options"] == done["params"]
    for t in map(str, result["trial_ids"]):
        assert prov["analysis"][t]["onset_rule"] == "paper"
    for dist in ("numpy", "scipy", "casadi", "reachlab"):
        assert prov["software"][dist] == importlib.metadata.version(dist), dist
    assert prov["solver"]["ipopt"]["tol"] > 0 and prov["software"]["ipopt"]

    agg = parts["aggregate"]["provenance"]
    assert agg["job"]["kind"] == "study" and agg["options"] == finished["params"]
    assert {e["file"]: e["sha256"] for e in agg["inputs"]} == _sha(tiny)
    subject_part = parts[f"subject/{sid}"]
    assert agg["grouping"]["subjects"] == {"prov-study": subject_part["condition_trials"]}

    # the tidy exports: Parquet holds the block, a CSV points at the JSON result that does
    import pyarrow.parquet as pq

    assert parquet.status_code == 200 and csv.status_code == 200
    meta = pq.read_schema(io.BytesIO(parquet.content)).metadata
    assert json.loads(meta[b"reachlab.provenance"]) == {"ioc": prov}
    assert csv.headers["link"] == (
        f'</jobs/{job["id"]}/result>; rel="describedby"; type="application/json"'
    )
    # the study report says what produced it
    assert report.status_code == 200
    assert "What produced this report" in report.text
    assert f"study job {study['id']}" in report.text
    assert f"CasADi {importlib.metadata.version('casadi')}" in report.text


def _reproduce(url: str, *args: str) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if not k.startswith("REACHLAB_")}
    env["REACHLAB_URL"] = url
    return subprocess.run(
        [sys.executable, "-m", "reachlab", "reproduce", *args, "--remote", "--json"],
        env=env, capture_output=True, text=True, timeout=600,
    )  # fmt: skip


def test_a_job_result_reproduces_against_the_service(server, running_worker, tiny, tmp_path):
    """`reachlab reproduce RESULT.json --remote` checks the recorded trials' sha256 on the
    service, runs the same job there again and compares every number of the two results."""
    with server.client() as client:
        sid = upload_tiny(client, tiny, "prov-reproduce")
        job = client.post("/jobs", json={"kind": "ioc", "subject_id": sid, "params": FIT}).json()
        assert poll_job(client, job["id"], timeout=300)["status"] == "succeeded"
        result = client.get(f"/jobs/{job['id']}/result").json()
        jobs_before = client.get("/jobs").json()["total"]
    path = tmp_path / "result.json"
    path.write_text(json.dumps(result))
    out = _reproduce(server.url, str(path))
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout)
    assert report["reproduced"] and report["other_differences"] == [], report
    assert report["largest_difference"] <= 1e-6 and report["software_changed"] == {}
    assert f"re-running job {job['id']} on {server.url} as job" in out.stderr

    # a recorded number changed: not reproduced, and the place named
    payload = result["items"][0]["payload"]
    payload["phi"] = payload["phi"] + 0.5
    path.write_text(json.dumps(result))
    out = _reproduce(server.url, str(path))
    assert out.returncode == 1, out.stderr
    report = json.loads(out.stdout)
    assert not report["reproduced"] and report["at"] == "ioc.phi"
    assert report["largest_difference"] == pytest.approx(0.5, abs=1e-6)

    # a trial whose stored file is not the one recorded: refused before any job is sent
    payload["provenance"]["inputs"][0]["sha256"] = "0" * 64
    path.write_text(json.dumps(result))
    out = _reproduce(server.url, str(path))
    assert out.returncode == 2 and "its file differs (sha256)" in out.stderr, out.stderr
    with server.client() as client:
        assert client.get("/jobs").json()["total"] == jobs_before + 2
