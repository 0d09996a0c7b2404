"""How sure are we, as a service: an ioc job's bootstrap resamples fan out as job parts (batch
lane), the assessment aggregates them into the CLI's JSON keys with the library's numbers for the
same seed, a cancel keeps the finished parts and is never a success, bad values are a 422.

A tiny synthetic subject (two postures x three trials, two searched costs, 10 nodes)."""

from __future__ import annotations

import pytest

from tests.service.conftest import db_rows, poll_job, problem_ok, wait_for
from tests.tiny_subject import tiny_study, upload_tiny

pytestmark = [pytest.mark.service, pytest.mark.slow]

NODES = 10
FIT = {"method": "fast", "costs": ["angle_acceleration", "energy"], "nodes": NODES}


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> dict:
    return tiny_study(tmp_path_factory.mktemp("tiny-study"))


def _library_bootstrap(tiny: dict, fit_payload: dict, b: int, seed: int) -> dict:
    """The same bootstrap through the library alone: the files read as the CLI reads them, the
    fit the service stored."""
    from reachlab.analysis import load_trial
    from reachlab.arm import Subject
    from reachlab.ioc import conditions_from_trials
    from reachlab.ioc.result import IocResult
    from reachlab.ioc.uncertainty.assess import after_bootstrap
    from reachlab.ioc.uncertainty.bootstrap import bootstrap

    rec = tiny["record"]
    subject = Subject.from_anthropometry(rec["mass"], rec["height"])
    trials = [
        load_trial(p.read_bytes(), filename=p.name, subject=subject) for p, _ in tiny["files"]
    ]
    conds = conditions_from_trials(trials, [c for _, c in tiny["files"]])
    fit = IocResult.from_dict(fit_payload)
    # what the CLI reports: the resamples, then the reported intervals
    resampled = bootstrap(subject, conds, fit, b, seed=seed, nodes=NODES)
    return after_bootstrap(subject, conds, fit, resampled, nodes=NODES)["uncertainty"]


def _flat(tree: dict, prefix: str = "") -> dict[str, float]:
    out: dict[str, float] = {}
    for k, v in tree.items():
        out.update(_flat(v, f"{prefix}{k}.") if isinstance(v, dict) else {prefix + k: v})
    return out


def test_bootstrap_fans_out_and_equals_the_library(server, running_worker, pg_url, tiny) -> None:
    with server.client() as client:
        subject_id = upload_tiny(client, tiny)
        # (the profile and the cross-validation are the library's, tested there, and drawn by the
        # browser test: left out here for time)
        params = {**FIT, "bootstrap": 4, "seed": 3}
        job = client.post("/jobs", json={"kind": "ioc", "subject_id": subject_id,
                                         "params": params}).json()  # fmt: skip
        assert job["parts_total"] == 1 + 4 + 1  # the fit, the resamples, the assessment
        done = poll_job(client, job["id"], timeout=180)
        assert done["status"] == "succeeded", done
        result = client.get(f"/jobs/{job['id']}/result").json()
    assert result["complete"]
    items = {i["part"]: i["payload"] for i in result["items"]}
    assert sorted(items) == sorted(
        ["ioc", "ioc/assessment"] + [f"ioc/bootstrap/{k}" for k in range(4)]
    )
    # each resample is its own part, stored on its own, in the batch lane's order of work
    assert {items[f"ioc/bootstrap/{k}"]["index"] for k in range(4)} == {0, 1, 2, 3}
    # the job's result: the fit with the CLI's keys
    out = items["ioc/assessment"]
    assert out["weights"] == items["ioc"]["weights"]
    assert "uncertainty" in out and "identifiability" not in out and "cross_validation" not in out
    unc = out["uncertainty"]
    assert unc["status"] == "complete" and unc["used"] == 4 and unc["seed"] == 3
    reference = _library_bootstrap(tiny, items["ioc"], 4, 3)
    for key in ("contributions", "weights", "by_condition", "phi"):
        assert _flat(unc[key]) == pytest.approx(_flat(reference[key]), rel=1e-9), key
    assert unc["phi_floor"] == pytest.approx(reference["phi_floor"], rel=1e-9)
    energy = unc["contributions"]["energy"]
    assert energy["low"] < energy["high"]  # the resamples differ: an interval, not a point
    workers = db_rows(pg_url, "SELECT count(*) FROM job_parts WHERE job_id = :j AND worker IS NOT "
                      "NULL AND status = 'done'", j=job["id"])  # fmt: skip
    assert workers[0][0] == 6


def test_the_bias_check_fans_out_and_equals_the_library(
    server, running_worker, pg_url, tiny
) -> None:
    from reachlab.analysis import load_trial
    from reachlab.arm import Subject
    from reachlab.ioc import conditions_from_trials
    from reachlab.ioc.result import IocResult
    from reachlab.ioc.uncertainty.bias import bias_check, corrected_intervals

    with server.client() as client:
        subject_id = upload_tiny(client, tiny)
        params = {**FIT, "bootstrap": 2, "bias": 2, "seed": 5}
        job = client.post("/jobs", json={"kind": "ioc", "subject_id": subject_id,
                                         "params": params}).json()  # fmt: skip
        assert job["parts_total"] == 1 + 2 + 2 + 1
        done = poll_job(client, job["id"], timeout=300)
        assert done["status"] == "succeeded", done
        result = client.get(f"/jobs/{job['id']}/result").json()
    items = {i["part"]: i["payload"] for i in result["items"]}
    assert {"ioc/bias/0", "ioc/bias/1"} <= set(items)
    bias = items["ioc/assessment"]["bias"]
    assert bias["status"] == "complete" and bias["used"] == 2, (bias["notes"], items["ioc/bias/0"])
    # the same simulations and fits through the library alone, from the fit the service stored
    rec = tiny["record"]
    subject = Subject.from_anthropometry(rec["mass"], rec["height"])
    trials = [
        load_trial(p.read_bytes(), filename=p.name, subject=subject) for p, _ in tiny["files"]
    ]
    conds = conditions_from_trials(trials, [c for _, c in tiny["files"]])
    fit = IocResult.from_dict(items["ioc"])
    reference = bias_check(subject, conds, fit, 2, seed=5, ioc_options={"nodes": NODES})
    for key in ("estimate", "corrected", "sd"):
        assert _flat(bias[key]) == pytest.approx(_flat(reference[key]), rel=1e-6, abs=1e-9), key
    ref_iv = corrected_intervals(items["ioc/assessment"]["uncertainty"], reference)
    assert _flat(bias["intervals"]) == pytest.approx(_flat(ref_iv), rel=1e-6, abs=1e-9)


def test_cancel_keeps_the_finished_resamples(server, running_worker, pg_url, tiny) -> None:
    with server.client() as client:
        subject_id = upload_tiny(client, tiny)
        params = {**FIT, "bootstrap": 40}
        job = client.post("/jobs", json={"kind": "ioc", "subject_id": subject_id,
                                         "params": params}).json()  # fmt: skip

        def resampled() -> bool:
            rows = db_rows(pg_url, "SELECT count(*) FROM results WHERE job_id = :j AND part "
                           "LIKE 'ioc/bootstrap/%'", j=job["id"])  # fmt: skip
            return rows[0][0] >= 1

        wait_for(resampled, 120, "a first resample")
        assert client.delete(f"/jobs/{job['id']}").json()["status"] == "cancelled"

        def settled() -> bool:
            rows = db_rows(pg_url, "SELECT status FROM job_parts WHERE job_id = :j", j=job["id"])
            return all(s in ("done", "cancelled") for (s,) in rows)

        wait_for(settled, 60, "the cancelled job's parts to stop")
        final = client.get(f"/jobs/{job['id']}").json()
        result = client.get(f"/jobs/{job['id']}/result").json()
    assert final["status"] == "cancelled" and not result["complete"]
    parts = {i["part"] for i in result["items"]}
    kept = [p for p in parts if p.startswith("ioc/bootstrap/")]
    assert "ioc" in parts and 1 <= len(kept) < 40 and "ioc/assessment" not in parts
    assert final["parts_done"] == len(parts) < final["parts_total"]


@pytest.mark.parametrize(
    ("params", "field"),
    [
        ({"bootstrap": 1}, "params"),
        ({"bootstrap": 201}, "bootstrap"),
        ({"bootstrap": "4"}, "bootstrap"),
        ({"level": 1.0}, "level"),
        ({"profile": "yes"}, "profile"),
        ({"profile": True, "metric": "phi2"}, "params"),
        ({"cross_validate": 1}, "cross_validate"),
        ({"bias": 1}, "params"),
        ({"bias": 21}, "bias"),
    ],
)
def test_bad_assessment_values_are_a_422(server, params: dict, field: str) -> None:
    with server.client() as client:
        for kind in ("ioc", "study"):
            r = client.post("/jobs", json={"kind": kind, "subject_id": 1, "params": params})
            body = problem_ok(r, 422)
            assert any(field in map(str, e["loc"]) for e in body["errors"]), body


def test_the_schema_states_the_cap(server) -> None:
    with server.client() as client:
        schemas = client.get("/openapi.json").json()["components"]["schemas"]
    for name in ("IocParams", "StudyParams"):
        boot = schemas[name]["properties"]["bootstrap"]
        assert boot["maximum"] == 200 and boot["minimum"] == 0
        assert set(schemas[name]["properties"]) >= {"level", "profile", "cross_validate", "seed"}
    from backend.schemas import IocParams

    # a profile alone runs (and stores) the resamples its Φ floor needs, as the CLI does
    assert IocParams(profile=True).bootstrap == 20


def _study(server, tiny: dict, name: str, **params) -> tuple[dict, str, dict]:
    """A study of the tiny subject (its generating mix known) with two resamples, run to its
    end: (the job as created, the subject's part key, the result's payloads by part)."""
    with server.client() as client:
        subject_id = upload_tiny(client, tiny, name, generating=True)
        params = {"subject_ids": [subject_id], "models": ["hybrid"], "max_evaluations": 2,
                  "bootstrap": 2, **params}  # fmt: skip
        job = client.post("/jobs", json={"kind": "study", "params": params}).json()
        done = poll_job(client, job["id"], timeout=300)
        assert done["status"] == "succeeded", done
        result = client.get(f"/jobs/{job['id']}/result").json()
    return job, f"subject/{subject_id}", {i["part"]: i["payload"] for i in result["items"]}


def test_a_study_subject_fans_out_and_its_assessment_reaches_the_aggregate(
    server, running_worker, tiny
) -> None:
    job, s, items = _study(server, tiny, "tiny-study", seed=1)
    assert job["parts_total"] == 1 + 2 + 1 + 1  # subject, resamples, assessment, aggregate
    assert set(items) == {s, f"{s}/bootstrap/0", f"{s}/bootstrap/1", f"{s}/assessment", "aggregate"}
    unc = items[f"{s}/assessment"]["uncertainty"]
    assert unc["bootstrap"] == 2 and unc["completed"] == 2
    agg = items["aggregate"]
    (name,) = agg["subjects"]
    assert agg["contribution_intervals"][name] == unc["contributions"]
    # the recovery check saw the intervals: coverage per cost against the generating mix
    assert "interval_covers" in agg["recovery"]["per_subject"][name]
    # the tidy table holds the subject's fit, once: the resamples and the assessment add no rows
    with server.client() as client:
        tidy = client.get(f"/jobs/{job['id']}/tidy/contributions.csv")
    assert tidy.status_code == 200, tidy.text
    parts = {line.split(",")[2] for line in tidy.text.splitlines()[1:]}
    assert parts == {s}


def test_a_study_profile_judges_the_generating_mix_by_its_own_threshold(
    server, running_worker, tiny
) -> None:
    # two searched costs (the study's ``costs``) keep the profile small; the assessment part
    # then finds the fit's generating mix in the subject's payload and gives it its threshold
    _, s, items = _study(server, tiny, "tiny-study-profile", seed=4, profile=True,
                         costs=["angle_acceleration", "energy"])  # fmt: skip
    assert items[s]["ioc"]["searched"] == ["angle_acceleration", "energy"]
    ident = items[f"{s}/assessment"]["identifiability"]
    assert ident["noise_per_mix"] and ident["status"] == "complete"
    # the library's rule on the stored payloads, the trials read as the CLI reads them
    from reachlab.analysis import load_trial
    from reachlab.arm import Subject
    from reachlab.ioc import conditions_from_trials
    from reachlab.study import generating_threshold

    rec = tiny["record"]
    body = Subject.from_anthropometry(rec["mass"], rec["height"])
    trials = [load_trial(p.read_bytes(), filename=p.name, subject=body) for p, _ in tiny["files"]]
    conds = conditions_from_trials(trials, [c for _, c in tiny["files"]])
    judged = {**items[s]["ioc"], **items[f"{s}/assessment"]}
    own = ident["generating_phi_threshold"]
    assert own == pytest.approx(
        generating_threshold(judged, conds, items[s]["generating"]), rel=1e-6
    )
    assert own >= items[s]["ioc"]["phi"]  # Φ* + a noise term that is never negative
    (name,) = items["aggregate"]["subjects"]
    per = items["aggregate"]["recovery"]["per_subject"][name]
    assert per["true_within_phi_floor"] is (items[s]["generating"]["phi"] <= own)
