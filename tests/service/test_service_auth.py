"""Who may read: API keys made with the real ``reachlab-admin`` CLI, every route's answer to no
key / a bad key / each scope, the dashboard's cookie, the bootstrap token, the audit log, the
start-up refusal the compose file relies on, the security headers, and a participant's
withdrawal (their jobs and results go too) on PostgreSQL and on SQLite."""

from __future__ import annotations

import hashlib
import json
import os
import re
import secrets
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
import yaml
from fastapi.routing import APIRoute

from backend.auth import MISS_RELOAD_S
from tests.processes import create_key
from tests.service.conftest import (
    COMPOSE,
    REDIS_DB,
    ROOT,
    Proc,
    Server,
    Worker,
    db_rows,
    migrated_pg_database,
    migrated_sqlite,
    poll_job,
    problem_ok,
    start_together,
    ue_adl_files,
    ue_adl_subject,
)

pytestmark = [pytest.mark.service]

SCOPES = ("read", "write", "admin")


def admin_cli(url: str, *args: str) -> subprocess.CompletedProcess:
    """The reachlab-admin console script's code (backend.admin:main), as a process."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("REACHLAB_")}
    env.update({"REACHLAB_DATABASE_URL": url, "PYTHONPATH": str(ROOT)})
    return subprocess.run(
        [sys.executable, "-m", "backend.admin", *args],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=60,
    )  # fmt: skip


def bearer(key: dict | str) -> dict[str, str]:
    return {"Authorization": f"Bearer {key['secret'] if isinstance(key, dict) else key}"}


@pytest.fixture(scope="module")
def keyed_url() -> Iterator[str]:
    """A database of this module alone: its keys turn authentication on for it only."""
    with migrated_pg_database() as url:
        yield url


@pytest.fixture(scope="module")
def keys(keyed_url: str) -> dict[str, dict]:
    return {scope: create_key(keyed_url, scope, f"{scope}-user") for scope in SCOPES}


def upload(client, subject_id: int, shared: Path, name: str = "ADL001", **headers) -> dict:
    files = ue_adl_files(shared, name)
    r = client.post(
        "/trials",
        data={"subject_id": str(subject_id), "condition": "FR"},
        files={
            "file": (files["trials"][0].name, files["trials"][0].read_bytes()),
            "static": (files["static"].name, files["static"].read_bytes()),
        },
        headers=headers,
    )
    assert r.status_code == 201, r.text
    return r.json()


def test_keys_cli_lists_without_secrets_and_stores_only_hashes(keyed_url, keys) -> None:
    listed = admin_cli(keyed_url, "keys", "list", "--json")
    assert listed.returncode == 0, listed.stderr
    rows = {r["id"]: r for r in json.loads(listed.stdout)}
    for scope, key in keys.items():
        assert rows[key["id"]]["scope"] == scope and rows[key["id"]]["revoked_at"] is None
        assert key["secret"] not in listed.stdout
        assert len(key["secret"]) >= 40  # 256 random bits, url-safe
    text = admin_cli(keyed_url, "keys", "list")
    assert all(k["secret"] not in text.stdout for k in keys.values())
    assert "read-user" in text.stdout
    stored = db_rows(keyed_url, "SELECT name, scope, secret_sha256, prefix FROM api_keys")
    flat = json.dumps(stored)
    for key in keys.values():
        assert key["secret"] not in flat
        assert hashlib.sha256(key["secret"].encode()).hexdigest() in flat
    # Bad input: a message naming it, a non-zero exit, no row.
    bad = admin_cli(keyed_url, "keys", "create", "--scope", "root", "--name", "x")
    assert bad.returncode == 2 and "scope" in bad.stderr
    missing = admin_cli(keyed_url, "keys", "revoke", "999999")
    assert missing.returncode == 2 and "no key with id 999999" in missing.stderr
    assert len(db_rows(keyed_url, "SELECT id FROM api_keys")) == len(keys)


# Every route of the app and the scope it needs; None: open to all.
ROUTES: list[tuple[str, str, str | None, dict]] = [
    ("GET", "/health", None, {}),
    ("GET", "/session", None, {}),
    ("POST", "/session", None, {}),  # answers 401 itself without a key: checked below
    ("DELETE", "/session", None, {}),
    ("GET", "/", None, {}),
    ("GET", "/static/plotly.min.js", None, {}),
    ("GET", "/subjects", "read", {}),
    ("GET", "/subjects/{s}", "read", {}),
    ("POST", "/subjects", "write", {"json": {}}),
    ("PATCH", "/subjects/{s}", "write", {"json": {"notes": "checked"}}),
    ("DELETE", "/subjects/{s}", "write", {"missing": True}),
    ("GET", "/trials", "read", {}),
    ("GET", "/trials/{t}", "read", {}),
    ("GET", "/trials/{t}/file", "read", {}),
    ("POST", "/trials", "write", {}),
    ("PATCH", "/trials/{t}", "write", {"json": {"condition": "checked"}}),
    ("DELETE", "/trials/{t}", "write", {"missing": True}),
    ("GET", "/jobs", "read", {}),
    ("POST", "/jobs", "write", {"json": {}}),
    ("GET", "/jobs/{j}", "read", {}),
    ("DELETE", "/jobs/{j}", "write", {"missing": True}),
    ("GET", "/jobs/{j}/result", "read", {}),
    ("GET", "/jobs/{j}/result.csv", "read", {}),
    ("GET", "/jobs/{j}/report.html", "read", {}),
    ("GET", "/jobs/{j}/report/{table}.csv", "read", {}),
    ("GET", "/jobs/{j}/tidy/{table}.csv", "read", {}),
    ("GET", "/jobs/{j}/tidy/{table}.parquet", "read", {}),
    ("GET", "/audit", "admin", {}),
    ("GET", "/conventions", "read", {}),
]
TEMPLATE_IDS = {"s": "subject_id", "t": "trial_id", "j": "job_id"}


def _path(template: str, ids: dict[str, int], missing: bool) -> str:
    path = template.replace("{table}", "table3")
    for short in "stj":
        path = path.replace("{" + short + "}", str(999999 if missing else ids[short]))
    return path


def test_every_route_answers_401_and_403_by_scope(make_client, keyed_url, keys, shared_data):
    client = make_client(keyed_url)
    # The table covers every route the app has: a new one cannot slip in unguarded.
    served = {
        (method.upper(), path)
        for path, ops in client.get("/openapi.json").json()["paths"].items()
        for method in ops
    } | {
        (method, route.path)  # the routes left out of the schema (the dashboard's)
        for route in client.app.routes
        if isinstance(route, APIRoute)
        for method in route.methods
    }
    table = {(m, p.replace("{s}", "{subject_id}").replace("{t}", "{trial_id}")
              .replace("{j}", "{job_id}")) for m, p, _, _ in ROUTES}  # fmt: skip
    assert served == table, served ^ table
    for path, ops in client.get("/openapi.json").json()["paths"].items():
        for method, op in ops.items():
            assert {"401", "403"} <= set(op["responses"]), (method, path)  # documented

    admin = bearer(keys["admin"])
    subject = client.post("/subjects", json=ue_adl_subject(shared_data), headers=admin).json()
    trial = upload(client, subject["id"], shared_data, **admin)
    job = client.post(
        "/jobs",
        json={"kind": "simulate", "subject_id": subject["id"], "params": {"models": ["hybrid"]}},
        headers=admin,
    )
    assert job.status_code == 202, job.text
    ids = {"s": subject["id"], "t": trial["id"], "j": job.json()["id"]}

    callers = {"none": {}, "bad": bearer("rlk_" + secrets.token_urlsafe(32))}
    callers.update({scope: bearer(keys[scope]) for scope in SCOPES})
    for method, template, needed, opts in ROUTES:
        path = _path(template, ids, opts.get("missing", False))
        for who, headers in callers.items():
            r = client.request(method, path, headers=headers, json=opts.get("json"))
            client.cookies.clear()  # POST /session sets one: each caller stands alone
            where = f"{method} {path} as {who}: {r.status_code} {r.text[:200]}"
            if needed is None:
                if (method, template) == ("POST", "/session") and who in ("none", "bad"):
                    problem_ok(r, 401)
                else:
                    assert r.status_code < 400, where
            elif who in ("none", "bad"):
                body = problem_ok(r, 401)
                assert r.headers["www-authenticate"] == "Bearer", where
                assert "key" in body["detail"], where
            elif SCOPES.index(who) < SCOPES.index(needed):
                body = problem_ok(r, 403)
                assert needed in body["detail"], where
            else:
                assert r.status_code not in (401, 403) and r.status_code < 500, where
    # Open without a key: the schema and the dashboard's files.
    for path in ("/openapi.json", "/static/app.js", "/static/style.css"):
        assert client.get(path).status_code == 200, path


def test_revoked_key_is_refused_and_auth_stays_on(make_client, keyed_url, keys) -> None:
    client = make_client(keyed_url)
    doomed = create_key(keyed_url, "admin", "leaving")
    assert client.get("/subjects", headers=bearer(doomed)).status_code == 200
    done = admin_cli(keyed_url, "keys", "revoke", str(doomed["id"]))
    assert done.returncode == 0 and "revoked" in done.stdout
    time.sleep(2.2)  # backend.auth.CACHE_SECONDS
    problem_ok(client.get("/subjects", headers=bearer(doomed)), 401)
    listed = {r["id"]: r for r in json.loads(admin_cli(keyed_url, "keys", "list", "--json").stdout)}
    assert listed[doomed["id"]]["revoked_at"] is not None
    assert client.get("/subjects", headers=bearer(keys["read"])).status_code == 200


def test_dashboard_cookie_needs_the_client_header_on_writes(make_client, keyed_url, keys):
    client = make_client(keyed_url)
    assert client.get("/session").json() == {"auth": True, "caller": None}
    problem_ok(client.post("/session", headers=bearer("rlk_wrong")), 401)
    r = client.post("/session", headers=bearer(keys["write"]))
    assert r.status_code == 200 and r.json()["caller"]["name"] == "write-user"
    cookie = r.headers["set-cookie"].lower()
    assert "httponly" in cookie and "samesite=strict" in cookie and "path=/" in cookie
    # From now on the cookie alone authenticates reads...
    assert client.get("/subjects").status_code == 200
    assert client.get("/session").json()["caller"]["scope"] == "write"
    # ...but a write needs the header another site cannot add (no CSRF).
    body = {"name": "cookie", "mass": 70, "height": 1.7}
    assert "x-reachlab-client" in problem_ok(client.post("/subjects", json=body), 403)["detail"]
    made = client.post("/subjects", json=body, headers={"X-Reachlab-Client": "dashboard"})
    assert made.status_code == 201, made.text
    assert client.delete("/session").status_code == 204
    problem_ok(client.get("/subjects"), 401)


def test_bootstrap_token_is_an_admin_key(make_client) -> None:
    with migrated_pg_database() as url:
        client = make_client(url, api_token="boot-" + secrets.token_hex(16))
        token = os.environ["REACHLAB_API_TOKEN"]
        problem_ok(client.get("/subjects"), 401)  # reads too, with no key in the table
        assert client.get("/audit", headers=bearer(token)).status_code == 200
        made = client.post(
            "/subjects", json={"name": "b", "mass": 70, "height": 1.7}, headers=bearer(token)
        )
        assert made.status_code == 201
        rows = db_rows(url, "SELECT key_id, key_name, action FROM audit_log")
        assert rows == [(None, "REACHLAB_API_TOKEN", "create")]


def test_audit_records_who_created_read_and_deleted(make_client, keyed_url, keys, shared_data):
    client = make_client(keyed_url)
    writer, admin = bearer(keys["write"]), bearer(keys["admin"])
    person = {**ue_adl_subject(shared_data), "name": "Audited Participant"}
    subject = client.post("/subjects", json=person, headers=writer).json()
    trial = upload(client, subject["id"], shared_data, **writer)
    assert client.get(f"/trials/{trial['id']}/file", headers=bearer(keys["read"])).content
    assert client.delete(f"/subjects/{subject['id']}", headers=writer).status_code == 204

    problem_ok(client.get("/audit", headers=writer), 403)
    log = client.get("/audit", headers=admin, params={"limit": 1000}).json()["items"]
    mine = [
        (e["key_id"], e["key_name"], e["action"], e["target"], e["target_id"])
        for e in reversed(log)
        if (e["target"], e["target_id"]) in {("subject", subject["id"]), ("trial", trial["id"])}
    ]
    assert mine == [
        (keys["write"]["id"], "write-user", "create", "subject", subject["id"]),
        (keys["write"]["id"], "write-user", "create", "trial", trial["id"]),
        (keys["read"]["id"], "read-user", "read_file", "trial", trial["id"]),
        (keys["write"]["id"], "write-user", "delete", "subject", subject["id"]),
    ]
    deleted = next(e for e in log if e["action"] == "delete" and e["target_id"] == subject["id"])
    assert deleted["detail"]["trials"] == 1
    # Ids only: the withdrawn participant's name does not stay behind in the log.
    assert "Audited Participant" not in json.dumps(log)


def test_security_headers_on_every_kind_of_response(make_client, keyed_url, keys) -> None:
    client = make_client(keyed_url)
    responses = {
        "dashboard": client.get("/"),
        "script": client.get("/static/app.js"),
        "health": client.get("/health"),
        "schema": client.get("/openapi.json"),
        "401": client.get("/subjects"),
        "404": client.get("/subjects/999999", headers=bearer(keys["read"])),
        "413": client.post(
            "/subjects", content=b"x" * (4 * 1024 * 1024), headers=bearer(keys["write"])
        ),
    }
    assert responses["413"].status_code == 413
    for what, r in responses.items():
        assert r.headers.get("x-content-type-options") == "nosniff", what
        assert r.headers.get("x-frame-options") == "DENY", what
        assert r.headers.get("referrer-policy") == "no-referrer", what
        directives = r.headers["content-security-policy"].split("; ")
        policy = {d.split(" ", 1)[0]: d.partition(" ")[2] for d in directives}
        assert policy["script-src"] == "'self'", what  # no inline script, no eval
        assert policy["frame-ancestors"] == "'none'" and policy["object-src"] == "'none'", what
    # The dashboard shell has no inline script or handler for the policy to block.
    page = responses["dashboard"].text
    assert re.search(r"<script(?![^>]*\bsrc=)", page) is None
    assert re.search(r"\son[a-z]+\s*=", page) is None


def test_api_refuses_to_start_without_a_key_as_compose_runs_it(service_env, logs) -> None:
    api_env = yaml.safe_load(COMPOSE.read_text())["services"]["api"]["environment"]
    assert str(api_env["REACHLAB_REQUIRE_AUTH"]).lower() == "true"
    assert api_env["REACHLAB_API_TOKEN"] == "${REACHLAB_API_TOKEN:-}"
    with migrated_pg_database() as url:
        env = {**service_env, "REACHLAB_DATABASE_URL": url, "REACHLAB_REQUIRE_AUTH": "true"}
        env.pop("REACHLAB_API_TOKEN", None)
        refused = Server(env, logs / "api-no-key.log")
        Proc.start(refused)  # not Server.start: that waits for /health
        assert refused.popen is not None
        refused.popen.wait(timeout=90)
        assert refused.popen.returncode != 0
        assert "no API key is configured" in refused.log_text()
        create_key(url, "admin", "lab admin")
        server = Server(env, logs / "api-with-key.log").start()
        try:
            with httpx.Client(base_url=server.url, timeout=30) as client:
                problem_ok(client.get("/subjects"), 401)
                assert client.get("/health").status_code == 200
        finally:
            server.stop()


# --- a participant's withdrawal, on both databases -------------------------------------------


def _subject_with_trial(client: httpx.Client, shared: Path, name: str) -> tuple[dict, dict]:
    subject = client.post("/subjects", json=ue_adl_subject(shared, name)).json()
    return subject, upload(client, subject["id"], shared, name)


def _simulate(client: httpx.Client, subject_id: int) -> int:
    body = {
        "kind": "simulate",
        "subject_id": subject_id,
        "params": {"models": ["angle_acceleration"], "conditions": ["P1"]},
    }
    r = client.post("/jobs", json=body)
    assert r.status_code == 202, r.text
    return r.json()["id"]


def _study(client: httpx.Client, subject_ids: list[int]) -> int:
    body = {"kind": "study", "params": {"subject_ids": subject_ids, "models": ["angle_jerk"]}}
    r = client.post("/jobs", json=body)
    assert r.status_code == 202, r.text
    client.delete(f"/jobs/{r.json()['id']}")  # its parts stay listed; no need to run them
    return r.json()["id"]


def check_withdrawal(client: httpx.Client, url: str, shared: Path) -> None:
    leaving, leaving_trial = _subject_with_trial(client, shared, "ADL001")
    staying, staying_trial = _subject_with_trial(client, shared, "ADL002")
    sim_leaving, sim_staying = _simulate(client, leaving["id"]), _simulate(client, staying["id"])
    study_both = _study(client, [leaving["id"], staying["id"]])
    study_staying = _study(client, [staying["id"]])
    for job_id in (sim_leaving, sim_staying):
        assert poll_job(client, job_id, timeout=180)["status"] == "succeeded"
    gone_jobs = (sim_leaving, study_both)
    kept_jobs = (sim_staying, study_staying)

    def count(sql: str, ids: tuple[int, ...]) -> int:
        return len(db_rows(url, sql.format(ids=",".join(map(str, ids)))))

    assert count("SELECT id FROM results WHERE job_id IN ({ids})", gone_jobs) == 1
    assert count("SELECT id FROM job_parts WHERE job_id IN ({ids})", gone_jobs) == 4

    assert client.delete(f"/subjects/{leaving['id']}").status_code == 204
    assert count("SELECT id FROM trials WHERE subject_id IN ({ids})", (leaving["id"],)) == 0
    for table, column in (("jobs", "id"), ("job_parts", "job_id"), ("results", "job_id")):
        assert count(f"SELECT * FROM {table} WHERE {column} IN ({{ids}})", gone_jobs) == 0, table
    problem_ok(client.get(f"/jobs/{sim_leaving}"), 404)
    problem_ok(client.get(f"/trials/{leaving_trial['id']}"), 404)
    # The other participant keeps everything.
    assert client.get(f"/trials/{staying_trial['id']}").status_code == 200
    assert count("SELECT id FROM jobs WHERE id IN ({ids})", kept_jobs) == 2
    assert count("SELECT id FROM results WHERE job_id IN ({ids})", (sim_staying,)) == 1
    entry = db_rows(
        url,
        "SELECT detail FROM audit_log WHERE action = 'delete' AND target = 'subject' "
        "AND target_id = :id",
        id=leaving["id"],
    )
    detail = entry[0][0] if isinstance(entry[0][0], dict) else json.loads(entry[0][0])
    assert detail == {"trials": 1, "jobs": sorted(gone_jobs)}


@pytest.mark.slow
def test_withdrawal_deletes_jobs_and_results_postgresql(
    server, running_worker, pg_url, shared_data
) -> None:
    with server.client() as client:
        check_withdrawal(client, pg_url, shared_data)


@pytest.fixture(scope="module")
def sqlite_service(service_env: dict, work_dir: Path, logs: Path) -> Iterator[tuple[Server, str]]:
    """The same API and worker commands on a SQLite database (the embedded default's)."""
    url = migrated_sqlite(work_dir / "withdrawal.sqlite")
    env = {
        **service_env,
        "REACHLAB_DATABASE_URL": url,
        "REACHLAB_QUEUE": f"{service_env['REACHLAB_QUEUE']}-sqlite",
        "REACHLAB_BROKER_URL": f"redis://127.0.0.1:6379/{REDIS_DB}",
    }
    server = Server(env, logs / "api-sqlite.log")
    worker = Worker(env, logs / "worker-sqlite.log", f"sqlite-{os.getpid()}")
    try:
        start_together(server, worker)
        yield server, url
    finally:
        worker.stop()
        server.stop()


@pytest.mark.slow
def test_withdrawal_deletes_jobs_and_results_sqlite(sqlite_service, shared_data) -> None:
    server, url = sqlite_service
    with server.client() as client:
        check_withdrawal(client, url, shared_data)


# --- what a made-up key costs, and how many one address may try -------------------------------


def test_a_made_up_key_costs_no_query(make_client, keyed_url, keys) -> None:
    """Each API process holds every key's hash (read at most every CACHE_SECONDS, or every
    MISS_RELOAD_S after an unknown secret, so that a key created a moment ago works): a flood
    of made-up keys is answered from memory, where each was a query before."""
    from sqlalchemy import event

    from backend.db import get_engine

    client = make_client(keyed_url, auth_failure_limit=1000)
    assert client.get("/subjects", headers=bearer(keys["read"])).status_code == 200  # loaded
    queries: list[str] = []

    def count(_conn, _cursor, statement, *_args) -> None:
        queries.append(statement)

    engine = get_engine()
    event.listen(engine, "before_cursor_execute", count)
    t0 = time.monotonic()
    try:
        for _ in range(200):
            r = client.get("/subjects", headers=bearer("rlk_" + secrets.token_urlsafe(32)))
            assert r.status_code == 401
    finally:
        event.remove(engine, "before_cursor_execute", count)
    elapsed = time.monotonic() - t0
    key_reads = [q for q in queries if "api_keys" in q]
    # one read of the keys per MISS_RELOAD_S at most, however long the 200 requests took
    assert len(key_reads) <= 1 + elapsed / MISS_RELOAD_S, (len(key_reads), elapsed)


def test_failed_authentications_from_one_address_are_limited(make_client, keyed_url, keys):
    client = make_client(keyed_url, auth_failure_limit=5, auth_failure_window=3)
    for _ in range(5):
        problem_ok(client.get("/subjects", headers=bearer("rlk_made-up")), 401)
    for who in ("rlk_made-up", keys["read"]):  # the address is blocked, whatever key it sends
        r = client.get("/subjects", headers=bearer(who))
        problem = problem_ok(r, 429)
        assert 1 <= int(r.headers["retry-after"]) <= 3 and "try again in" in problem["detail"]
    problem_ok(client.post("/session", headers=bearer(keys["read"])), 429)  # the login too
    assert client.get("/subjects").status_code == 401  # no key: no limit to apply
    time.sleep(3.1)  # the window ends: the address may try again
    assert client.get("/subjects", headers=bearer(keys["read"])).status_code == 200
    problem_ok(client.get("/subjects", headers=bearer("rlk_made-up")), 401)


def test_a_short_api_token_is_refused_at_start_up(service_env, logs) -> None:
    """REACHLAB_API_TOKEN=x was an admin key; now the API does not start, saying why, and
    without printing the token."""
    env = {**service_env, "REACHLAB_API_TOKEN": "short-token-x"}
    refused = Server(env, logs / "api-short-token.log")
    Proc.start(refused)  # not Server.start: that waits for /health
    try:
        assert refused.popen is not None
        refused.popen.wait(timeout=90)
        assert refused.popen.returncode != 0
        log = refused.log_text()
        assert "REACHLAB_API_TOKEN has 13 characters" in log and "at least 32" in log, log[-2000:]
        assert "short-token-x" not in log
    finally:
        refused.stop()
