"""The layers and the module sizes.

The import rules are import-linter contracts in ``pyproject.toml`` (``[tool.importlinter]``:
the science library imports no service, queue, database or HTTP code; workers and the client sit
above the API, the API above the library; no import cycle between the modules of a package).
What a fresh interpreter loads is checked here too: a library module may import nothing
forbidden itself and still pull it in through a third-party package.
"""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LINT_IMPORTS = Path(sys.executable).with_name("lint-imports")
SERVICE_CODE = (
    "fastapi", "starlette", "uvicorn", "sqlalchemy", "alembic", "psycopg", "celery", "kombu",
    "redis", "httpx", "pydantic_settings", "backend", "worker", "reachlab_client",
)  # fmt: skip
WEB_CODE = ("fastapi", "starlette", "uvicorn")

MAX_LINES = 450
# Modules over MAX_LINES for now, each with its reason (remove an entry once it is split).
OVERSIZE_FOLDERS: dict[str, str] = {}
OVERSIZE = {
    "reachlab/ioc/inner.py": "the inner loop is being reworked with reachlab/ioc/measured.py",
    "reachlab/paper.py": "not split yet (population draw, Fig. 9 metrics, claims table)",
    "reachlab/study.py": "not split yet (per-subject pipeline, recovery checks, study I/O)",
}


def _lint_imports(config: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(LINT_IMPORTS), "--config", str(config), "--no-cache"],
        capture_output=True, text=True, timeout=120, cwd=ROOT,
    )  # fmt: skip


def test_the_import_contracts_hold(tmp_path) -> None:
    out = _lint_imports(ROOT / "pyproject.toml")
    assert out.returncode == 0, out.stdout + out.stderr
    assert " 0 broken" in out.stdout
    # a negative control: the same linter, one contract the code breaks (reachlab uses numpy)
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]
    broken = tmp_path / "broken.toml"
    roots = ", ".join(f'"{r}"' for r in config["root_packages"])
    broken.write_text(
        f"[tool.importlinter]\nroot_packages = [{roots}]\ninclude_external_packages = true\n"
        '[[tool.importlinter.contracts]]\nname = "no numpy"\ntype = "forbidden"\n'
        'source_modules = ["reachlab"]\nforbidden_modules = ["numpy"]\n'
    )
    out = _lint_imports(broken)
    assert out.returncode != 0 and "BROKEN" in out.stdout, out.stdout


def _loaded_by_importing(package: str, forbidden: tuple[str, ...]) -> list[str]:
    """The forbidden packages in sys.modules after importing every module of ``package`` in a
    fresh interpreter (what they pull in, transitively)."""
    code = (
        f"import pkgutil, importlib, sys, {package}\n"
        f"for m in pkgutil.walk_packages({package}.__path__, '{package}.'):\n"
        "    if not m.name.endswith('__main__'): importlib.import_module(m.name)\n"
        f"bad = sorted(n for n in sys.modules if n.split('.')[0] in {forbidden!r})\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=ROOT
    )
    assert out.returncode == 0, out.stderr
    return [n for n in out.stdout.strip().split(",") if n]


def test_the_library_loads_no_service_or_http_package() -> None:
    assert _loaded_by_importing("reachlab", SERVICE_CODE) == []


def test_the_worker_loads_no_web_framework() -> None:
    assert _loaded_by_importing("worker", WEB_CODE) == []


def test_reachlab_remote_without_httpx_says_what_to_install() -> None:
    # httpx made unimportable (a None entry in sys.modules): the library's own install
    code = (
        "import sys; sys.modules['httpx'] = None\n"
        "from reachlab.cli import main\n"
        "sys.exit(main(['remote', 'fetch', '1', '--out', 'x']))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, cwd=ROOT
    )
    assert out.returncode == 2, out.stderr
    assert "reachlab[client]" in out.stderr and "Traceback" not in out.stderr


def test_every_module_is_at_most_450_lines() -> None:
    sizes = {
        str(p.relative_to(ROOT)): len(p.read_text(encoding="utf-8").splitlines())
        for package in ("reachlab", "reachlab_client", "backend", "worker")
        for p in (ROOT / package).rglob("*.py")
    }
    over = {
        path: n
        for path, n in sizes.items()
        if n > MAX_LINES and path not in OVERSIZE and not path.startswith(tuple(OVERSIZE_FOLDERS))
    }
    assert not over, f"modules over {MAX_LINES} lines (split them by topic): {over}"
    # an exception that no longer applies is removed, so the list says what is left
    stale = [path for path in OVERSIZE if sizes.get(path, 0) <= MAX_LINES]
    assert not stale, f"no longer over {MAX_LINES} lines, remove from OVERSIZE: {stale}"
