"""`reachlab/` is pure science: importing all of it pulls in no web, queue or database code."""

from __future__ import annotations

import subprocess
import sys

import reachlab

FORBIDDEN = (
    "fastapi",
    "starlette",
    "sqlalchemy",
    "alembic",
    "celery",
    "kombu",
    "redis",
    "backend",
    "worker",
)


def test_the_library_imports_no_service_code() -> None:
    code = (
        "import pkgutil, importlib, sys, reachlab\n"
        "for m in pkgutil.walk_packages(reachlab.__path__, 'reachlab.'):\n"
        "    if not m.name.endswith('__main__'): importlib.import_module(m.name)\n"
        f"bad = sorted(n for n in sys.modules if n.split('.')[0] in {FORBIDDEN!r})\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "", f"reachlab imported {out.stdout.strip()}"
    assert reachlab.__version__
