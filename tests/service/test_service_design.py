"""A design job end to end (API, Celery worker, dashboard JSON), against the library run in this
process, and its bad parameters refused as problems before anything is queued."""

from __future__ import annotations

import pytest

from tests.service.conftest import poll_job, problem_ok

pytestmark = [pytest.mark.service, pytest.mark.slow]

PARAMS = {
    "shoulder_deg": [-90.0, -60.0],
    "elbow_deg": [105.0, 135.0],
    "budget": 6,
    "conditions": 2,
    "min_trials": 2,
    "noise_mm": 2.0,
}


def test_design_job(server, running_worker) -> None:
    from reachlab.arm import Subject
    from reachlab.design import Noise, design, workspace_grid

    with server.client() as client:
        r = client.post("/jobs", json={"kind": "design", "params": PARAMS})
        assert r.status_code == 202, r.text
        job = poll_job(client, r.json()["id"])
        assert job["status"] == "succeeded", job
        assert job["outcome"] == "converged", job
        stored = client.get(f"/jobs/{job['id']}").json()["params"]
        assert stored["rivals"]["hybrid"] == "hybrid"  # the defaults are stored with the job
        payload = client.get(f"/jobs/{job['id']}/result").json()["items"][0]["payload"]

    subject = Subject.from_anthropometry()
    direct = design(
        stored["rivals"], subject,
        workspace_grid(subject, shoulder_deg=PARAMS["shoulder_deg"], elbow_deg=PARAMS["elbow_deg"]),
        budget=6, n_conditions=2, min_trials=2, noise=Noise(sd_m=0.002),
    )  # fmt: skip
    got = {c["name"]: c["trials"] for c in payload["recommended"]["conditions"]}
    assert got == {c["name"]: c["trials"] for c in direct["recommended"]["conditions"]}
    assert sum(got.values()) == 6
    assert payload["recommended"]["criterion"] == pytest.approx(
        direct["recommended"]["criterion"], rel=1e-4
    )
    assert [r["name"] for r in payload["ranking"]] == [r["name"] for r in direct["ranking"]]
    assert set(payload["figures"]) == {"workspace", "paths"}
    assert payload["provenance"]["job"]["kind"] == "design"


def test_design_bad_params(server) -> None:
    with server.client() as client:
        bad = [
            {**PARAMS, "budget": 3},  # 2 conditions × 2 trials do not fit
            {**PARAMS, "rivals": {"x": "no_such_model"}},
            {**PARAMS, "rivals": {"x": {"angle_jerk": -1.0}}},
            {**PARAMS, "rivals": {"x": {"nope": 1.0}}},
            {**PARAMS, "rivals": {"x": {"torque": 1.0}}, "costs": ["energy", "angle_jerk"]},
            # 24 × 12 candidates: over the cap
            {**PARAMS, "shoulder_deg": list(range(-180, 180, 15)),
             "elbow_deg": list(range(0, 180, 15))},
        ]  # fmt: skip
        for params in bad:
            problem_ok(client.post("/jobs", json={"kind": "design", "params": params}), 422)


def test_design_noise_from_the_subjects_trials(server, running_worker, tmp_path) -> None:
    """Without noise_mm, the job measures the noise from its subject's grouped trials (the
    library's Noise.from_conditions on the same recordings, read as the CLI reads them)."""
    from reachlab.analysis import load_trial
    from reachlab.arm import Subject
    from reachlab.design import Noise
    from reachlab.ioc import conditions_from_trials
    from tests.tiny_subject import tiny_study, upload_tiny

    tiny = tiny_study(tmp_path)
    params = {k: v for k, v in PARAMS.items() if k != "noise_mm"}
    with server.client() as client:
        subject_id = upload_tiny(client, tiny)
        r = client.post(
            "/jobs", json={"kind": "design", "subject_id": subject_id, "params": params}
        )
        job = poll_job(client, r.json()["id"])
        assert job["status"] == "succeeded", job
        payload = client.get(f"/jobs/{job['id']}/result").json()["items"][0]["payload"]
    noise = payload["noise"]
    assert noise["source"] == "measured: residuals of 6 trials in 2 conditions"
    rec = tiny["record"]
    arm = Subject.from_anthropometry(rec["mass"], rec["height"])
    trials = [load_trial(p, subject=arm) for p, _ in tiny["files"]]
    direct = Noise.from_conditions(conditions_from_trials(trials, [c for _, c in tiny["files"]]))
    assert noise["sd_m"] == pytest.approx(direct.sd_m, rel=1e-3)
    assert noise["samples"] == pytest.approx(direct.samples, rel=1e-3)
