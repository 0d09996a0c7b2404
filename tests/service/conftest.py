"""Real parts for the service tests: a fresh PostgreSQL database per session, Redis (its own
database number and queue name per session), a uvicorn server and Celery worker processes.

The worker and migration commands are taken from docker-compose.yml, so the commands the
deployment runs are the ones tested here.  Every process started here runs in its own process
group and is ended (with its children) at teardown, also when a test fails.
"""

from __future__ import annotations

import contextlib
import os
import re
import secrets
import shutil
import signal
import subprocess
import sys
import tempfile
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import httpx
import psycopg
import pytest
import yaml

from tests.processes import free_port, redis_ping, stop_group, wait_for

# pytest imports this file as "conftest", the test modules as "tests.service.conftest": one
# module, so that its session state (the migrated template database) exists once and is dropped
sys.modules.setdefault("tests.service.conftest", sys.modules[__name__])

__all__ = ["free_port", "redis_ping", "wait_for"]  # imported from here by the test modules

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
COMPOSE = ROOT / "docker-compose.yml"
PG_ADMIN = "postgresql://postgres@127.0.0.1:5432/postgres"
REDIS_DB = 5 + os.getpid() % 6  # 5..10: the browser tests use 13
# Short reliability chain for the tests (the ordering the settings enforce still holds).
TEST_TIMEOUTS = {
    "REACHLAB_TASK_TIME_LIMIT": "40",
    "REACHLAB_VISIBILITY_TIMEOUT": "44",
    "REACHLAB_STALE_AFTER": "48",
    "REACHLAB_SWEEP_INTERVAL": "1",
}
UPLOAD_LIMIT = 3 * 1024 * 1024


def ensure_redis() -> None:
    """Start Redis again with the project's own command (scripts/services.sh) if it is down."""
    if not redis_ping():
        subprocess.run(["bash", str(ROOT / "scripts" / "services.sh")], check=False, timeout=120)
    assert redis_ping(), "Redis could not be restarted with scripts/services.sh"


def compose_command(service: str) -> list[str]:
    spec = yaml.safe_load(COMPOSE.read_text())["services"][service]["command"]
    return list(spec) if isinstance(spec, list) else spec.split()


class Proc:
    """A child process in its own process group, output to a log file."""

    def __init__(self, args: list[str], env: dict[str, str], log: Path) -> None:
        self.args, self.env, self.log = args, env, log
        self.popen: subprocess.Popen | None = None

    def start(self) -> Proc:
        out = open(self.log, "ab")  # noqa: SIM115 - kept open for the child's lifetime
        self.popen = subprocess.Popen(
            self.args, cwd=ROOT, env=self.env, stdout=out, stderr=subprocess.STDOUT,
            start_new_session=True,
        )  # fmt: skip
        out.close()
        return self

    @property
    def pid(self) -> int:
        assert self.popen is not None
        return self.popen.pid

    def alive(self) -> bool:
        return self.popen is not None and self.popen.poll() is None

    def children(self) -> list[int]:
        out = []
        for stat in Path("/proc").glob("[0-9]*/stat"):
            try:
                fields = stat.read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == self.pid:
                out.append(int(stat.parent.name))
        return out

    def log_text(self) -> str:
        return self.log.read_text(errors="replace") if self.log.exists() else ""

    def kill9(self) -> None:
        """kill -9 of the whole group (the Celery main process and its pool)."""
        if self.popen is None:
            return
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.pid, signal.SIGKILL)
        self.popen.wait(timeout=10)

    def stop(self) -> None:
        if self.popen is not None:
            stop_group(self.popen)


class Worker(Proc):
    """A Celery worker started with docker-compose.yml's worker command."""

    def __init__(self, env: dict[str, str], log: Path, name: str) -> None:
        args = compose_command("worker")
        args[0] = str(BIN / args[0])
        # The node name must be unique per worker (the compose file uses the container's).
        i = args.index("--hostname")
        args[i + 1] = f"{name}@%h"
        super().__init__(args, env, log)
        self.name = name

    def start(self) -> Worker:
        offset = len(self.log_text())
        super().start()
        wait_for(
            lambda: " ready." in self.log_text()[offset:] or not self.alive(),
            90,
            f"worker {self.name} to be ready",
        )
        assert self.alive(), f"worker {self.name} died at start-up:\n{self.log_text()[-3000:]}"
        return self


class Server(Proc):
    def __init__(self, env: dict[str, str], log: Path) -> None:
        self.port = free_port()
        args = compose_command("api")
        args[0] = str(BIN / args[0])
        args[args.index("--host") + 1] = "127.0.0.1"
        args[args.index("--port") + 1] = str(self.port)
        if "--workers" in args:  # one process: the crowd tests count its database turns
            del args[args.index("--workers") : args.index("--workers") + 2]
        super().__init__(args, env, log)
        self.url = f"http://127.0.0.1:{self.port}"

    def start(self) -> Server:
        super().start()

        def up() -> bool:
            if not self.alive():
                raise AssertionError(f"server died at start-up:\n{self.log_text()[-3000:]}")
            try:
                return httpx.get(self.url + "/health", timeout=2).status_code == 200
            except httpx.HTTPError:
                return False

        wait_for(up, 90, "the API server")
        return self

    def client(self) -> httpx.Client:
        return httpx.Client(base_url=self.url, timeout=60)


def start_together(*procs: Proc) -> None:
    """Start processes side by side (each waits for its own import time, not the others')."""
    with ThreadPoolExecutor(len(procs)) as pool:
        for started in [pool.submit(p.start) for p in procs]:
            started.result()


# --- databases ------------------------------------------------------------------------------


def _pg_url(name: str) -> str:
    return f"postgresql+psycopg://postgres@127.0.0.1:5432/{name}"


# One database per test session migrated with the deployment's command; the fresh databases the
# tests ask for "at head" are copies of it (CREATE DATABASE ... TEMPLATE takes milliseconds, a
# migration process seconds).  tests/service/test_service_migrations.py migrates from scratch.
_template: list[str] = []


def _head_template() -> str:
    if not _template:
        name = f"reachlab_tpl{os.getpid()}_{secrets.token_hex(3)}"
        with psycopg.connect(PG_ADMIN, autocommit=True) as conn:
            conn.execute(f'CREATE DATABASE "{name}"')
        migrate(_pg_url(name))
        _template.append(name)
    return _template[0]


def drop_head_template() -> None:
    while _template:
        with psycopg.connect(PG_ADMIN, autocommit=True) as conn:
            conn.execute(f'DROP DATABASE IF EXISTS "{_template.pop()}" WITH (FORCE)')


def create_pg_database(*, migrated: bool = False) -> tuple[str, str]:
    """A new empty database, or (``migrated``) one at the head revision."""
    name = f"reachlab_t{os.getpid()}_{secrets.token_hex(3)}"
    template = f' TEMPLATE "{_head_template()}"' if migrated else ""
    with psycopg.connect(PG_ADMIN, autocommit=True) as conn:
        conn.execute(f'CREATE DATABASE "{name}"{template}')
    return name, _pg_url(name)


_sqlite_template: list[Path] = []


def migrated_sqlite(path: Path) -> str:
    """A SQLite database file at the head revision (a copy of one migrated per session)."""
    if not _sqlite_template:
        folder = Path(tempfile.mkdtemp(prefix="reachlab-sqlite-head-"))
        migrate(f"sqlite:///{folder / 'head.sqlite'}")
        _sqlite_template.append(folder / "head.sqlite")
    shutil.copyfile(_sqlite_template[0], path)
    return f"sqlite:///{path}"


def drop_pg_database(name: str) -> None:
    from backend import db

    for key in [k for k in db._engines if k[1].endswith("/" + name)]:
        db._engines.pop(key).dispose()
    with psycopg.connect(PG_ADMIN, autocommit=True) as conn:
        conn.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')


def migrate(url: str, env: dict[str, str] | None = None) -> None:
    """docker-compose.yml's migrate command, run as a process against ``url``."""
    args = compose_command("migrate")
    args[0] = str(BIN / args[0])
    run_env = {**(env or os.environ), "REACHLAB_DATABASE_URL": url}
    done = subprocess.run(args, cwd=ROOT, env=run_env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-3000:]


@contextlib.contextmanager
def migrated_pg_database() -> Iterator[str]:
    """A fresh PostgreSQL database at the head revision, dropped afterwards."""
    name, url = create_pg_database(migrated=True)
    try:
        yield url
    finally:
        drop_pg_database(name)


@pytest.fixture(scope="session", autouse=True)
def _head_templates() -> Iterator[None]:
    yield
    drop_head_template()
    while _sqlite_template:
        shutil.rmtree(_sqlite_template.pop().parent, ignore_errors=True)


@pytest.fixture(scope="session")
def pg_url() -> Iterator[str]:
    with migrated_pg_database() as url:
        yield url


@pytest.fixture(scope="session")
def work_dir() -> Iterator[Path]:
    # Not pytest's tmp_path_factory: other test sessions on this machine rotate those folders
    # away while a long session still uses them.
    path = Path(tempfile.mkdtemp(prefix="reachlab-service-"))
    try:
        yield path
    finally:
        shutil.rmtree(path, ignore_errors=True)


@pytest.fixture(scope="session")
def sqlite_url(work_dir: Path) -> str:
    return migrated_sqlite(work_dir / "reachlab.sqlite")


# --- in-process app (API tests; no broker involved) ------------------------------------------


@pytest.fixture
def make_client(tmp_path: Path) -> Iterator[Callable[..., Any]]:
    """``make_client(url, **settings)``: a TestClient on a fresh app with those settings."""
    from fastapi.testclient import TestClient

    from backend.settings import get_settings

    saved = {k: v for k, v in os.environ.items() if k.startswith("REACHLAB_")}
    clients: list[TestClient] = []

    def make(url: str, **settings: Any) -> TestClient:
        from backend.main import create_app

        for key in [k for k in os.environ if k.startswith("REACHLAB_")]:
            del os.environ[key]
        os.environ.update(
            {
                "REACHLAB_DATABASE_URL": url,
                "REACHLAB_DATA_DIR": str(tmp_path / "var"),
                "REACHLAB_MAX_UPLOAD_BYTES": str(UPLOAD_LIMIT),
                **{f"REACHLAB_{k.upper()}": str(v) for k, v in settings.items()},
            }
        )
        get_settings.cache_clear()
        client = TestClient(create_app(), raise_server_exceptions=False)
        clients.append(client)
        return client

    yield make
    for client in clients:
        client.close()
    for key in [k for k in os.environ if k.startswith("REACHLAB_")]:
        del os.environ[key]
    os.environ.update(saved)
    get_settings.cache_clear()


# --- real processes: API server + Celery worker on PostgreSQL and Redis --------------------


@pytest.fixture(scope="session")
def service_env(pg_url: str, work_dir: Path) -> Iterator[dict]:
    if not redis_ping():
        pytest.fail("Redis is not running on 127.0.0.1:6379 (scripts/services.sh starts it)")
    queue = f"reachlab-test-{os.getpid()}-{secrets.token_hex(2)}"
    env = {k: v for k, v in os.environ.items() if not k.startswith("REACHLAB_")}
    env.update(
        {
            "REACHLAB_DATABASE_URL": pg_url,
            "REACHLAB_BROKER_URL": f"redis://127.0.0.1:6379/{REDIS_DB}",
            "REACHLAB_QUEUE": queue,
            "REACHLAB_DATA_DIR": str(work_dir / "var"),
            "REACHLAB_MAX_UPLOAD_BYTES": str(UPLOAD_LIMIT),
            "PYTHONPATH": str(ROOT),
            **TEST_TIMEOUTS,
        }
    )
    yield env
    if redis_ping():  # leave nothing of ours in Redis
        import redis

        client = redis.Redis(host="127.0.0.1", port=6379, db=REDIS_DB)
        client.delete(queue, f"{queue}.interactive", f"{queue}.batch")
        client.close()


@pytest.fixture(scope="session")
def logs() -> Path:
    """Process logs, kept after the run for a look when a test fails."""
    path = ROOT / "test-artifacts" / "service-logs"
    shutil.rmtree(path, ignore_errors=True)
    path.mkdir(parents=True)
    return path


@pytest.fixture(scope="session")
def server(service_env: dict, logs: Path) -> Iterator[Server]:
    srv = Server(service_env, logs / "api.log")
    try:
        yield srv.start()
    finally:
        srv.stop()


@pytest.fixture(scope="session")
def worker_factory(service_env: dict, logs: Path) -> Iterator[Callable[[str], Worker]]:
    started: list[Worker] = []

    def make(name: str) -> Worker:
        w = Worker(service_env, logs / f"{name}.log", f"{name}-{os.getpid()}")
        started.append(w)
        return w

    try:
        yield make
    finally:
        for w in started:
            w.stop()
        ensure_redis()


@pytest.fixture(scope="session")
def worker(worker_factory: Callable[[str], Worker]) -> Worker:
    """The session's worker; tests that kill it start it again (same node name)."""
    return worker_factory("w1").start()


@pytest.fixture
def running_worker(worker: Worker) -> Worker:
    if not worker.alive():
        worker.start()
    return worker


# --- a broker of the test's own ---------------------------------------------------------------


class Broker(Proc):
    """A redis-server of the test's own: no disk, one port."""

    def __init__(self, port: int, log: Path) -> None:
        server = shutil.which("redis-server") or "redis-server"
        args = [server, "--port", str(port), "--bind", "127.0.0.1", "--save", "",
                "--appendonly", "no"]  # fmt: skip
        super().__init__(args, {}, log)
        self.port = port

    def answers(self) -> bool:
        import redis

        client = redis.Redis(host="127.0.0.1", port=self.port, socket_connect_timeout=1)
        try:
            return bool(client.ping())
        except redis.RedisError:
            return False
        finally:
            client.close()

    def start(self) -> Broker:
        super().start()
        wait_for(self.answers, 60, f"redis-server on port {self.port}")
        return self

    def stop(self) -> None:
        super().stop()
        assert not self.answers()


@pytest.fixture
def own_broker(service_env: dict, logs: Path) -> Iterator[tuple[Broker, dict]]:
    """A redis-server on a free port, and the service environment pointing at it: a test may
    stop and start it (the machine's Redis, which others use, is never touched)."""
    if shutil.which("redis-server") is None:
        pytest.skip("redis-server is not installed")
    broker = Broker(free_port(), logs / "own-redis.log")
    env = {**service_env, "REACHLAB_BROKER_URL": f"redis://127.0.0.1:{broker.port}/0"}
    try:
        yield broker.start(), env
    finally:
        broker.stop()


# --- helpers used by the tests -----------------------------------------------------------


def poll_job(client: httpx.Client, job_id: int, timeout: float = 120) -> dict:
    def done() -> dict | None:
        job = client.get(f"/jobs/{job_id}").json()
        return job if job["status"] in ("succeeded", "failed", "cancelled") else None

    return wait_for(done, timeout, f"job {job_id} to finish", every=0.3)


def db_rows(url: str, sql: str, **params: Any) -> list[tuple]:
    from sqlalchemy import create_engine, text

    engine = create_engine(url)
    try:
        with engine.connect() as conn:
            return [tuple(r) for r in conn.execute(text(sql), params)]
    finally:
        engine.dispose()


def ue_adl_subject(shared: Path, name: str = "ADL001") -> dict:
    import csv

    with open(shared / "ue_adl" / "subjects.csv", newline="") as fh:
        row = next(r for r in csv.DictReader(fh) if r["participant"] == name)
    return {"name": name, "mass": float(row["mass_kg"]), "height": float(row["height_m"])}


def ue_adl_files(shared: Path, name: str = "ADL001", n: int = 1) -> dict:
    folder = shared / "ue_adl" / name
    return {
        "trials": [folder / f"{name}FR{i}.csv" for i in range(1, n + 1)],
        "static": folder / f"{name}_static.csv",
    }


def problem_ok(resp: httpx.Response, status: int | None = None) -> dict:
    assert 400 <= resp.status_code < 500, (resp.status_code, resp.text[:500])
    if status is not None:
        assert resp.status_code == status, (resp.status_code, resp.text[:500])
    assert resp.headers["content-type"].startswith("application/problem+json"), resp.headers
    body = resp.json()
    assert body["status"] == resp.status_code
    assert body["title"] and body["type"]
    assert re.match(r"^/", body["instance"])
    return body
