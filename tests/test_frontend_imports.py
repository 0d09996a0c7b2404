"""The dashboard's ES modules import each other as a tree (no circle), and every name a module
imports is one its source exports: read from the files, as the browser resolves them."""

from __future__ import annotations

import re
from graphlib import CycleError, TopologicalSorter
from pathlib import Path

import pytest

FRONTEND = Path(__file__).resolve().parents[1] / "frontend"
IMPORT = re.compile(r'^import\s*(?:\{([^}]*)\}\s*from\s*)?"(\.[^"]+)";', re.MULTILINE)
EXPORT = re.compile(r"^export\s+(?:async\s+)?(?:function\*?|const|let|class)\s+(\w+)", re.MULTILINE)


def imports(path: Path) -> list[tuple[Path, list[str]]]:
    """(resolved module, imported names) for each relative import of ``path``."""
    found = []
    for names, target in IMPORT.findall(path.read_text(encoding="utf-8")):
        names = [n.split(" as ")[0].strip() for n in names.split(",") if n.strip()]
        found.append(((path.parent / target).resolve(), names))
    return found


def graph() -> dict[Path, set[Path]]:
    return {p.resolve(): {t for t, _ in imports(p)} for p in FRONTEND.rglob("*.js")}


def test_the_dashboard_modules_form_no_import_circle() -> None:
    g = graph()
    assert FRONTEND / "router.js" in g[FRONTEND / "app.js"]  # the parser sees the imports
    try:
        order = list(TopologicalSorter(g).static_order())
    except CycleError as exc:
        circle = " -> ".join(str(p.relative_to(FRONTEND)) for p in exc.args[1])
        pytest.fail(f"import circle: {circle}")
    assert order[-1] == FRONTEND / "app.js"  # the entry point imports, nothing imports it
    # a negative control: the sorter refuses a circle
    with pytest.raises(CycleError):
        list(TopologicalSorter({**g, FRONTEND / "router.js": {FRONTEND / "app.js"}}).static_order())


def test_every_imported_name_is_exported() -> None:
    missing = []
    for path in FRONTEND.rglob("*.js"):
        for target, names in imports(path):
            assert target.is_file(), f"{path.name} imports {target}, which is not there"
            exported = set(EXPORT.findall(target.read_text(encoding="utf-8")))
            missing += [f"{path.relative_to(FRONTEND)}: {n} from {target.name}"
                        for n in names if n not in exported]  # fmt: skip
    assert not missing, missing
