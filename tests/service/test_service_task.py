"""A trial carries its task (a bar, or point targets) and a job's target follows from it:
never a bar for trials recorded with point targets, a bar for trials that do not say only when
their measured end points show one, and a job says why it chose its target."""

from __future__ import annotations

import contextlib

import httpx
import pytest

from tests.service.conftest import problem_ok
from tests.tiny_subject import point_reaches, tiny_study

pytestmark = [pytest.mark.service]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> dict:
    return tiny_study(tmp_path_factory.mktemp("tiny-task"))


def _subject(
    client,
    tiny: dict,
    name: str,
    task: str | None,
    n: int = 2,
    files: list | None = None,
    height: float | None = None,
) -> tuple[int, list]:
    rec = tiny["record"]
    body = {"name": name, "mass": rec["mass"], "height": height or rec["height"]}
    sid = client.post("/subjects", json=body).json()["id"]
    ids = []
    for path, condition in (files or tiny["files"])[:n]:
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
        # not said, one condition (P1): its end point cannot show a bar, so point targets
        params = _job(client, unsaid).json()["params"]
        assert params["target"] == "point", params
        assert params["target_reason"].startswith(f"trials {unsaid_ids} do not say their task")
        assert "one condition (P1), and one end point cannot show a bar" in params["target_reason"]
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


def test_unsaid_trials_get_the_target_their_end_points_show(
    server, tiny, tmp_path, cancelled_after
) -> None:
    """Trials without a task: the bar when their conditions end at one forward distance (the
    model's bar, 0.85 L) and at different heights, else each condition's measured end point."""
    # P1 and P2 to targets 15 cm apart forward (and 35 cm in height): no bar
    reaches = point_reaches(tmp_path, tiny["record"], {"P1": (0.45, 0.25), "P2": (0.60, -0.10)})
    with server.client() as client:
        on_bar, on_bar_ids = _subject(client, tiny, "unsaid-bar", None, n=6)  # P1 x 3, P2 x 3
        off_bar, off_ids = _subject(client, tiny, "unsaid-points", None, n=4, files=reaches)
        # the tiny bar trials on a shorter subject: a bar, but not where its model's bar stands
        short, short_ids = _subject(client, tiny, "unsaid-short", None, n=6, height=1.5)

        def reason(sid: int, target: str, ids: list[int]) -> str:
            params = _job(client, sid).json()["params"]
            assert params["target"] == target, params
            said = f"trials [{ids[0]}-{ids[-1]}] do not say their task"
            assert params["target_reason"].startswith(said), params
            return params["target_reason"]

        why = reason(on_bar, "bar", on_bar_ids)
        assert "show the bar (the 2 conditions' mean end points lie 0.6" in why, why
        assert "at most 0.030 m on one bar" in why and "the model's bar at 0.85 L" in why
        assert _job(client, on_bar, kind="compare").json()["params"]["target"] == "bar"

        why = reason(off_bar, "point", off_ids)
        assert "lie 0.450–0.600 m forward (spread 0.150 m" in why, why
        assert "not one vertical bar" in why and "measured end point" in why

        why = reason(short, "point", short_ids)
        assert "the model's bar stands at 0.85 L = 0.561 m" in why, why

        # a study: the bar only when every subject's trials show it, each subject named
        params = _job(client, None, kind="study", subject_ids=[on_bar, off_bar]).json()["params"]
        assert params["target"] == "point", params
        assert f"subject {off_bar}: the 2 conditions'" in params["target_reason"]
        assert f"subject {on_bar}:" not in params["target_reason"]  # only those against a bar
        # a trial that says bar does not make the unsaid ones a bar they do not show
        said, said_ids = _subject(client, tiny, "said-bar", "bar", n=1)
        body = problem_ok(_job(client, None, kind="study", subject_ids=[said, off_bar]), 422)
        assert (
            f"trials {said_ids} say bar, but trials [{off_ids[0]}-{off_ids[-1]}]"
            in (body["detail"])
        )
        # what the user says still wins
        assert _job(client, off_bar, target="bar").json()["params"]["target_reason"] == "asked for"
