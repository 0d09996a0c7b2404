"""The layers: `reachlab/` is pure science (no web, queue or database code), `worker/` loads no web
framework, and no module of reachlab, backend or worker takes part in an import cycle."""

from __future__ import annotations

import ast
import functools
import subprocess
import sys
from pathlib import Path

import reachlab

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("reachlab", "backend", "worker")
SERVICE_CODE = (
    "fastapi",
    "starlette",
    "sqlalchemy",
    "alembic",
    "celery",
    "kombu",
    "redis",
    "psycopg",
    "uvicorn",
    "backend",
    "worker",
)
WEB_CODE = ("fastapi", "starlette", "uvicorn")


@functools.cache
def modules() -> dict[str, tuple[ast.Module, bool]]:
    """Dotted name -> (parsed source, is a package) of every module of the three packages."""
    found = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            is_package = parts[-1] == "__init__"
            tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
            found[".".join(parts[:-1] if is_package else parts)] = (tree, is_package)
    return found


def _type_checking_only(node: ast.AST, parents: dict[ast.AST, ast.AST]) -> bool:
    while node in parents:
        node = parents[node]
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            return True
    return False


@functools.cache
def import_graph() -> dict[str, set[str]]:
    """Module -> the project modules it imports, wherever the import statement is (a function's
    lazy import runs too: it only hides a cycle until the function is called).  ``from a import
    b`` names module ``a.b`` when there is one, else ``a``; imports under ``TYPE_CHECKING`` never
    run and are left out."""
    mods = modules()

    def project_module(name: str) -> str | None:
        while name and name not in mods:
            name = name.rpartition(".")[0]
        return name or None

    graph: dict[str, set[str]] = {}
    for name, (tree, is_package) in mods.items():
        parents = {child: node for node in ast.walk(tree) for child in ast.iter_child_nodes(node)}
        targets: set[str | None] = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.Import | ast.ImportFrom) and _type_checking_only(node, parents):
                continue
            if isinstance(node, ast.Import):
                targets.update(project_module(alias.name) for alias in node.names)
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:  # relative: from the module's package, up level - 1
                    package = name if is_package else name.rpartition(".")[0]
                    for _ in range(node.level - 1):
                        package = package.rpartition(".")[0]
                    base = f"{package}.{base}" if base else package
                targets.update(project_module(f"{base}.{alias.name}") for alias in node.names)
        graph[name] = {t for t in targets if t and t != name}
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """A cycle (its modules, the first repeated at the end) or None: depth-first search with
    the three colours (white unseen, grey on the current path, black finished)."""
    state: dict[str, str] = {}
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = "grey"
        path.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == "grey":
                return [*path[path.index(nxt) :], nxt]
            if nxt not in state and (cycle := visit(nxt)):
                return cycle
        path.pop()
        state[node] = "black"
        return None

    for start in sorted(graph):
        if start not in state and (cycle := visit(start)):
            return cycle
    return None


def test_the_cycle_finder_finds_cycles() -> None:
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b", "c"}, "b": {"c"}, "c": set()}) is None
    # the graph sees lazy imports, relative ones, and ``from package import module``
    graph = import_graph()
    assert "reachlab.ocp.solver" in graph["reachlab.ocp"]
    assert "worker.sweeper" in graph["worker.celery_app"]  # inside a signal handler


def test_no_import_cycles() -> None:
    cycle = find_cycle(import_graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle or ())


def test_the_library_imports_no_service_code_directly() -> None:
    """No import statement of `reachlab/` names a web, queue or database package."""
    mods = modules()
    bad = []
    for name, (tree, _) in mods.items():
        if not name.startswith("reachlab"):
            continue
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and not node.level:
                names = [node.module or ""]
            bad += [f"{name}:{node.lineno} {n}" for n in names if n.split(".")[0] in SERVICE_CODE]
    assert not bad, bad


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


def test_the_library_imports_no_service_code() -> None:
    assert _loaded_by_importing("reachlab", SERVICE_CODE) == []
    assert reachlab.__version__


def test_the_worker_loads_no_web_framework() -> None:
    assert _loaded_by_importing("worker", WEB_CODE) == []
