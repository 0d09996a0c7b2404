"""A real reachlab service (fresh SQLite database, uvicorn, a Celery worker on Redis) and a
headless Debian chromium driven by Playwright, for the dashboard's browser tests."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import httpx
import pytest

from tests.processes import free_port, redis_ping, stop_group, wait_for

# pytest imports this file as "conftest", the test modules as "tests.browser.conftest": one
# module, so that its session state (the migrated template database) exists once and is dropped
sys.modules.setdefault("tests.browser.conftest", sys.modules[__name__])

ROOT = Path(__file__).resolve().parents[2]
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
REDIS_DB = 13  # the browser tests' own Redis database: other test folders use other numbers
ARTIFACTS = ROOT / "test-artifacts" / "screenshots"


def _flush_redis_db() -> None:
    """Empty the browser tests' own Redis database (messages left by a killed worker)."""
    import redis

    redis.Redis(host="127.0.0.1", port=6379, db=REDIS_DB).flushdb()


@dataclass
class Service:
    url: str
    env: dict[str, str]
    logs: Path
    procs: list[subprocess.Popen] = field(default_factory=list)

    def client(self) -> httpx.Client:
        return httpx.Client(base_url=self.url, timeout=30)


@contextmanager
def run_service(
    tmp: Path, extra_env: dict[str, str] | None = None, worker: bool = True
) -> Iterator[Service]:
    """uvicorn (and a Celery worker) on a fresh SQLite database under ``tmp``."""
    for module in ("backend/main.py", "worker/celery_app.py"):
        if not (ROOT / module).exists():
            pytest.fail(f"{module} is missing: the browser tests need the real service")
    if not redis_ping():
        pytest.fail("Redis is not running on 127.0.0.1:6379 (scripts/services.sh starts it)")
    if worker:
        _flush_redis_db()
    port = free_port()
    env = {
        **os.environ,
        "REACHLAB_DATABASE_URL": f"sqlite:///{tmp / 'reachlab.sqlite'}",
        "REACHLAB_BROKER_URL": f"redis://127.0.0.1:6379/{REDIS_DB}",
        "REACHLAB_DATA_DIR": str(tmp),
        # a queue of this session alone: no other run's worker can take its tasks
        "REACHLAB_QUEUE": f"browser-{uuid.uuid4().hex[:8]}",
        "PYTHONUNBUFFERED": "1",
    }
    env.pop("REACHLAB_API_TOKEN", None)
    env.update(extra_env or {})
    bin_dir = Path(sys.executable).parent
    subprocess.run(
        [str(bin_dir / "alembic"), "upgrade", "head"],
        cwd=ROOT,
        env=env,
        check=True,
        capture_output=True,
    )
    logs = tmp / "logs"
    logs.mkdir()
    svc = Service(url=f"http://127.0.0.1:{port}", env=env, logs=logs)
    commands = {
        "uvicorn": [
            str(bin_dir / "uvicorn"),
            "backend.main:app",
            "--host",
            "127.0.0.1",
            "--port",
            str(port),
            "--log-level",
            "warning",
        ],
        "worker": [
            str(bin_dir / "celery"),
            "-A",
            "worker.celery_app:app",
            "worker",
            "--loglevel",
            "INFO",
            "--concurrency",
            "2",
            "--without-gossip",
            "--without-mingle",
            "--without-heartbeat",
            "-n",
            f"browser-{port}@%h",
        ],
    }
    if not worker:
        del commands["worker"]
    try:
        for name, cmd in commands.items():
            out = open(logs / f"{name}.log", "wb")  # noqa: SIM115 (closed with the process)
            svc.procs.append(
                subprocess.Popen(
                    cmd,
                    cwd=ROOT,
                    env=env,
                    stdout=out,
                    stderr=subprocess.STDOUT,
                    start_new_session=True,
                )
            )

        def healthy() -> bool:
            try:
                if httpx.get(f"{svc.url}/health", timeout=2).status_code == 200:
                    return True
            except httpx.HTTPError:
                pass
            for p in svc.procs:
                if p.poll() is not None:
                    pytest.fail(f"{p.args[0]} exited: {_tail(logs)}")
            return False

        try:
            wait_for(healthy, 60, "the service to become healthy", every=0.3)
        except AssertionError as e:
            pytest.fail(f"{e}: {_tail(logs)}")
        yield svc
    finally:
        for name, p in zip(commands, svc.procs, strict=False):
            # the worker's cold shutdown (SIGQUIT) does not wait for a running solve
            stop_group(p, signal.SIGQUIT if name == "worker" else signal.SIGTERM)
        if worker:
            _flush_redis_db()
        suffix = "" if worker else f"-{tmp.name}"
        shutil.copytree(logs, ARTIFACTS.parent / f"service-logs{suffix}", dirs_exist_ok=True)


@pytest.fixture(scope="session")
def service(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Service]:
    with run_service(tmp_path_factory.mktemp("service")) as svc:
        yield svc


def _tail(logs: Path) -> str:
    return " | ".join(
        f"{f.name}: {f.read_text(errors='replace')[-1500:]}" for f in logs.glob("*.log")
    )


@pytest.fixture(scope="session")
def browser() -> Iterator[object]:
    if not Path(CHROMIUM).exists():
        pytest.fail(f"{CHROMIUM} is missing (scripts/services.sh installs Debian's chromium)")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
        yield b
        b.close()


@dataclass
class Console:
    errors: list[str] = field(default_factory=list)
    # 4xx answers the test provokes on purpose (a bad upload) are logged by chromium too
    allowed: list[str] = field(default_factory=list)

    def unexpected(self) -> list[str]:
        return [e for e in self.errors if not any(a in e for a in self.allowed)]


@pytest.fixture
def page(browser, service: Service) -> Iterator[tuple[object, Console]]:
    ctx = browser.new_context(viewport={"width": 1400, "height": 900}, base_url=service.url)
    pg = ctx.new_page()
    pg.set_default_timeout(20_000)
    console = Console()
    pg.on("console", lambda m: console.errors.append(m.text) if m.type == "error" else None)
    pg.on("pageerror", lambda e: console.errors.append(f"pageerror: {e}"))
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    yield pg, console
    ctx.close()
