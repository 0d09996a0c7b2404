"""API against real databases (PostgreSQL and SQLite), in-process: subjects, trials, errors."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest

from tests.service.conftest import UPLOAD_LIMIT, problem_ok, ue_adl_files, ue_adl_subject

pytestmark = pytest.mark.service


@pytest.fixture(params=["postgresql", "sqlite"])
def client(request, make_client):
    url = request.getfixturevalue("pg_url" if request.param == "postgresql" else "sqlite_url")
    return make_client(url)


def test_subject_crud(client) -> None:
    body = {"name": "S-crud", "mass": 72.5, "height": 1.8, "upper_arm_length": 0.33}
    r = client.post("/subjects", json=body)
    assert r.status_code == 201
    subject = r.json()
    assert r.headers["location"] == f"/subjects/{subject['id']}"
    assert {k: subject[k] for k in body} == body
    assert subject["created_at"].endswith("Z")  # UTC on both databases

    got = client.get(f"/subjects/{subject['id']}").json()
    assert got == subject
    r = client.patch(f"/subjects/{subject['id']}", json={"mass": 80.0, "notes": "left-handed"})
    assert r.status_code == 200
    assert r.json()["mass"] == 80.0 and r.json()["height"] == 1.8
    listing = client.get("/subjects", params={"limit": 1000}).json()
    assert subject["id"] in [s["id"] for s in listing["items"]]
    assert listing["total"] >= 1

    assert client.delete(f"/subjects/{subject['id']}").status_code == 204
    problem_ok(client.get(f"/subjects/{subject['id']}"), 404)
    problem_ok(client.delete(f"/subjects/{subject['id']}"), 404)


@pytest.mark.parametrize(
    "body",
    [
        {"name": "x", "mass": 5, "height": 1.7},  # outside the library's 20-300 kg
        {"name": "x", "mass": 70, "height": 9},
        {"name": "", "mass": 70, "height": 1.7},
        {"name": "x", "mass": "heavy", "height": 1.7},
        {"mass": 70, "height": 1.7},
        {"name": "x", "mass": 70, "height": 1.7, "unknown": 1},
    ],
)
def test_subject_validation_is_problem_json(client, body) -> None:
    problem = problem_ok(client.post("/subjects", json=body), 422)
    assert problem["errors"] and problem["detail"]


def test_unknown_ids_and_routes(client) -> None:
    for path in ("/subjects/999999", "/trials/999999", "/jobs/999999", "/jobs/999999/result"):
        problem = problem_ok(client.get(path), 404)
        assert "999999" in problem["detail"]
    problem_ok(client.get("/no/such/route"), 404)
    problem_ok(client.get("/subjects/99999999999"), 422)  # beyond a 32-bit id: not a 500


def _upload(client, shared_data: Path, subject_id: int, condition: str = "FR", n: int = 1):
    files = ue_adl_files(shared_data, n=n)
    responses = []
    for path in files["trials"]:
        responses.append(
            client.post(
                "/trials",
                data={"subject_id": str(subject_id), "condition": condition},
                files={
                    "file": (path.name, path.read_bytes(), "text/csv"),
                    "static": (files["static"].name, files["static"].read_bytes(), "text/csv"),
                },
            )
        )
    return files, responses


def test_trial_upload_matches_the_library(client, shared_data: Path) -> None:
    from reachlab.analysis import load_trial
    from reachlab.arm import Subject

    subject = client.post("/subjects", json=ue_adl_subject(shared_data)).json()
    files, (r,) = _upload(client, shared_data, subject["id"])
    assert r.status_code == 201, r.text
    trial = r.json()
    path = files["trials"][0]
    original = path.read_bytes()
    assert trial["sha256"] == hashlib.sha256(original).hexdigest()
    assert trial["size"] == len(original) and trial["fmt"] == "vicon_csv"

    # Independent: the library run directly on the same files gives the same analysis.
    direct = load_trial(
        path,
        static=files["static"],
        subject=Subject.from_anthropometry(subject["mass"], subject["height"]),
    )
    assert trial["rate"] == direct.rate and trial["n_frames"] == direct.n_frames
    assert trial["features"]["md"] == pytest.approx(direct.features.md, rel=1e-9)
    assert trial["features"]["sipc"] == pytest.approx(direct.features.sipc, rel=1e-9)
    got = client.get(f"/trials/{trial['id']}").json()
    # The read sends the stored JSON text as it is: the same document the upload answered with.
    assert got == trial
    hand = np.asarray(got["analysis"]["trajectory"]["hand"])
    np.testing.assert_allclose(hand, direct.hand, rtol=1e-9, atol=1e-12)

    # The original comes back byte for byte, the static trial too.
    back = client.get(f"/trials/{trial['id']}/file")
    assert back.status_code == 200 and back.content == original
    static = client.get(f"/trials/{trial['id']}/file", params={"which": "static"})
    assert static.content == files["static"].read_bytes()

    assert client.delete(f"/trials/{trial['id']}").status_code == 204
    problem_ok(client.get(f"/trials/{trial['id']}"), 404)


def test_trial_list_pagination_and_filters(client, shared_data: Path) -> None:
    subject = client.post("/subjects", json=ue_adl_subject(shared_data)).json()
    _, responses = _upload(client, shared_data, subject["id"], condition="near", n=3)
    assert [r.status_code for r in responses] == [201, 201, 201]
    ids = [r.json()["id"] for r in responses]
    client.patch(f"/subjects/{subject['id']}", json={"notes": "three trials"})

    page = client.get("/trials", params={"subject_id": subject["id"], "limit": 2}).json()
    assert page["total"] == 3 and [t["id"] for t in page["items"]] == ids[:2]
    rest = client.get("/trials", params={"subject_id": subject["id"], "offset": 2}).json()
    assert [t["id"] for t in rest["items"]] == ids[2:]
    assert "analysis" not in page["items"][0]  # lists stay light
    none = client.get("/trials", params={"subject_id": subject["id"], "condition": "far"}).json()
    assert none["total"] == 0
    near = client.get("/trials", params={"subject_id": subject["id"], "condition": "near"}).json()
    assert near["total"] == 3

    # Deleting the subject deletes its trials.
    assert client.delete(f"/subjects/{subject['id']}").status_code == 204
    assert client.get("/trials", params={"subject_id": subject["id"]}).json()["total"] == 0
    problem_ok(client.get(f"/trials/{ids[0]}"), 404)


def test_upload_size_limit_while_streaming(client) -> None:
    subject = client.post("/subjects", json={"name": "big", "mass": 70, "height": 1.7}).json()
    before = client.get("/trials").json()["total"]
    big = b"0" * (UPLOAD_LIMIT + 1024)
    r = client.post(
        "/trials", data={"subject_id": str(subject["id"])}, files={"file": ("b.csv", big)}
    )
    problem_ok(r, 413)

    def chunks():  # no Content-Length: the limit is enforced on the streamed bytes
        boundary = b"--xyz\r\n"
        yield boundary + b'Content-Disposition: form-data; name="subject_id"\r\n\r\n1\r\n'
        yield boundary + b'Content-Disposition: form-data; name="file"; filename="b.csv"\r\n\r\n'
        for _ in range(UPLOAD_LIMIT // 65536 + 2):
            yield b"1" * 65536
        yield b"\r\n--xyz--\r\n"

    r = client.post(
        "/trials",
        content=chunks(),
        headers={"content-type": "multipart/form-data; boundary=xyz"},
    )
    problem_ok(r, 413)
    assert client.get("/trials").json()["total"] == before


def test_write_routes_need_the_token_when_set(make_client, pg_url) -> None:
    client = make_client(pg_url, api_token="s3cret")
    body = {"name": "tok", "mass": 70, "height": 1.7}
    problem = problem_ok(client.post("/subjects", json=body), 401)
    assert "Bearer" in problem["detail"]
    problem_ok(client.post("/subjects", json=body, headers={"Authorization": "Bearer nope"}), 401)
    ok = client.post("/subjects", json=body, headers={"Authorization": "Bearer s3cret"})
    assert ok.status_code == 201
    assert client.get(f"/subjects/{ok.json()['id']}").status_code == 200  # reads stay open
    problem_ok(client.delete(f"/subjects/{ok.json()['id']}"), 401)
    problem_ok(client.post("/jobs", json={"kind": "simulate"}), 401)


def test_job_validation(client) -> None:
    for body in (
        {"kind": "simulate", "params": {"models": ["nonsense"]}},
        {"kind": "simulate", "params": {"conditions": ["P9"]}},
        {"kind": "simulate", "params": {"target": "point"}},
        {"kind": "simulate", "params": {"nodes": 3}},
        {"kind": "dance"},
        {"kind": "ioc"},  # needs a subject with labelled trials
        {"kind": "simulate", "subject_id": 999999},
    ):
        problem_ok(client.post("/jobs", json=body), 422)
    assert client.get("/jobs", params={"status": "queued"}).status_code == 200
    problem_ok(client.get("/jobs", params={"status": "sleeping"}), 422)


def test_openapi_documents_problem_responses(client) -> None:
    schema = client.get("/openapi.json").json()
    op = schema["paths"]["/trials"]["post"]
    assert "application/problem+json" in op["responses"]["422"]["content"]
    assert "application/problem+json" in op["responses"]["413"]["content"]
    assert "Problem" in schema["components"]["schemas"]
