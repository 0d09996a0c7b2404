"""API against real databases (PostgreSQL and SQLite), in-process: subjects, trials, errors."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from tests.service.conftest import (
    UPLOAD_LIMIT,
    db_rows,
    problem_ok,
    ue_adl_files,
    ue_adl_subject,
)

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
        {"name": "x", "mass": "70", "height": 1.7},  # a number in the schema, not a string
        {"name": "x", "mass": 70, "height": 1.7, "upper_arm_length": True},  # nor 1.0
        {"mass": 70, "height": 1.7},
        {"name": "x", "mass": 70, "height": 1.7, "unknown": 1},
    ],
)
def test_subject_validation_is_problem_json(client, body) -> None:
    problem = problem_ok(client.post("/subjects", json=body), 422)
    assert problem["errors"] and problem["detail"]


def test_subject_attributes_crud(client) -> None:
    attributes = {
        "age_years": 24,
        "sex": "F",
        "handedness": "right",
        "group": "control",
        "visits": [1, 2.5, None, {"site": "SFSU"}],
    }
    body = {"name": "S-attributes", "mass": 70.0, "height": 1.7, "attributes": attributes}
    r = client.post("/subjects", json=body)
    assert r.status_code == 201, r.text
    subject = r.json()
    assert subject["attributes"] == attributes
    assert client.get(f"/subjects/{subject['id']}").json()["attributes"] == attributes

    # PATCH replaces the whole object (no merge); other fields and null leave it as it is.
    r = client.patch(f"/subjects/{subject['id']}", json={"attributes": {"group": "patient"}})
    assert r.status_code == 200 and r.json()["attributes"] == {"group": "patient"}
    r = client.patch(f"/subjects/{subject['id']}", json={"mass": 71.0, "attributes": None})
    assert r.json()["attributes"] == {"group": "patient"} and r.json()["mass"] == 71.0
    listing = client.get("/subjects", params={"limit": 1000}).json()["items"]
    assert [s["attributes"] for s in listing if s["id"] == subject["id"]] == [{"group": "patient"}]

    # A generating mix is stored in the form reachlab.study.run_subject takes it.
    mix = {"weights": {"energy": 1, "angle_acceleration": 0.1}}
    r = client.patch(f"/subjects/{subject['id']}", json={"attributes": {"generating_mix": mix}})
    assert r.status_code == 200, r.text
    stored = r.json()["attributes"]["generating_mix"]
    assert stored == {"weights": {"energy": 1.0, "angle_acceleration": 0.1}, "atypical": False}
    assert (
        client.patch(f"/subjects/{subject['id']}", json={"attributes": {}}).json()["attributes"]
        == {}
    )

    plain = client.post("/subjects", json={"name": "S-plain", "mass": 70.0, "height": 1.7}).json()
    assert plain["attributes"] == {}
    for s in (subject, plain):
        assert client.delete(f"/subjects/{s['id']}").status_code == 204


def _mix(**weights: object) -> dict:
    return {"generating_mix": {"weights": weights}}


@pytest.mark.parametrize(
    ("attributes", "named"),
    [
        ({f"k{i}": i for i in range(51)}, "at most 50 items"),
        ({"x" * 65: 1}, "at most 64 characters"),
        ({"": 1}, "at least 1 character"),
        ({"scan": "x" * 17_000}, "at most 16384"),
        ({"score": float("nan")}, "NaN or Infinity"),
        ([1, 2], "valid dictionary"),
        ("age 24", "valid dictionary"),
        (_mix(energy=1, speed=2), "unknown cost(s) ['speed']"),
        (_mix(energy=-1), "generating_mix.weights.energy: Input should be greater than"),
        (_mix(energy=True), "generating_mix.weights.energy: Input should be a number"),
        (_mix(energy="1"), "generating_mix.weights.energy: Input should be a number"),
        (_mix(energy=float("inf")), "generating_mix.weights.energy: Input should be a finite"),
        (_mix(energy=0, torque=0), "at least one weight must be positive"),
        (_mix(), "generating_mix.weights: Dictionary should have at least 1 item"),
        ({"generating_mix": {"atypical": False}}, "generating_mix.weights: Field required"),
        ({"generating_mix": [1]}, "generating_mix: Input should be a valid dictionary"),
        (
            {"generating_mix": {"weights": {"energy": 1}, "atypical": "yes"}},
            "generating_mix.atypical: Input should be a valid boolean",
        ),
        (
            {"generating_mix": {"weights": {"energy": 1}, "source": "x"}},
            "generating_mix.source: Extra inputs are not permitted",
        ),
    ],
)
def test_bad_attributes_are_problem_json_and_write_nothing(client, attributes, named) -> None:
    subject = client.post(
        "/subjects", json={"name": "S-bad-attributes", "mass": 70.0, "height": 1.7}
    ).json()
    total = client.get("/subjects").json()["total"]
    headers = {"content-type": "application/json"}  # as text: NaN and Infinity literals too
    body = {"name": "S-never", "mass": 70.0, "height": 1.7, "attributes": attributes}
    created = client.post("/subjects", content=json.dumps(body), headers=headers)
    problem = problem_ok(created, 422)
    assert problem["errors"][0]["loc"][:2] == ["body", "attributes"], problem
    assert named in problem["detail"], problem["detail"]
    assert client.get("/subjects").json()["total"] == total
    patched = client.patch(
        f"/subjects/{subject['id']}",
        content=json.dumps({"attributes": attributes, "notes": "changed"}),
        headers=headers,
    )
    assert named in problem_ok(patched, 422)["detail"]
    unchanged = client.get(f"/subjects/{subject['id']}").json()
    assert unchanged["attributes"] == {} and unchanged["notes"] is None
    client.delete(f"/subjects/{subject['id']}")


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
    token = "s3cret-of-at-least-32-characters"
    client = make_client(pg_url, api_token=token)
    body = {"name": "tok", "mass": 70, "height": 1.7}
    problem = problem_ok(client.post("/subjects", json=body), 401)
    assert "Bearer" in problem["detail"]
    problem_ok(client.post("/subjects", json=body, headers={"Authorization": "Bearer nope"}), 401)
    ok = client.post("/subjects", json=body, headers={"Authorization": f"Bearer {token}"})
    assert ok.status_code == 201
    # Reads too: the token is a bootstrap admin key (backend/auth.py).
    problem_ok(client.get(f"/subjects/{ok.json()['id']}"), 401)
    read = client.get(f"/subjects/{ok.json()['id']}", headers={"Authorization": f"Bearer {token}"})
    assert read.status_code == 200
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


def test_openapi_documents_subject_attributes(client) -> None:
    from reachlab.costs import COST_NAMES

    schemas = client.get("/openapi.json").json()["components"]["schemas"]
    for model in ("SubjectCreate", "SubjectOut"):
        attributes = schemas[model]["properties"]["attributes"]
        for words in ("age", "sex", "handedness", "group", "generating_mix"):
            assert words in attributes["description"], (model, words)
        mix = attributes["properties"]["generating_mix"]
        assert mix["required"] == ["weights"] and mix["additionalProperties"] is False
        assert mix["properties"]["weights"]["propertyNames"]["enum"] == list(COST_NAMES)
    create = schemas["SubjectCreate"]["properties"]["attributes"]
    assert create["maxProperties"] == 50
    assert create["propertyNames"] == {"minLength": 1, "maxLength": 64}
    any_of = schemas["SubjectUpdate"]["properties"]["attributes"]["anyOf"]
    (update,) = [s for s in any_of if s.get("type") == "object"]  # or null: unchanged
    assert update["maxProperties"] == 50


PARAMS = {
    "simulate": "SimulateParams",
    "ioc": "IocParams",
    "compare": "CompareParams",
    "study": "StudyParams",
    "design": "DesignParams",
}
# how sure are we (reachlab.ioc.uncertainty): after each fit's own parameters
ASSESSMENT = ["bootstrap", "level", "profile", "cross_validate", "bias", "seed"]
NO_ASSESSMENT = {
    "bootstrap": 0, "level": 0.9, "profile": False, "cross_validate": False, "bias": 0, "seed": 0
}  # fmt: skip


def test_openapi_documents_every_job_kind(client) -> None:
    schema = client.get("/openapi.json").json()
    components = schema["components"]["schemas"]
    body = schema["paths"]["/jobs"]["post"]["requestBody"]["content"]["application/json"]
    union = body["schema"]
    assert union["discriminator"]["propertyName"] == "kind"
    mapping = union["discriminator"]["mapping"]
    assert sorted(mapping) == sorted(PARAMS)
    assert sorted(r["$ref"] for r in union["oneOf"]) == sorted(mapping.values())
    for kind, ref in mapping.items():
        job = components[ref.rsplit("/", 1)[-1]]
        assert job["properties"]["kind"]["const"] == kind
        assert job["required"] == ["kind"]  # params (and subject_id) may be left out
        assert job["properties"]["params"]["$ref"] == f"#/components/schemas/{PARAMS[kind]}"
        assert job["additionalProperties"] is False

    fields = {
        "SimulateParams": [
            "models", "conditions", "target", "end_point", "nodes", "energy", "duration",
        ],
        "IocParams": [
            "trial_ids", "metric", "method", "costs", "fixed", "starts", "target",
            "max_evaluations", "nodes", *ASSESSMENT,
        ],
        "CompareParams": ["models", "trial_ids", "target", "nodes", "bar_cost_models", "bar_step"],
        "StudyParams": [
            "subject_ids", "ioc_method", "metric", "target", "models", "max_evaluations",
            "costs", *ASSESSMENT,
        ],
        "DesignParams": [
            "rivals", "costs", "shoulder_deg", "elbow_deg", "durations", "budget", "conditions",
            "min_trials", "level", "noise_mm", "floor_mm", "nodes",
        ],
    }  # fmt: skip
    for name, names in fields.items():
        params = components[name]
        assert list(params["properties"]) == names, name
        assert params["additionalProperties"] is False and "required" not in params
        for field, prop in params["properties"].items():
            assert prop.get("description"), f"{name}.{field} has no description"

    sim = components["SimulateParams"]["properties"]
    assert sim["models"]["default"] == ["hybrid"] and sim["conditions"]["default"] == ["P1"]
    # the library's names are the enums, in the paper's order (C1..C8, then the hybrid)
    models = sim["models"]["items"]["enum"]
    assert models[-1] == "hybrid" and models[:3] == [
        "hand_jerk",
        "angle_jerk",
        "angle_acceleration",
    ]
    assert sim["conditions"]["items"]["enum"] == ["P1", "P2", "P3", "P4", "P5"]
    assert sim["target"] == {**sim["target"], "enum": ["bar", "point"], "default": "bar"}
    assert sim["energy"]["enum"] == ["smooth", "exact"] and sim["energy"]["default"] == "smooth"
    nodes = next(s for s in sim["nodes"]["anyOf"] if s["type"] == "integer")
    assert (nodes["minimum"], nodes["maximum"]) == (10, 400)
    duration = next(s for s in sim["duration"]["anyOf"] if s["type"] == "number")
    assert (duration["minimum"], duration["maximum"]) == (0.1, 5.0)  # the solver's range
    ioc = components["IocParams"]["properties"]
    assert ioc["method"]["default"] == "fast" and ioc["starts"]["default"] == 1
    assert (ioc["starts"]["minimum"], ioc["starts"]["maximum"]) == (1, 20)
    costs = next(s for s in ioc["costs"]["anyOf"] if s["type"] == "array")
    assert costs["items"]["enum"] == models[:-1] and costs["minItems"] == 2
    compare = components["CompareParams"]["properties"]
    assert compare["bar_step"]["default"] == 0.03
    assert (compare["bar_step"]["minimum"], compare["bar_step"]["maximum"]) == (0.01, 0.2)
    bar_models = next(s for s in compare["bar_cost_models"]["anyOf"] if s["type"] == "array")
    assert bar_models["items"]["enum"] == models
    study = components["StudyParams"]["properties"]
    assert study["ioc_method"]["default"] == "fast"
    assert study["metric"]["enum"] == ["phi1", "phi2"]


@pytest.mark.parametrize(
    ("kind", "params", "field", "named"),
    [
        ("simulate", {"models": ["hybrid", "nonsense"]}, "models", "nonsense"),
        ("simulate", {"nodes": 3}, "nodes", "10"),
        ("ioc", {"costs": ["torque", "bogus_cost"]}, "costs", "bogus_cost"),
        ("ioc", {"starts": 0}, "starts", "1"),
        ("ioc", {"starts": True}, "starts", "a number"),  # not read as 1
        ("compare", {"bar_step": 5}, "bar_step", "0.2"),
        ("compare", {"bar_cost_models": ["C9"]}, "bar_cost_models", "C9"),
        ("study", {"ioc_method": "slow"}, "ioc_method", "'fast'"),
        ("study", {"colour": "red"}, "colour", "Extra inputs"),
    ],
)
def test_bad_job_params_name_the_field(client, kind, params, field, named) -> None:
    r = client.post("/jobs", json={"kind": kind, "subject_id": 1, "params": params})
    problem = problem_ok(r, 422)
    assert problem["type"] == "urn:reachlab:problem:validation"
    # the location is the field in the request body (not pydantic's tagged-union path)
    (error,) = problem["errors"]
    assert error["loc"] == ["body", "params", field], error
    assert named in error["msg"], error
    assert problem["detail"].startswith(f"params.{field}: ") and named in problem["detail"]


def test_bad_job_kind_names_kind(client) -> None:
    for body, msg in (
        ({"kind": "dance"}, "'dance'"),
        ({"params": {}}, "Field required"),
        ({"kind": None}, "kind"),
    ):
        problem = problem_ok(client.post("/jobs", json=body), 422)
        assert [e["loc"] for e in problem["errors"]] == [["body", "kind"]], problem
        assert problem["detail"].startswith("kind: ") and msg in problem["detail"], problem
    problem = problem_ok(client.post("/jobs", json={"kind": "simulate", "params": None}), 422)
    assert [e["loc"] for e in problem["errors"]] == [["body", "params"]], problem


def test_omitted_params_store_the_defaults(client, request, shared_data: Path) -> None:
    database = request.node.callspec.params["client"]
    url = request.getfixturevalue("pg_url" if database == "postgresql" else "sqlite_url")
    subject = client.post("/subjects", json=ue_adl_subject(shared_data)).json()
    _, (r,) = _upload(client, shared_data, subject["id"])
    assert r.status_code == 201, r.text
    expected = {
        "simulate": {
            "models": ["hybrid"], "conditions": ["P1"], "target": "bar", "end_point": None,
            "nodes": None, "energy": "smooth", "duration": None,
        },
        "ioc": {
            "trial_ids": None, "metric": "phi1", "method": "fast", "costs": None,
            "fixed": "auto", "starts": 1, "target": "point", "max_evaluations": None,
            "nodes": None, **NO_ASSESSMENT,
        },
        "compare": {
            "models": None, "trial_ids": None, "target": "point", "nodes": None,
            "bar_cost_models": None, "bar_step": 0.03,
        },
        "study": {
            "ioc_method": "fast", "metric": "phi1", "target": "point", "models": None,
            "max_evaluations": None, "costs": None, **NO_ASSESSMENT,
        },
    }  # fmt: skip
    jobs = []
    try:
        for kind, defaults in expected.items():
            for body in ({"kind": kind}, {"kind": kind, "params": {}}):  # left out, or empty
                r = client.post("/jobs", json={**body, "subject_id": subject["id"]})
                assert r.status_code == 202, r.text
                job = r.json()
                jobs.append(job["id"])
                (stored,) = db_rows(url, "SELECT params FROM jobs WHERE id = :i", i=job["id"])
                params = stored[0] if isinstance(stored[0], dict) else json.loads(stored[0])
                assert params == job["params"]
                parts = 1
                if kind == "study":  # the route fills in the subjects it found, a part each
                    subjects = params.pop("subject_ids")
                    assert subject["id"] in subjects
                    parts = len(subjects) + 1
                if kind != "simulate":  # one UE-ADL reach, its task not said: never a bar
                    reason = params.pop("target_reason")
                    assert "do not say their task" in reason, kind
                    assert "one condition (FR), and one end point cannot show a bar" in reason
                assert params == defaults, kind
                assert job["parts_total"] == parts
    finally:
        for job_id in jobs:  # no worker's sweeper may pick these up later
            client.delete(f"/jobs/{job_id}")


def test_job_result_sends_the_stored_payloads_and_gzips_large_bodies(client) -> None:
    """The result route splices the stored payload text into its body: the client must get back
    exactly the documents stored, and a large body gzipped when it asks for it."""
    from backend.db import new_session
    from backend.models import Job, Result, utcnow

    rng = np.random.default_rng(7)
    payloads = [
        {"cost": float(rng.normal()), "hand": rng.normal(size=(4000, 2)).tolist(), "note": 'é"x'},
        {"nested": {"a": [1, 2.5e-300, None, True], "b": "second"}, "empty": {}},
    ]
    with new_session() as session:
        job = Job(
            kind="simulate", params={}, status="succeeded", progress={}, parts_total=3,
            heartbeat_at=utcnow(),
        )  # fmt: skip
        session.add(job)
        session.flush()
        for i, payload in enumerate(payloads):
            session.add(
                Result(job_id=job.id, part=f"p{i}", kind="simulate", model="hybrid",
                       condition=f"P{i + 1}", payload=payload, worker="w")
            )  # fmt: skip
        session.commit()
        job_id = job.id

    r = client.get(f"/jobs/{job_id}/result", headers={"Accept-Encoding": "gzip"})
    assert r.status_code == 200 and r.headers["content-type"] == "application/json"
    assert r.headers.get("content-encoding") == "gzip"  # ~170 kB of JSON
    body = r.json()
    assert body["job_id"] == job_id and body["complete"] is False  # 2 of 3 parts
    assert [i["payload"] for i in body["items"]] == payloads
    assert [(i["part"], i["condition"], i["model"]) for i in body["items"]] == [
        ("p0", "P1", "hybrid"),
        ("p1", "P2", "hybrid"),
    ]
    # small bodies and clients that do not ask are answered plain
    assert "content-encoding" not in client.get(f"/jobs/{job_id}").headers
    plain = client.get(f"/jobs/{job_id}/result", headers={"Accept-Encoding": "identity"})
    assert "content-encoding" not in plain.headers and plain.json() == body
