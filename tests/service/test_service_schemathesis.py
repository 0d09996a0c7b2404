"""Schemathesis against /openapi.json of a running server (uvicorn, its own PostgreSQL database
and the filesystem broker): at least 500 generated cases, every check, 0 failures.

PostgreSQL, not SQLite: it refuses what SQLite stores (NUL in text, NaN in JSON), so only there
does a value the schema lets through but the database cannot hold show up as a 500.  The
exceptions schemathesis.toml makes (input no schema can describe) are explained there."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

from tests.service.conftest import BIN, ROOT, Server, create_pg_database, drop_pg_database

pytestmark = [pytest.mark.service, pytest.mark.slow]

CONFIG = Path(__file__).with_name("schemathesis.toml")


def test_schemathesis_finds_nothing(work_dir: Path, logs: Path) -> None:
    folder = work_dir / "schemathesis"
    folder.mkdir()
    name, url = create_pg_database(migrated=True)
    env = {
        "PATH": str(BIN) + ":/usr/bin:/bin",
        "PYTHONPATH": str(ROOT),
        "REACHLAB_DATABASE_URL": url,
        "REACHLAB_BROKER_URL": "filesystem://",
        "REACHLAB_DATA_DIR": str(folder / "var"),
        "REACHLAB_MAX_UPLOAD_BYTES": str(2 * 1024 * 1024),
    }
    server = Server(env, logs / "schemathesis-api.log")
    try:
        server.start()
        done = subprocess.run(
            [
                str(BIN / "schemathesis"), "--config-file", str(CONFIG),
                "run", f"{server.url}/openapi.json",
                "--max-examples", "15",
                "--request-timeout", "30",
                "--no-color",
            ],
            capture_output=True, text=True, timeout=900, cwd=folder,
        )  # fmt: skip
    finally:
        server.stop()
        drop_pg_database(name)
    out = done.stdout + done.stderr
    (logs / "schemathesis.out").write_text(out)
    found = re.search(r"(\d+) generated, (.*)", out)
    assert found, out[-3000:]
    generated = int(found.group(1))
    assert done.returncode == 0, out[-6000:]
    assert found.group(2).strip() == f"{generated} passed", found.group(0)
    assert generated >= 500, found.group(0)
    assert "Internal Server Error" not in server.log_text()
