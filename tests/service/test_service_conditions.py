"""Conditions and outcomes through the service (uvicorn + Celery worker processes, PostgreSQL,
Redis): unlabelled trials are grouped by start posture like the CLI does, and a job says when
its science did not converge."""

from __future__ import annotations

import os
import secrets
from datetime import UTC, datetime
from pathlib import Path

import httpx
import pytest

from reachlab.synth import write_study
from tests.service.conftest import Server, Worker, poll_job, start_together

pytestmark = [pytest.mark.service, pytest.mark.slow]

# A small IOC: two smooth costs (energy's solves cost ~10x more), a coarse grid and the bi-level
# search capped at 4 evaluations (no sensitivities to build): the tests' task limit is 40 s.
SMALL = {
    "method": "bilevel",
    "costs": ["hand_jerk", "angle_acceleration"],
    "max_evaluations": 4,
    "nodes": 10,
}


@pytest.fixture(scope="module")
def five_postures(work_dir: Path) -> tuple[Path, dict]:
    """One synthetic subject, two trials from each of the paper's five postures (TRC)."""
    out = work_dir / "five-postures"
    return out, write_study(out, n_subjects=1, trials=2, seed=3)


@pytest.fixture(scope="module")
def off_posture_files(work_dir: Path) -> tuple[Path, dict]:
    """Trials from P1 and P2 (reachlab synth) and from two starts far from every paper posture,
    written with the synth writers: the optimal hybrid reach from there, noise, TRC."""
    import numpy as np

    from reachlab.arm import Subject
    from reachlab.io import write_trc
    from reachlab.ocp import simulate
    from reachlab.synth import MARKERS, RATE_HZ, markers_from_angles, trial_angles

    out = work_dir / "off-posture"
    manifest = write_study(out, n_subjects=1, trials=1, postures=("P1", "P2"), seed=4)
    record = manifest["subjects"][0]
    subject = Subject.from_anthropometry(record["mass"], record["height"])
    rng = np.random.default_rng(0)
    files = {t["file"]: t["condition"] for t in manifest["trials"]}
    for name, start in (("far_a.trc", (-50.0, 120.0)), ("far_b.trc", (30.0, 40.0))):
        nominal = simulate("hybrid", "P1", subject=subject, theta0=np.radians(start))
        assert nominal.converged, nominal.status
        _, theta = trial_angles(nominal, subject, rng, endpoint_sd=0.005, posture_sd_deg=0.5)
        write_trc(out / name, list(MARKERS), markers_from_angles(subject, theta, rng) / 1e3,
                  RATE_HZ)  # fmt: skip
        files[name] = name
    return out, {"subject": record, "files": files}


@pytest.mark.parametrize("backend", ["postgresql", "sqlite"])
def test_groups_are_recomputed_on_upload_and_delete_and_a_label_wins(
    backend, request, make_client, off_posture_files
) -> None:
    client = make_client(
        request.getfixturevalue("pg_url" if backend == "postgresql" else "sqlite_url")
    )
    root, info = off_posture_files
    record = info["subject"]
    subject = client.post(
        "/subjects", json={"name": "off", "mass": record["mass"], "height": record["height"]}
    ).json()

    def upload(name: str, condition: str | None = None) -> dict:
        data = {"subject_id": str(subject["id"])} | ({"condition": condition} if condition else {})
        r = client.post("/trials", data=data, files={"file": (name, (root / name).read_bytes())})
        assert r.status_code == 201, r.text
        return r.json()

    def groups() -> dict[str, str | None]:
        items = client.get("/trials", params={"subject_id": subject["id"]}).json()["items"]
        return {t["filename"]: t["posture_group"] for t in items}

    paper = [f for f, c in info["files"].items() if c in ("P1", "P2")]
    for name in paper:
        upload(name)
    far_a = upload("far_a.trc")
    assert far_a["posture_group"] == far_a["condition_used"] == "S1"
    upload("far_b.trc")
    assert groups() == {**{f: info["files"][f] for f in paper}, "far_a.trc": "S1",
                        "far_b.trc": "S2"}  # fmt: skip
    # the first far group deleted: the other is renumbered
    assert client.delete(f"/trials/{far_a['id']}").status_code == 204
    assert groups()["far_b.trc"] == "S1"
    # a label wins over the start posture, and takes the trial out of the grouping
    labelled = upload("far_a.trc", condition="reach-left")
    assert labelled["posture_group"] is None and labelled["condition_used"] == "reach-left"
    assert groups()["far_b.trc"] == "S1"


def _upload(client: httpx.Client, study: tuple[Path, dict], labelled: bool) -> tuple[dict, dict]:
    root, manifest = study
    record = manifest["subjects"][0]
    subject = client.post(
        "/subjects",
        json={"name": f"{record['name']}-{'labelled' if labelled else 'unlabelled'}",
              "mass": record["mass"], "height": record["height"]},
    ).json()  # fmt: skip
    trials = {}
    for t in manifest["trials"]:
        data = {"subject_id": str(subject["id"])}
        if labelled:
            data["condition"] = t["condition"]
        r = client.post(
            "/trials", data=data, files={"file": (t["file"], (root / t["file"]).read_bytes())}
        )
        assert r.status_code == 201, r.text
        trials[t["file"]] = r.json()
    return subject, trials


def _ioc(client: httpx.Client, subject_id: int, params: dict) -> tuple[dict, dict | None]:
    r = client.post("/jobs", json={"kind": "ioc", "subject_id": subject_id, "params": params})
    assert r.status_code == 202, r.text
    job = poll_job(client, r.json()["id"], timeout=300)
    if job["status"] != "succeeded":
        return job, None
    return job, client.get(f"/jobs/{job['id']}/result").json()["items"][0]["payload"]


def test_unlabelled_trials_are_grouped_by_start_posture_and_fit_as_labelled_ones(
    server, running_worker, five_postures
) -> None:
    _, manifest = five_postures
    truth = {t["file"]: t["condition"] for t in manifest["trials"]}
    with server.client() as client:
        plain, unlabelled = _upload(client, five_postures, labelled=False)
        # every trial shows its group before any job is launched
        listed = client.get("/trials", params={"subject_id": plain["id"]}).json()["items"]
        for t in [*unlabelled.values(), *listed]:
            assert t["condition"] is None
            assert t["posture_group"] == t["condition_used"] == truth[t["filename"]]
        one = client.get(f"/trials/{listed[0]['id']}").json()
        assert one["posture_group"] == truth[one["filename"]]
        named, labelled = _upload(client, five_postures, labelled=True)
        for f, t in labelled.items():
            assert t["posture_group"] is None and t["condition_used"] == truth[f]  # label wins

        job_a, a = _ioc(client, plain["id"], SMALL)
        job_b, b = _ioc(client, named["id"], SMALL)
        assert job_a["status"] == job_b["status"] == "succeeded", (job_a, job_b)
        assert a is not None and b is not None
        # the same five conditions, made of the same files
        name_of = {t["id"]: f for trials in (unlabelled, labelled) for f, t in trials.items()}
        for payload in (a, b):
            assert sorted(payload["condition_trials"]) == ["P1", "P2", "P3", "P4", "P5"]
        files_a = {c: sorted(name_of[i] for i in ids) for c, ids in a["condition_trials"].items()}
        files_b = {c: sorted(name_of[i] for i in ids) for c, ids in b["condition_trials"].items()}
        assert files_a == files_b
        assert all(truth[f] == c for c, fs in files_a.items() for f in fs)
        # ... and the same IOC result
        assert a["status"] == b["status"] and a["n_solves"] == b["n_solves"]
        assert a["phi"] == pytest.approx(b["phi"], rel=1e-9)
        for cost in SMALL["costs"]:
            assert a["weights_normalised"][cost] == pytest.approx(
                b["weights_normalised"][cost], rel=1e-9
            )
        assert (
            job_a["outcome"]
            == job_b["outcome"]
            == ("converged" if a["status"] == "converged" else "not_converged")
        )

        # deleting trials regroups the rest: a lone start keeps a group of its own
        p3 = [t["id"] for f, t in unlabelled.items() if truth[f] == "P3"]
        assert client.delete(f"/trials/{p3[0]}").status_code == 204
        after = client.get("/trials", params={"subject_id": plain["id"]}).json()["items"]
        assert {t["id"]: t["posture_group"] for t in after} == {
            t["id"]: truth[f] for f, t in unlabelled.items() if t["id"] != p3[0]
        }


def test_an_ioc_at_its_evaluation_cap_is_a_succeeded_job_that_did_not_converge(
    server, running_worker, five_postures
) -> None:
    with server.client() as client:
        subject, trials = _upload(client, five_postures, labelled=False)
        ids = [t["id"] for t in trials.values() if t["posture_group"] in ("P1", "P2")]
        params = {**SMALL, "trial_ids": ids}
        job, payload = _ioc(client, subject["id"], params)
        assert job["status"] == "succeeded" and payload is not None
        assert payload["status"] == "not_converged" and payload["converged"] is False
        assert job["outcome"] == "not_converged" and "evaluation cap" in job["outcome_detail"]
        listed = client.get("/jobs", params={"kind": "ioc", "subject_id": subject["id"]}).json()
        assert [j["outcome"] for j in listed["items"]] == ["not_converged"]
        for outcome, expected in (("not_converged", [job["id"]]), ("converged", [])):
            query = {"subject_id": subject["id"], "outcome": outcome}
            assert [j["id"] for j in client.get("/jobs", params=query).json()["items"]] == expected


def test_the_solve_wall_time_setting_reaches_ipopt(
    service_env, logs, pg_url, five_postures
) -> None:
    """A server and worker of their own (own queue) with a 1 µs cap per IPOPT run: no inner
    solve converges, so the IOC job fails and the comparison counts every prediction out."""
    env = {
        **service_env,
        "REACHLAB_QUEUE": f"reachlab-walltime-{os.getpid()}-{secrets.token_hex(2)}",
        "REACHLAB_SOLVE_MAX_WALL_TIME": "1e-6",
    }
    server = Server(env, logs / "api-walltime.log")
    worker = Worker(env, logs / "walltime.log", f"walltime-{os.getpid()}")
    try:
        start_together(server, worker)
        with server.client() as client:
            subject, trials = _upload(client, five_postures, labelled=False)
            ids = [t["id"] for t in trials.values() if t["posture_group"] in ("P1", "P4")]
            params = {**SMALL, "method": "fast", "trial_ids": ids}
            job, payload = _ioc(client, subject["id"], params)
            assert job["status"] == "failed" and payload is None
            assert "no inner solve converged" in job["error"]
            assert job["outcome"] is None
            r = client.post(
                "/jobs",
                json={"kind": "compare", "subject_id": subject["id"],
                      "params": {"models": ["angle_jerk"], "trial_ids": ids}},
            )  # fmt: skip
            job = poll_job(client, r.json()["id"], timeout=120)
            assert job["status"] == "succeeded", job
            assert job["outcome"] == "not_converged" and "angle_jerk" in job["outcome_detail"]
            result = client.get(f"/jobs/{job['id']}/result").json()["items"][0]["payload"]
            assert result["n_not_converged"] == 2
            assert result["delta_paths_mean_cm2"]["angle_jerk"] is None
    finally:
        worker.stop()
        server.stop()


@pytest.mark.parametrize("backend", ["postgresql", "sqlite"])
def test_the_migration_groups_the_trials_already_there(backend, tmp_path) -> None:
    import numpy as np
    from alembic import command
    from alembic.config import Config
    from sqlalchemy import MetaData, create_engine, insert, text

    from tests.service.conftest import ROOT, create_pg_database, drop_pg_database

    name, url = (
        create_pg_database() if backend == "postgresql" else (None, f"sqlite:///{tmp_path}/m.db")
    )
    cfg = Config(str(ROOT / "alembic.ini"))
    cfg.attributes.update(url=url, configure_logger=False)
    try:
        command.upgrade(cfg, "0002")
        engine = create_engine(url)
        meta = MetaData()
        meta.reflect(engine, only=["subjects", "trials"])
        subjects, trials = meta.tables["subjects"], meta.tables["trials"]
        starts = {"a": (-89.0, 91.0), "b": (-40.0, 60.0), "c": (1.0, 88.0), "d": (-90.0, 91.0)}
        labels = {"d": "mine"}
        with engine.begin() as conn:
            now = datetime.now(UTC)
            row = dict(name="old", mass=70.0, height=1.76, attributes={}, created_at=now,
                       updated_at=now)  # fmt: skip
            sid = conn.execute(insert(subjects).values(**row)).inserted_primary_key[0]
            for f, start in starts.items():
                conn.execute(
                    insert(trials).values(
                        subject_id=sid, condition=labels.get(f), filename=f, size=1, sha256="0",
                        content=b"x", fmt="trc", rate=100.0, n_frames=1, features={},
                        analysis={"theta0": np.radians(start).tolist()},
                        created_at=datetime.now(UTC),
                    )
                )  # fmt: skip
        command.upgrade(cfg, "head")
        with engine.connect() as conn:
            got = dict(conn.execute(text("SELECT filename, posture_group FROM trials")).all())
        engine.dispose()
        assert got == {"a": "P2", "b": "S1", "c": "P1", "d": None}
        command.downgrade(cfg, "0002")
    finally:
        if name:
            drop_pg_database(name)
