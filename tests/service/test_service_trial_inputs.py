"""How a trial gets in, on PostgreSQL: the vertical axis and arm chosen at upload (stored on the
row, read again by PATCH), the same file twice for a subject (409), API errors in the API's
words (no CLI flags), and job parameters that could only fail in the worker (422 up front)."""

from __future__ import annotations

import csv
import json
import threading
from pathlib import Path

import numpy as np
import pytest

from tests.service.conftest import db_rows, problem_ok, ue_adl_files, ue_adl_subject

pytestmark = pytest.mark.service

# A proper rotation about the lab's lateral X axis: the UE-ADL files' Z up becomes Y up (the
# OpenSim convention), their Y forward becomes -Z.
Z_TO_Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


@pytest.fixture
def client(make_client, pg_url):
    return make_client(pg_url)


@pytest.fixture
def subject(client, shared_data: Path) -> dict:
    return client.post("/subjects", json=ue_adl_subject(shared_data)).json()


def _y_up_trc(path: Path, out: Path) -> Path:
    """The Vicon file rewritten as a Y-up TRC: the same movement, another lab convention."""
    from reachlab.io import read_markers, write_trc

    data = read_markers(path)
    return write_trc(out / f"{path.stem}.trc", data.labels, data.positions @ Z_TO_Y_UP.T, data.rate)


@pytest.fixture
def y_up(shared_data: Path, tmp_path: Path) -> dict:
    files = ue_adl_files(shared_data)
    return {
        "vicon": files["trials"][0],
        "vicon_static": files["static"],
        "trc": _y_up_trc(files["trials"][0], tmp_path),
        "trc_static": _y_up_trc(files["static"], tmp_path),
    }


def _post(client, subject_id: int, path: Path, static: Path | None = None, **data: str):
    files = {"file": (path.name, path.read_bytes())}
    if static is not None:
        files["static"] = (static.name, static.read_bytes())
    return client.post("/trials", data={"subject_id": str(subject_id), **data}, files=files)


def _stored(url: str, trial_id: int) -> tuple:
    (row,) = db_rows(url, "SELECT up, arm, condition FROM trials WHERE id = :i", i=trial_id)
    return row


def _features_match(got: dict, want: dict) -> None:
    for key, value in want.items():
        if value is None:
            assert got[key] is None, key
        else:
            assert got[key] == pytest.approx(value, rel=1e-7, abs=1e-9), key


# --- up / arm at upload --------------------------------------------------------------------


def test_up_field_reads_a_y_up_file_as_the_z_up_original(client, subject, y_up, pg_url) -> None:
    """The same reach written in both conventions gives the same features once each is read
    with its own vertical axis (the rotation is exact, so the features agree to rounding)."""
    z = _post(client, subject["id"], y_up["vicon"], y_up["vicon_static"], up="z")
    y = _post(client, subject["id"], y_up["trc"], y_up["trc_static"], up="y")
    assert z.status_code == y.status_code == 201, (z.text[:300], y.text[:300])
    z, y = z.json(), y.json()
    assert (z["up"], y["up"], y["arm"], y["fmt"]) == ("z", "y", None, "trc")
    _features_match(y["features"], z["features"])
    np.testing.assert_allclose(y["analysis"]["theta0"], z["analysis"]["theta0"], atol=1e-9)
    assert _stored(pg_url, y["id"])[:2] == ("y", None)
    assert client.get(f"/trials/{y['id']}").json()["up"] == "y"
    listed = client.get("/trials", params={"subject_id": subject["id"]}).json()["items"]
    assert {t["id"]: t["up"] for t in listed} == {z["id"]: "z", y["id"]: "y"}

    # The same Y-up file read as Z-up is another movement: the field is what decided.
    wrong = _post(client, subject["id"], y_up["trc"], y_up["trc_static"], up="z",
                  allow_duplicate="true").json()  # fmt: skip
    assert abs(wrong["features"]["mv_deg"] - z["features"]["mv_deg"]) > 45


@pytest.mark.parametrize(
    ("field", "value"), [("up", "w"), ("up", "Z "), ("up", "zz"), ("arm", "both"), ("arm", "L")]
)
def test_bad_up_or_arm_is_a_422_naming_it(client, subject, y_up, pg_url, field, value) -> None:
    before = db_rows(pg_url, "SELECT count(*) FROM trials")[0][0]
    problem = problem_ok(_post(client, subject["id"], y_up["trc"], **{field: value}), 422)
    assert [e["loc"][:2] for e in problem["errors"]] == [["body", field]], problem
    assert db_rows(pg_url, "SELECT count(*) FROM trials")[0][0] == before


def test_empty_up_and_arm_are_the_defaults(client, subject, y_up, pg_url) -> None:
    r = _post(client, subject["id"], y_up["vicon"], y_up["vicon_static"], up="", arm="")
    assert r.status_code == 201, r.text
    trial = r.json()
    assert (trial["up"], trial["arm"]) == (None, None)
    assert _stored(pg_url, trial["id"])[:2] == (None, None)


def test_openapi_documents_up_arm_and_allow_duplicate(client) -> None:
    from reachlab.onset import ONSET_RULES

    schema = client.get("/openapi.json").json()
    components = schema["components"]["schemas"]
    ref = schema["paths"]["/trials"]["post"]["requestBody"]["content"]["multipart/form-data"]
    form = components[ref["schema"]["$ref"].rsplit("/", 1)[-1]]["properties"]
    enums = {
        # optional multipart fields are documented as never null (backend.main): one enum
        name: sorted(e for s in form[name].get("anyOf", [form[name]]) for e in s.get("enum", []))
        for name in ("up", "arm", "onset_rule")
    }
    assert enums == {
        "up": sorted(["", "x", "y", "z", "-x", "-y", "-z"]),
        "arm": ["", "left", "right"],
        "onset_rule": sorted(["", *ONSET_RULES]),  # the library's list
    }
    assert form["allow_duplicate"]["default"] is False
    assert "existing_trial_id" in components["Problem"]["properties"]
    patch = schema["paths"]["/trials/{trial_id}"]["patch"]
    body = patch["requestBody"]["content"]["application/json"]["schema"]["$ref"]
    assert sorted(components[body.rsplit("/", 1)[-1]]["properties"]) == [
        "arm", "condition", "marker_map", "onset_rule", "up",
    ]  # fmt: skip


def test_format_default_up_reads_a_trc_as_y_up(client, subject, y_up, pg_url) -> None:
    """No up given: a TRC is read Y-up (its format's convention) and the analysis says so."""
    z = _post(client, subject["id"], y_up["vicon"], y_up["vicon_static"]).json()
    y = _post(client, subject["id"], y_up["trc"], y_up["trc_static"]).json()
    assert y["up"] is None and _stored(pg_url, y["id"])[0] is None
    assert y["analysis"]["vertical"]["axis"] in ("y", "+y")
    assert y["analysis"]["vertical"]["why"]
    assert z["analysis"]["vertical"]["axis"] in ("z", "+z")
    _features_match(y["features"], z["features"])


def _left_subject(client, shared: Path) -> dict:
    with open(shared / "ue_adl_left" / "subjects.csv", newline="") as fh:
        row = next(r for r in csv.DictReader(fh) if r["participant"] == "ADL009")
    body = {"name": "ADL009", "mass": float(row["mass_kg"]), "height": float(row["height_m"])}
    return client.post("/subjects", json=body).json()


def _left_files(shared: Path) -> tuple[Path, Path]:
    folder = shared / "ue_adl_left" / "ADL009"
    return folder / "ADL009FL1.csv", folder / "ADL009_static.csv"


def test_arm_field_and_auto_side_on_a_left_arm_reach(client, shared_data, pg_url) -> None:
    """ADL009 FL1 carries both arms' markers; the left one moved.  Forced or automatic, the
    analysis is of the left arm, mirrored; forcing the resting right arm is refused by the
    re-analysis and leaves the row as it was."""
    subject = _left_subject(client, shared_data)
    trial, static = _left_files(shared_data)
    forced = _post(client, subject["id"], trial, static, arm="left")
    assert forced.status_code == 201, forced.text
    forced = forced.json()
    assert forced["arm"] == "left" and _stored(pg_url, forced["id"])[1] == "left"
    assert forced["analysis"]["arm"]["side"] == "left"
    assert forced["analysis"]["arm"]["mirrored"] is True and forced["analysis"]["arm"]["why"]
    auto = _post(client, subject["id"], trial, static, allow_duplicate="true").json()
    assert auto["arm"] is None and auto["analysis"]["arm"]["side"] == "left"
    _features_match(auto["features"], forced["features"])

    before = client.get(f"/trials/{auto['id']}").json()
    problem = problem_ok(client.patch(f"/trials/{auto['id']}", json={"arm": "right"}), 422)
    assert "--" not in problem["detail"]
    assert client.get(f"/trials/{auto['id']}").json() == before
    assert _stored(pg_url, auto["id"])[1] is None


# --- PATCH: relabel and read again ---------------------------------------------------------


def test_patch_reads_the_stored_files_again(client, subject, y_up, pg_url) -> None:
    from reachlab.analysis import load_trial
    from reachlab.arm import Subject

    reference = _post(client, subject["id"], y_up["vicon"], y_up["vicon_static"], up="z").json()
    r = _post(client, subject["id"], y_up["trc"], y_up["trc_static"], up="z", condition="FR")
    assert r.status_code == 201, r.text
    trial = r.json()
    assert abs(trial["features"]["mv_deg"] - reference["features"]["mv_deg"]) > 45  # misread

    r = client.patch(f"/trials/{trial['id']}", json={"up": "y"})
    assert r.status_code == 200, r.text
    fixed = r.json()
    assert fixed["up"] == "y" and fixed["condition"] == "FR" and fixed["id"] == trial["id"]
    _features_match(fixed["features"], reference["features"])
    # independent: the library on the same files with the same axis
    direct = load_trial(
        y_up["trc"],
        static=y_up["trc_static"],
        up="y",
        subject=Subject.from_anthropometry(subject["mass"], subject["height"]),
    )
    np.testing.assert_allclose(fixed["analysis"]["trajectory"]["hand"], direct.hand, atol=1e-12)
    assert client.get(f"/trials/{trial['id']}").json() == fixed  # what was stored
    # the jobs' bridge (worker: backend.science.reanalyse) reads it with the stored settings
    from backend.db import new_session
    from backend.models import Trial
    from backend.science import reanalyse

    with new_session() as session:
        row = session.get(Trial, trial["id"])
        again = reanalyse(row, row.subject)
    np.testing.assert_allclose(again.hand, direct.hand, atol=1e-12)
    assert _stored(pg_url, trial["id"]) == ("y", None, "FR")
    assert client.get(f"/trials/{trial['id']}/file").content == y_up["trc"].read_bytes()

    # relabel only: the analysis is left as it is
    r = client.patch(f"/trials/{trial['id']}", json={"condition": "  P3 "})
    assert r.status_code == 200 and r.json()["condition"] == "P3"
    assert r.json()["analysis"] == fixed["analysis"]
    assert (
        client.patch(f"/trials/{trial['id']}", json={"condition": None}).json()["condition"] is None
    )

    # a reading that fails is a 422 and changes nothing (the label sent with it neither)
    before = client.get(f"/trials/{trial['id']}").json()
    bad = client.patch(
        f"/trials/{trial['id']}", json={"marker_map": {"elbow": "NOPE"}, "condition": "P9"}
    )
    problem = problem_ok(bad, 422)
    assert "NOPE" in problem["detail"] and "--" not in problem["detail"]
    assert client.get(f"/trials/{trial['id']}").json() == before
    assert db_rows(pg_url, "SELECT marker_map FROM trials WHERE id = :i", i=trial["id"]) == [
        (None,)
    ]

    # a marker map that works is stored with its reading; null goes back to detection
    good = {"finger": "RFTP"}
    r = client.patch(f"/trials/{trial['id']}", json={"marker_map": good})
    assert r.status_code == 200, r.text
    assert r.json()["marker_map"] == good and r.json()["analysis"]["marker_map"]["finger"]
    r = client.patch(f"/trials/{trial['id']}", json={"marker_map": None, "up": None})
    assert r.json()["marker_map"] is None and r.json()["up"] is None


def test_onset_rule_at_upload_stored_and_read_again_by_patch(client, subject, y_up, pg_url) -> None:
    """``onset_rule`` (the library's "ue-adl" option) at upload, stored on the row like ``up``,
    changed by PATCH (the files read again) and used by the jobs' bridge; each reading agrees
    with the library called directly on the same files with that rule."""
    from backend.science import jsonable
    from reachlab.analysis import load_trial
    from reachlab.arm import Subject

    def direct(rule: str) -> dict:
        found = load_trial(
            y_up["vicon"],
            static=y_up["vicon_static"],
            onset_rule=rule,
            subject=Subject.from_anthropometry(subject["mass"], subject["height"]),
        )
        return jsonable(found.to_dict())

    r = _post(client, subject["id"], y_up["vicon"], y_up["vicon_static"], onset_rule="ue-adl")
    assert r.status_code == 201, r.text
    trial = r.json()
    assert trial["onset_rule"] == "ue-adl" and trial["analysis"]["onset_rule"] == "ue-adl"
    _features_match(trial["features"], direct("ue-adl")["features"])
    assert db_rows(pg_url, "SELECT onset_rule FROM trials WHERE id = :i", i=trial["id"]) == [
        ("ue-adl",)
    ]
    from backend.db import new_session
    from backend.models import Trial
    from backend.science import reanalyse

    with new_session() as session:
        row = session.get(Trial, trial["id"])
        assert reanalyse(row, row.subject).onset_rule == "ue-adl"

    r = client.patch(f"/trials/{trial['id']}", json={"onset_rule": "paper"})
    assert r.status_code == 200, r.text
    assert r.json()["onset_rule"] == "paper" and r.json()["analysis"]["onset_rule"] == "paper"
    _features_match(r.json()["features"], direct("paper")["features"])
    r = client.patch(f"/trials/{trial['id']}", json={"onset_rule": None})
    assert r.json()["onset_rule"] is None and r.json()["analysis"]["onset_rule"] == "paper"

    problem = problem_ok(
        _post(client, subject["id"], y_up["vicon"], y_up["vicon_static"], onset_rule="later"),
        422,
    )
    assert "onset_rule" in json.dumps(problem)


def test_patch_refuses_bad_bodies(client, subject, y_up) -> None:
    trial = _post(client, subject["id"], y_up["vicon"], y_up["vicon_static"]).json()
    for body, field in (
        ({"up": "q"}, "up"),
        ({"arm": "left-ish"}, "arm"),
        ({"marker_map": ["elbow"]}, "marker_map"),
        ({"marker_map": {"elbow": 3}}, "marker_map"),
        ({"condition": "x" * 101}, "condition"),
        ({"filename": "renamed.csv"}, "filename"),
    ):
        problem = problem_ok(client.patch(f"/trials/{trial['id']}", json=body), 422)
        assert problem["errors"][0]["loc"][:2] == ["body", field], (body, problem)
    problem_ok(client.patch("/trials/999999", json={"condition": "P1"}), 404)
    assert client.get(f"/trials/{trial['id']}").json()["condition"] is None


# --- the same file twice ---------------------------------------------------------------------


def test_same_file_twice_for_a_subject_is_a_409(client, subject, shared_data, pg_url) -> None:
    files = ue_adl_files(shared_data)
    first = _post(client, subject["id"], files["trials"][0], files["static"], condition="FR")
    assert first.status_code == 201, first.text
    first = first.json()

    def count() -> int:
        sql = "SELECT count(*) FROM trials WHERE subject_id = :s"
        return db_rows(pg_url, sql, s=subject["id"])[0][0]

    # another name, another label, another axis: the same bytes all the same
    again = client.post(
        "/trials",
        data={"subject_id": str(subject["id"]), "condition": "P1", "up": "y"},
        files={"file": ("renamed.csv", files["trials"][0].read_bytes())},
    )
    problem = problem_ok(again, 409)
    assert problem["type"] == "urn:reachlab:problem:duplicate-trial"
    assert f"trial {first['id']}" in problem["detail"] and "allow_duplicate" in problem["detail"]
    assert problem["existing_trial_id"] == first["id"]
    assert count() == 1
    problem_ok(_post(client, subject["id"], files["trials"][0], allow_duplicate="false"), 409)

    # the intended case, said explicitly
    twice = _post(
        client, subject["id"], files["trials"][0], files["static"], allow_duplicate="true"
    )
    assert twice.status_code == 201, twice.text
    assert twice.json()["sha256"] == first["sha256"] and count() == 2
    # another subject may have the same file
    other = client.post("/subjects", json=ue_adl_subject(shared_data)).json()
    assert _post(client, other["id"], files["trials"][0], files["static"]).status_code == 201


def test_concurrent_uploads_of_one_file_store_it_once(server, shared_data, pg_url) -> None:
    """Two uploads of the same file at the same moment: one row, one 201 and one 409."""
    files = ue_adl_files(shared_data)
    with server.client() as api:
        subject = api.post("/subjects", json=ue_adl_subject(shared_data)).json()
    body = files["trials"][0].read_bytes()
    static = files["static"].read_bytes()
    answers: list[int] = []
    start = threading.Barrier(3)

    def upload() -> None:
        with server.client() as api:
            start.wait()
            r = api.post(
                "/trials",
                data={"subject_id": str(subject["id"])},
                files={"file": ("a.csv", body), "static": ("s.csv", static)},
            )
            answers.append(r.status_code)

    threads = [threading.Thread(target=upload) for _ in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(120)
    assert sorted(answers) == [201, 409, 409], answers
    sql = "SELECT count(*) FROM trials WHERE subject_id = :s"
    assert db_rows(pg_url, sql, s=subject["id"]) == [(1,)]


# --- errors in the API's words ----------------------------------------------------------------


def test_api_errors_name_no_cli_flags(client, subject, shared_data) -> None:
    """Without its static trial the reach's elbow cannot be located: the library's hint names
    the CLI's --static and its role=label syntax; the API says the field and JSON instead."""
    files = ue_adl_files(shared_data)
    problem = problem_ok(_post(client, subject["id"], files["trials"][0]), 422)
    detail = problem["detail"]
    assert "ADL001FR1.csv" in detail and "elbow" in detail
    assert "--" not in detail, detail
    assert "static field" in detail, detail
    example = detail[detail.index("e.g. ") + 5 :]
    assert set(json.loads(example[: example.index("}") + 1])) == {"shoulder", "elbow", "finger"}


@pytest.mark.parametrize(
    ("message", "said"),
    [
        ("a.trc: the plane is 80° from vertical; give --up y", 'give up="y"'),
        ("a.trc: try --up=-y or --arm left", 'try up="-y" or arm="left"'),
        ("b.csv: need --static", "need the static field"),
        (
            "c.csv: see --markers and --bar-distance",
            "see the marker_map field and the bar_distance",
        ),
        ("file x--up.csv: --max-gap 3", "file x--up.csv: max_gap 3"),
    ],
)
def test_api_text_maps_every_flag(message: str, said: str) -> None:
    from backend.science import api_text

    assert said in api_text(message)


# --- job parameters that could only fail later -------------------------------------------------


def _short_armed(client) -> dict:
    body = {"name": "short", "mass": 60, "height": 1.6, "upper_arm_length": 0.25,
            "forearm_hand_length": 0.30}  # fmt: skip
    return client.post("/subjects", json=body).json()


@pytest.mark.parametrize(
    ("params", "named"),
    [
        ('{"target": "point", "end_point": [NaN, 0.3]}', "finite"),
        ('{"target": "point", "end_point": [0.4, Infinity]}', "finite"),
        ('{"target": "point", "end_point": [1e999, 0.0]}', "finite"),
        ('{"end_point": [NaN, 0.0]}', "finite"),  # not used by the bar target, still not a point
        ('{"target": "point", "end_point": [0.6, 0.0]}', "out of subject"),  # L = 0.55 m
        ('{"target": "point", "end_point": [0.0, 0.02]}', "out of subject"),  # |l1 - l2| = 0.05
    ],
)
def test_simulate_end_point_refused_at_post(client, params, named) -> None:
    subject = _short_armed(client)
    before = client.get("/jobs").json()["total"]
    body = f'{{"kind": "simulate", "subject_id": {subject["id"]}, "params": {params}}}'
    r = client.post("/jobs", content=body, headers={"content-type": "application/json"})
    problem = problem_ok(r, 422)
    (error,) = problem["errors"]
    # a non-finite coordinate is named by its index (backend.types.Finite)
    assert error["loc"][:3] == ["body", "params", "end_point"], error
    assert named in error["msg"] and problem["detail"].startswith("params.end_point")
    assert client.get("/jobs").json()["total"] == before


def test_reach_is_the_subjects(client) -> None:
    """0.6 m is out of the short arm's reach but within the default subject's (L = 0.77 m)."""
    subject = _short_armed(client)
    params = {"target": "point", "end_point": [0.6, 0.0], "models": ["angle_jerk"]}
    problem_ok(client.post("/jobs", json={"kind": "simulate", "subject_id": subject["id"],
                                          "params": params}), 422)  # fmt: skip
    r = client.post("/jobs", json={"kind": "simulate", "params": params})
    assert r.status_code == 202, r.text
    client.delete(f"/jobs/{r.json()['id']}")  # no worker may pick it up later
    inside = {**params, "end_point": [0.4, -0.2]}
    r = client.post("/jobs", json={"kind": "simulate", "subject_id": subject["id"],
                                   "params": inside})  # fmt: skip
    assert r.status_code == 202, r.text
    client.delete(f"/jobs/{r.json()['id']}")


def test_ioc_fixed_cost_must_be_searched(client, subject, shared_data) -> None:
    files = ue_adl_files(shared_data)
    _post(client, subject["id"], files["trials"][0], files["static"], condition="FR")

    def post(params: dict):
        return client.post(
            "/jobs", json={"kind": "ioc", "subject_id": subject["id"], "params": params}
        )

    two = ["hand_jerk", "energy"]
    for params in ({"costs": two, "fixed": "torque"}, {"fixed": "bogus_cost"}):
        problem = problem_ok(post(params), 422)
        (error,) = problem["errors"]
        assert error["loc"] == ["body", "params", "fixed"], error
        assert "not among the searched" in error["msg"] and params["fixed"] in error["msg"]
    jobs = []
    for params, stored in (
        ({"costs": two, "fixed": " Energy "}, "energy"),  # the library's spelling rule
        ({"costs": two}, "auto"),  # auto: the library picks a searched one
    ):
        r = post(params)
        assert r.status_code == 202, r.text
        assert r.json()["params"]["fixed"] == stored
        jobs.append(r.json()["id"])
    for job_id in jobs:  # no worker may pick these up later
        client.delete(f"/jobs/{job_id}")


def test_simulate_duration_the_solver_refuses_is_refused_at_post(client) -> None:
    """The solver takes 0.1-5 s (reachlab.ocp.solver): 0.07 s is a 422 now, not a failed part."""
    from reachlab.errors import ParameterError
    from reachlab.ocp import simulate

    with pytest.raises(ParameterError, match="duration"):  # what the worker would meet
        simulate("angle_jerk", "P1", duration=0.07)
    r = client.post("/jobs", json={"kind": "simulate", "params": {"duration": 0.07}})
    (error,) = problem_ok(r, 422)["errors"]
    assert error["loc"] == ["body", "params", "duration"], error
