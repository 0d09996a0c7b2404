"""Schemathesis against /openapi.json of a running server (uvicorn, its own SQLite database and
filesystem broker): at least 500 generated cases, no 5xx, no response outside the schema."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

from tests.service.conftest import BIN, ROOT, Server, migrate

pytestmark = [pytest.mark.service, pytest.mark.slow]

CHECKS = (
    "not_a_server_error",
    "status_code_conformance",
    "content_type_conformance",
    "response_schema_conformance",
    "response_headers_conformance",
    "negative_data_rejection",
)


def test_schemathesis_finds_nothing(work_dir: Path, logs: Path) -> None:
    folder = work_dir / "schemathesis"
    folder.mkdir()
    url = f"sqlite:///{folder / 'db.sqlite'}"
    migrate(url)
    env = {
        "PATH": str(BIN) + ":/usr/bin:/bin",
        "PYTHONPATH": str(ROOT),
        "REACHLAB_DATABASE_URL": url,
        "REACHLAB_BROKER_URL": "filesystem://",
        "REACHLAB_DATA_DIR": str(folder / "var"),
        "REACHLAB_MAX_UPLOAD_BYTES": str(2 * 1024 * 1024),
    }
    server = Server(env, logs / "schemathesis-api.log").start()
    try:
        done = subprocess.run(
            [
                str(BIN / "schemathesis"), "run", f"{server.url}/openapi.json",
                "--checks", ",".join(CHECKS),
                "--max-examples", "15",
                "--request-timeout", "30",
                "--no-color",
            ],
            capture_output=True, text=True, timeout=400, cwd=folder,
        )  # fmt: skip
    finally:
        server.stop()
    out = done.stdout + done.stderr
    (logs / "schemathesis.out").write_text(out)
    found = re.search(r"(\d+) generated, (.*)", out)
    assert found, out[-3000:]
    generated = int(found.group(1))
    assert done.returncode == 0, out[-6000:]
    assert found.group(2).strip() == f"{generated} passed", found.group(0)
    assert generated >= 500, found.group(0)
    assert "Internal Server Error" not in server.log_text()
