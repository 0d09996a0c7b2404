"""Deployment files, read (Docker cannot run here): docker-compose.yml and the Dockerfile agree
with the settings module and with the commands the other tests run; and README command 1
(scripts/serve.sh) really starts the embedded service, runs a job and stops on Ctrl-C."""

from __future__ import annotations

import contextlib
import os
import re
import signal
import subprocess
from pathlib import Path

import httpx
import pytest
import yaml

from backend.settings import Settings
from tests.service.conftest import COMPOSE, ROOT, free_port, wait_for

pytestmark = pytest.mark.service


@pytest.fixture(scope="module")
def compose() -> dict:
    return yaml.safe_load(COMPOSE.read_text())


def test_compose_services_and_order(compose: dict) -> None:
    services = compose["services"]
    assert {"api", "worker", "postgres", "redis", "migrate"} <= set(services)
    for name in ("postgres", "redis", "api", "worker"):
        assert services[name].get("healthcheck", {}).get("test"), f"{name} has no health check"
    assert services["migrate"]["command"] == ["alembic", "upgrade", "head"]
    api_deps = services["api"]["depends_on"]
    assert api_deps["migrate"]["condition"] == "service_completed_successfully"
    assert services["migrate"]["depends_on"]["postgres"]["condition"] == "service_healthy"
    assert services["worker"]["depends_on"]["migrate"]["condition"] == (
        "service_completed_successfully"
    )
    # Scalable: no fixed container name or host port on the worker, a per-container node name.
    worker = services["worker"]
    assert "container_name" not in worker and "ports" not in worker
    cmd = worker["command"]
    assert cmd[:4] == ["celery", "-A", "worker.celery_app", "worker"]
    assert "%h" in cmd[cmd.index("--hostname") + 1]
    assert services["api"]["command"][:2] == ["uvicorn", "backend.main:app"]
    assert "/health" in " ".join(services["api"]["healthcheck"]["test"])


def test_compose_scales_batch_and_interactive_workers_apart(compose: dict) -> None:
    """Two worker services, one per lane, with different node names (both scalable)."""
    services = compose["services"]
    lanes = {n: s.get("environment", {}).get("REACHLAB_WORKER_QUEUES") for n, s in services.items()}
    assert lanes["worker"] == "batch" and lanes["worker-interactive"] == "interactive"
    names = set()
    for name in ("worker", "worker-interactive"):
        svc = services[name]
        assert "container_name" not in svc and "ports" not in svc
        cmd = svc["command"]
        assert cmd[:4] == ["celery", "-A", "worker.celery_app", "worker"]
        node = cmd[cmd.index("--hostname") + 1]
        assert "%h" in node and node.split("@")[0] in " ".join(svc["healthcheck"]["test"])
        names.add(node)
        assert svc["depends_on"]["migrate"]["condition"] == "service_completed_successfully"
    assert len(names) == 2


def test_compose_environment_is_valid_settings(compose: dict) -> None:
    fields = set(Settings.model_fields)
    for name in ("api", "worker", "worker-interactive", "migrate"):
        env = compose["services"][name]["environment"]
        unknown = [k for k in env if not (k.startswith("REACHLAB_") and k[9:].lower() in fields)]
        assert not unknown, f"{name}: {unknown} are not settings"
        values = {k: v for k, v in env.items() if not str(v).startswith("${")}
        saved = dict(os.environ)
        try:
            os.environ.update({k: str(v) for k, v in values.items()})
            settings = Settings()  # validates types and the timeout ordering
        finally:
            os.environ.clear()
            os.environ.update(saved)
        assert settings.database_url.startswith("postgresql+psycopg://")
        assert settings.broker_url.startswith("redis://redis:")
        host = settings.database_url.split("@", 1)[1].split(":", 1)[0]
        assert host in compose["services"]
        pg = compose["services"]["postgres"]["environment"]
        assert f"{pg['POSTGRES_USER']}:{pg['POSTGRES_PASSWORD']}@" in settings.database_url
        assert settings.database_url.endswith("/" + pg["POSTGRES_DB"])
        assert settings.task_time_limit < settings.visibility_timeout < settings.stale_after


def test_dockerfile_has_what_the_commands_need() -> None:
    text = (ROOT / "Dockerfile").read_text()
    for path in ("reachlab", "backend", "worker", "migrations", "alembic.ini", "frontend"):
        assert re.search(rf"^COPY {re.escape(path)}\b", text, re.M), path
    assert re.search(r"pip install -c requirements.lock .*\[service\]", text)  # exact versions
    assert re.search(r"^COPY .*requirements.lock", text, re.M)
    assert "curl" in text  # the api health check uses it


@pytest.mark.slow
def test_serve_sh_embedded(tmp_path: Path) -> None:
    """README command 1 on a fresh data folder: SQLite + filesystem broker, no servers."""
    from reachlab.costs import COST_NAMES

    port = free_port()
    env = {
        k: v for k, v in os.environ.items() if not k.startswith("REACHLAB_") and k != "VIRTUAL_ENV"
    }
    env.update({"REACHLAB_DATA_DIR": str(tmp_path / "var"), "REACHLAB_PORT": str(port)})
    # A one-subject demo study on the batch worker while the interactive worker runs our job.
    env.update({"REACHLAB_DEMO_SUBJECTS": "1", "REACHLAB_DEMO_TRIALS": "2"})
    log = tmp_path / "serve.log"
    with open(log, "wb") as out:
        proc = subprocess.Popen(
            ["bash", "scripts/serve.sh"],
            cwd=ROOT,
            env=env,
            stdout=out,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            preexec_fn=_terminal_signals,
        )
    url = f"http://127.0.0.1:{port}/"
    try:
        wait_for(
            lambda: url in log.read_text() or proc.poll() is not None,
            300,
            "serve.sh to print the URL",
        )
        assert proc.poll() is None, log.read_text()[-3000:]
        children = _serve_pids(tmp_path / "var" / "serve.pids")
        assert len(children) == 3  # the batch and the interactive worker, the API
        with httpx.Client(base_url=url, timeout=30) as client:
            health = client.get("/health").json()
            assert health == {"status": "ok", "database": "ok", "broker": "ok"}
            assert "<html" in client.get("/").text.lower()
            assert client.get("/static/plotly.min.js").status_code == 200
            listing = client.get("/subjects").json()
            subjects, trials = listing["total"], client.get("/trials").json()["total"]
            assert subjects >= 1 and trials >= 10  # the synthetic study: 5 postures x 2 trials
            by_source: dict[str, list[dict]] = {}
            for s in listing["items"]:
                by_source.setdefault(s["attributes"].get("source"), []).append(s)
            # The demo's metadata is in attributes, the notes are plain text.
            (synthetic,) = by_source["reachlab synth"]
            mix = synthetic["attributes"]["generating_mix"]
            assert set(mix) == {"weights", "atypical"} and mix["weights"]
            assert set(mix["weights"]) <= set(COST_NAMES)
            assert "generating" not in (synthetic["notes"] or "")
            if (ROOT.parent / "shared" / "data" / "ue_adl").is_dir():
                assert subjects >= 3 and trials >= 20  # and two UE-ADL participants
                real = {s["name"]: s["attributes"] for s in by_source["UE-ADL"]}
                assert set(real) == {"ADL001", "ADL002"}
                assert real["ADL001"]["sex"] in ("F", "M")
                assert isinstance(real["ADL001"]["age_years"], int | float)
            studies = wait_for(
                lambda: client.get("/jobs", params={"kind": "study"}).json()["items"] or None,
                60,
                "the demo study job",
            )
            assert studies[0]["status"] in ("queued", "running", "succeeded")
            job = client.post(
                "/jobs", json={"kind": "simulate", "params": {"models": ["angle_jerk"]}}
            ).json()

            def done() -> dict | None:
                j = client.get(f"/jobs/{job['id']}").json()
                return j if j["status"] in ("succeeded", "failed") else None

            finished = wait_for(done, 120, "the job on the embedded worker", every=0.3)
            assert finished["status"] == "succeeded", finished
            assert finished["worker"].startswith("local-interactive@"), finished
        assert (tmp_path / "var" / "reachlab.sqlite").exists()
        assert list((tmp_path / "var" / "broker").iterdir())
    finally:
        # However the test ends: Ctrl-C, then SIGKILL of every process group still there,
        # serve.sh's and the API's and workers' (each in its own session, named in serve.pids).
        stopped = _ctrl_c(proc, timeout=120)
        groups = [proc.pid, *_serve_pids(tmp_path / "var" / "serve.pids")]
        # what was still there, for the message (a loaded CI run once saw serve.sh not stop)
        still = "" if stopped else subprocess.run(
            ["ps", "-o", "pid,pgid,stat,wchan:20,etime,args", "-g", ",".join(map(str, groups))],
            capture_output=True, text=True,
        ).stdout  # fmt: skip
        with contextlib.suppress(AssertionError):
            wait_for(lambda: not any(map(_group_alive, groups)), 30, "serve.sh's processes")
        leftovers = [pid for pid in groups if _group_alive(pid)]
        for pid in leftovers:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(pid, signal.SIGKILL)
    assert stopped, (
        f"serve.sh did not stop within 120 s of Ctrl-C:\n{still}\n{log.read_text()[-3000:]}"
    )
    assert "reachlab stopped" in log.read_text()
    assert not leftovers, "serve.sh, the API or a worker survived Ctrl-C"
    assert not _listening(port)


def _terminal_signals() -> None:
    """Ctrl-C and Ctrl-\\ as a terminal delivers them.  A test run started in the background
    (``nohup .ci/run &``) ignores SIGINT and SIGQUIT, its children inherit that, and a shell
    cannot trap a signal ignored when it started: serve.sh then slept through the Ctrl-C."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGQUIT, signal.SIG_DFL)


def _ctrl_c(proc: subprocess.Popen, timeout: float) -> bool:
    """Ctrl-C to serve.sh's (foreground) group; whether it exited within ``timeout`` s."""
    if proc.poll() is None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGINT)
    try:
        proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        return False
    return True


def _serve_pids(path: Path) -> list[int]:
    try:
        return [int(p) for p in path.read_text().split()]
    except (OSError, ValueError):
        return []


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    return True


def _listening(port: int) -> bool:
    try:
        httpx.get(f"http://127.0.0.1:{port}/health", timeout=1)
    except httpx.HTTPError:
        return False
    return True
