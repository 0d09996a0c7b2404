"""A trial carries its task (a bar, or point targets) and a job's target follows from it:
never a bar for trials recorded with point targets, and a job says why it chose its target."""

from __future__ import annotations

import contextlib

import httpx
import pytest

from tests.service.conftest import problem_ok
from tests.tiny_subject import tiny_study

pytestmark = [pytest.mark.service]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> dict:
    return tiny_study(tmp_path_factory.mktemp("tiny-task"))


def _subject(client, tiny: dict, name: str, task: str | None, n: int = 2) -> tuple[int, list]:
    rec = tiny["record"]
    sid = client.post(
        "/subjects", json={"name": name, "mass": rec["mass"], "height": rec["height"]}
    ).json()["id"]
    ids = []
    for path, condition in tiny["files"][:n]:
        data = {"subject_id": str(sid), "condition": condition, **({"task": task} if task else {})}
        r = client.post("/trials", data=data, files={"file": (path.name, path.read_bytes())})
        assert r.status_code == 201, r.text
        assert r.json()["task"] == task
        ids.append(r.json()["id"])
    return sid, ids


CREATED: list[int] = []


def _job(client, sid: int | None, kind: str = "ioc", **params):
    # small jobs (only their parameters are looked at), cancelled when the test ends
    fit = {"method": "fast", "nodes": 10, "max_evaluations": 2} if kind == "ioc" else {}
    small = {"models": ["hybrid"], "nodes": 10} if kind == "compare" else {}
    if kind == "study":
        small = {"models": ["hybrid"], "max_evaluations": 2}
    body = {"kind": kind, "params": {**fit, **small, **params}}
    if kind != "study":
        body["subject_id"] = sid
    r = client.post("/jobs", json=body)
    if r.status_code == 202:
        CREATED.append(r.json()["id"])
    return r


@pytest.fixture
def cancelled_after(server):
    yield
    with server.client() as client:
        for job_id in CREATED:
            # a cancel racing a worker's claim of the part can fail (a deadlock, a 500 on
            # main too): the job is small and runs to its end then
            with contextlib.suppress(httpx.HTTPError):
                client.delete(f"/jobs/{job_id}")
    CREATED.clear()


def test_the_target_follows_the_trials_task(server, tiny, cancelled_after) -> None:
    with server.client() as client:
        point, point_ids = _subject(client, tiny, "task-point", "point")
        bar, _ = _subject(client, tiny, "task-bar", "bar")
        unsaid, unsaid_ids = _subject(client, tiny, "task-unsaid", None)

        # point targets: the measured end points, said why
        params = _job(client, point).json()["params"]
        assert params["target"] == "point" and "point targets" in params["target_reason"]
        params = _job(client, point, kind="compare").json()["params"]
        assert params["target"] == "point"
        assert _job(client, bar).json()["params"]["target"] == "bar"
        # not said: the paper's bar, and the job says that the trials did not say
        params = _job(client, unsaid).json()["params"]
        assert params["target"] == "bar"
        assert f"trials {unsaid_ids} do not say their task" in params["target_reason"]
        # asked for: kept, unless it is a bar the subject never had
        assert _job(client, unsaid, target="point").json()["params"]["target_reason"] == "asked for"
        body = problem_ok(_job(client, point, target="bar"), 422)
        assert f"trials {point_ids} were recorded with point targets" in body["detail"]
        # a study over subjects of both tasks: one of them must be chosen
        body = problem_ok(_job(client, None, kind="study", subject_ids=[point, bar]), 422)
        assert "the trials mix tasks" in body["detail"]
        assert (
            _job(client, None, kind="study", subject_ids=[point]).json()["params"]["target"]
            == "point"
        )

        # a bar distance says bar; with point targets it is refused, before any reading
        path, _ = tiny["files"][0]
        r = client.post(
            "/trials",
            data={"subject_id": str(unsaid), "bar_distance": "0.5", "allow_duplicate": "true"},
            files={"file": (path.name, path.read_bytes())},
        )
        assert r.status_code == 201 and r.json()["task"] == "bar", r.text
        r = client.post(
            "/trials",
            data={"subject_id": str(point), "bar_distance": "0.5", "task": "point",
                  "allow_duplicate": "true"},
            files={"file": (path.name, path.read_bytes())},
        )  # fmt: skip
        assert "a trial of task 'point' has none" in problem_ok(r, 422)["detail"]
