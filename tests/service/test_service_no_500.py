"""Inputs that were 500s on PostgreSQL: each is a 4xx problem+json now, and nothing is written.

NUL characters (PostgreSQL's text types cannot hold U+0000) in a JSON body, a form field, a
multipart file name and a query parameter; NaN and Infinity (Python's JSON parser reads them,
the database's JSON refuses them); a marker map of thousands of nested brackets; 405 answers
whose ``Allow`` header named one route's method instead of the path's; a schema that allowed
the all-zero ``generating_mix`` the server refuses.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.service.conftest import db_rows, problem_ok

pytestmark = pytest.mark.service

VICON = "ue_adl/ADL001/ADL001FR1.csv"
STATIC = "ue_adl/ADL001/ADL001_static.csv"
SUBJECT = {"name": "nul", "mass": 70, "height": 1.7}


@pytest.fixture
def api(make_client, pg_url):
    client = make_client(pg_url)
    subject = client.post("/subjects", json=SUBJECT)
    assert subject.status_code == 201, subject.text
    return client, subject.json()["id"], pg_url


def _counts(url: str) -> tuple[int, int, int]:
    return db_rows(
        url,
        "SELECT (SELECT count(*) FROM subjects), (SELECT count(*) FROM trials),"
        " (SELECT count(*) FROM jobs)",
    )[0]


@pytest.mark.parametrize(
    "body",
    [
        {**SUBJECT, "name": "a\x00b"},
        {**SUBJECT, "notes": "before\x00after"},
    ],
    ids=["name", "notes"],
)
def test_nul_in_a_subject_is_a_422(api, body) -> None:
    client, subject_id, url = api
    before = _counts(url)
    field = "name" if "\x00" in body["name"] else "notes"
    problem = problem_ok(client.post("/subjects", json=body), 422)
    assert field in problem["detail"] and "NUL" in problem["detail"], problem
    problem = problem_ok(client.patch(f"/subjects/{subject_id}", json={field: body[field]}), 422)
    assert "NUL" in problem["detail"]
    assert _counts(url) == before
    assert client.get(f"/subjects/{subject_id}").json()[field] == SUBJECT.get(field)


def _multipart(fields: dict[str, str], files: dict[str, tuple[bytes, bytes]]) -> tuple[bytes, str]:
    """A multipart body written by hand: clients percent-encode a NUL in a file name, a hostile
    one need not."""
    boundary = b"nul-test-boundary"
    parts = [
        b'--%s\r\nContent-Disposition: form-data; name="%s"\r\n\r\n%s\r\n'
        % (boundary, k.encode(), v.encode())
        for k, v in fields.items()
    ]
    parts += [
        b'--%s\r\nContent-Disposition: form-data; name="%s"; filename="%s"\r\n'
        b"Content-Type: text/csv\r\n\r\n%s\r\n" % (boundary, k.encode(), name, content)
        for k, (name, content) in files.items()
    ]
    body = b"".join(parts) + b"--%s--\r\n" % boundary
    return body, f"multipart/form-data; boundary={boundary.decode()}"


def test_nul_in_form_fields_file_names_and_queries_is_a_422(api, shared_data: Path) -> None:
    client, subject_id, url = api
    content, static = (shared_data / VICON).read_bytes(), (shared_data / STATIC).read_bytes()
    before = _counts(url)

    def upload(name: bytes = b"reach.csv", static_name: bytes = b"static.csv", **data: str):
        body, kind = _multipart(
            {"subject_id": str(subject_id), **data},
            {"file": (name, content), "static": (static_name, static)},
        )
        return client.post("/trials", content=body, headers={"content-type": kind})

    assert "NUL" in problem_ok(upload(condition="P1\x00"), 422)["detail"]
    assert "NUL" in problem_ok(upload(name=b"reach\x00.csv"), 422)["detail"]
    assert "NUL" in problem_ok(upload(static_name=b"st\x00.csv"), 422)["detail"]
    problem = problem_ok(client.get("/trials", params={"condition": "\x00"}), 422)
    assert "condition" in problem["detail"]
    assert _counts(url) == before
    # the same upload without the NUL is a trial: the refusals were about the NUL
    assert upload(condition="P1").status_code == 201


def test_a_deeply_nested_marker_map_is_a_422(api, shared_data: Path) -> None:
    client, subject_id, url = api
    before = _counts(url)
    r = client.post(
        "/trials",
        data={"subject_id": str(subject_id), "marker_map": "[" * 4900 + "]" * 4900},
        files={"file": ("reach.csv", (shared_data / VICON).read_bytes(), "text/csv")},
    )
    assert "marker_map" in problem_ok(r, 422)["detail"]
    assert _counts(url) == before


@pytest.mark.parametrize("number", ["NaN", "Infinity", "-Infinity"])
def test_a_non_finite_end_point_is_a_422(api, number: str) -> None:
    client, _, url = api
    before = _counts(url)
    params = '{"target": "point", "end_point": [' + number + ", 0.3]}"
    body = '{"kind": "simulate", "params": ' + params + "}"
    r = client.post("/jobs", content=body, headers={"content-type": "application/json"})
    problem = problem_ok(r, 422)
    assert problem["errors"][0]["loc"] == ["body", "params", "end_point", 0], problem
    assert "finite" in problem["detail"]
    assert _counts(url) == before


@pytest.mark.parametrize(
    ("method", "path", "allow"),
    [
        ("OPTIONS", "/subjects", "GET, POST"),
        ("HEAD", "/subjects/{id}", "DELETE, GET, PATCH"),
        ("PUT", "/trials", "GET, POST"),
    ],
)
def test_405_names_every_method_of_the_path(api, method: str, path: str, allow: str) -> None:
    client, subject_id, _ = api
    r = client.request(method, path.format(id=subject_id))
    assert r.status_code == 405
    assert r.headers["allow"] == allow
    if method != "HEAD":
        problem_ok(r, 405)


def test_the_schema_refuses_the_all_zero_generating_mix_the_server_refuses(api) -> None:
    import jsonschema_rs

    client, _, _ = api
    mix = {"weights": {"angle_acceleration": 0.0, "torque_change": 0.0}}
    r = client.post("/subjects", json={**SUBJECT, "attributes": {"generating_mix": mix}})
    assert "at least one weight must be positive" in problem_ok(r, 422)["detail"]
    schema = client.get("/openapi.json").json()["components"]["schemas"]["SubjectCreate"]
    mix_schema = schema["properties"]["attributes"]["properties"]["generating_mix"]
    assert not jsonschema_rs.is_valid(mix_schema, mix)
    good = {"weights": {"angle_acceleration": 0.0, "torque_change": 1.0}}
    assert jsonschema_rs.is_valid(mix_schema, good)


def _raw_json(client, method: str, path: str, text: str):
    # JSON text as a client may send it: httpx would refuse to encode a lone surrogate itself
    return client.request(
        method, path, content=text.encode(), headers={"content-type": "application/json"}
    )


def test_a_lone_surrogate_in_any_text_field_is_a_422(api, shared_data: Path) -> None:
    """``"\\ud800"`` parses to a string no UTF-8 encoder takes: the driver's encode was a 500."""
    client, subject_id, url = api
    trial = client.post(
        "/trials",
        data={"subject_id": str(subject_id)},
        files={
            "file": ("reach.csv", (shared_data / VICON).read_bytes(), "text/csv"),
            "static": ("static.csv", (shared_data / STATIC).read_bytes(), "text/csv"),
        },
    )
    assert trial.status_code == 201, trial.text
    trial_id = trial.json()["id"]
    before = _counts(url)
    lone = "\\ud800"  # as escaped in the JSON text
    notes = f'{{"name": "s", "mass": 70, "height": 1.7, "notes": "a{lone}"}}'
    attempts = [  # (method, path, JSON text, the field the problem names)
        ("POST", "/subjects", notes, "notes"),
        ("POST", "/subjects", f'{{"name": "s{lone}", "mass": 70, "height": 1.7}}', "name"),
        ("PATCH", f"/subjects/{subject_id}", f'{{"name": "{lone}b"}}', "name"),
        ("PATCH", f"/subjects/{subject_id}", '{"notes": "\\udfff"}', "notes"),
        ("PATCH", f"/subjects/{subject_id}", f'{{"attributes": {{"g": "{lone}"}}}}', "attributes"),
        ("PATCH", f"/trials/{trial_id}", f'{{"condition": "P{lone}"}}', "condition"),
    ]
    for method, path, text, field in attempts:
        problem = problem_ok(_raw_json(client, method, path, text), 422)
        # pydantic refuses some itself ("unable to parse raw data as a unicode string")
        assert field in problem["detail"], (method, path, problem)
        assert "surrogate" in problem["detail"] or "unicode" in problem["detail"], problem
    assert _counts(url) == before
    assert client.get(f"/subjects/{subject_id}").json()["name"] == SUBJECT["name"]
    assert client.get(f"/trials/{trial_id}").json()["condition"] is None
    # an escaped pair is one astral character, and stored as such
    r = _raw_json(client, "PATCH", f"/subjects/{subject_id}", '{"notes": "ok \\ud83d\\ude00"}')
    assert r.status_code == 200 and r.json()["notes"] == "ok \U0001f600", r.text
    r = _raw_json(client, "PATCH", f"/trials/{trial_id}", '{"condition": "P \\ud83d\\ude00"}')
    assert r.status_code == 200 and r.json()["condition"] == "P \U0001f600", r.text
