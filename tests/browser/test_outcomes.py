"""The dashboard shows each trial's start-posture group before a job is launched, and warns on a
job whose science did not converge (real service, headless chromium)."""

from __future__ import annotations

import pytest

from reachlab.synth import write_study
from tests.processes import wait_for

pytestmark = [pytest.mark.browser, pytest.mark.service, pytest.mark.slow]


def goto(pg, hash_: str) -> None:
    pg.goto(f"/{hash_}")
    pg.wait_for_function("h => document.getElementById('main').dataset.rendered === h", arg=hash_)


def test_posture_groups_and_a_not_converged_job_on_the_page(page, service, tmp_path):
    pg, console = page
    pg.set_default_timeout(90_000)  # the machine running the tests may be heavily loaded
    api = service.client()
    manifest = write_study(tmp_path, n_subjects=1, trials=1, postures=("P1", "P4"), seed=6)
    record = manifest["subjects"][0]
    subject = api.post(
        "/subjects", json={"name": "grouped", "mass": record["mass"], "height": record["height"]}
    ).json()
    ids = {}
    for t in manifest["trials"]:  # no condition label
        r = api.post(
            "/trials",
            data={"subject_id": subject["id"]},
            files={"file": (t["file"], (tmp_path / t["file"]).read_bytes())},
        )
        assert r.status_code == 201, r.text
        ids[r.json()["id"]] = t["condition"]

    # the trials table: each row's condition is its posture group, marked as such
    goto(pg, f"#/trials?subject_id={subject['id']}")
    for trial_id, posture in ids.items():
        row = pg.locator(f"table.data tr:has(a[href='#/trials/{trial_id}'])")
        assert row.locator(".posture-group").inner_text() == f"{posture} (posture)"
    # the launch form lists them with their group
    goto(pg, "#/jobs?launch=ioc")
    pg.select_option("#ioc-subject", str(subject["id"]))
    pg.wait_for_selector("#form-ioc [data-param=trial_ids] label")
    picker = pg.inner_text("#form-ioc [data-param=trial_ids]")
    assert all(f"#{i} {p} (start-posture group)" in picker for i, p in ids.items()), picker

    # an IOC stopped at its evaluation cap: succeeded, but warned on as not converged
    params = {"method": "bilevel", "costs": ["hand_jerk", "angle_acceleration"],
              "max_evaluations": 4, "nodes": 10}  # fmt: skip
    job = api.post(
        "/jobs", json={"kind": "ioc", "subject_id": subject["id"], "params": params}
    ).json()
    done = wait_for(
        lambda: (
            (j := api.get(f"/jobs/{job['id']}").json())["status"] not in ("queued", "running") and j
        ),
        300,
        "the IOC job",
        every=1,
    )
    assert done["status"] == "succeeded" and done["outcome"] == "not_converged", done
    goto(pg, "#/jobs?kind=ioc")  # (the launch form above left the address at #/jobs)
    row = pg.locator(f"#jobs-table tr:has(a[href='#/jobs/{job['id']}'])").first
    row.locator(".badge.o-not-converged").wait_for()
    goto(pg, f"#/jobs/{job['id']}")
    pg.wait_for_selector("#job-result[data-ready='1']", timeout=60_000)
    # said once, by the job's status and its notice (the IOC view does not repeat it)
    assert "evaluation cap" in pg.inner_text("#job-outcome")
    assert "Not an optimum" in pg.inner_text("#job-outcome")
    assert pg.locator("#ioc-not-converged").count() == 0
    conditions = pg.inner_text("#ioc-condition-trials")
    assert all(f"{p}: #{i}" in conditions for i, p in ids.items()), conditions
    assert console.unexpected() == [], console.errors
