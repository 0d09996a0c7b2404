"""The dashboard's ES modules import each other as a tree (no circle), and every name a module
imports is one its source exports: read from the files, as the browser resolves them."""

from __future__ import annotations

import re
from graphlib import CycleError, TopologicalSorter
from pathlib import Path

import pytest

FRONTEND = Path(__file__).resolve().parents[1] / "frontend"
# import { a, b as c } from "./x.js"; import * as x / import x from "./x.js"; import "./x.js";
IMPORT = re.compile(
    r'^import\s*(?:\{([^}]*)\}\s*from\s*|\*\s*as\s+\w+\s+from\s*|\w+\s+from\s*)?"(\.[^"]+)";',
    re.MULTILINE,
)
EXPORT = re.compile(
    r"^export\s+(?:async\s+)?(?:function\*?|const|let|var|class)\s+(\w+)", re.MULTILINE
)
EXPORT_LIST = re.compile(r"^export\s*\{([^}]*)\}", re.MULTILINE)  # export { a, b as c }


def exports(path: Path) -> set[str]:
    text = path.read_text(encoding="utf-8")
    listed = [n.split(" as ")[-1].strip() for group in EXPORT_LIST.findall(text)
              for n in group.split(",") if n.strip()]  # fmt: skip
    return set(EXPORT.findall(text)) | set(listed)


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
            exported = exports(target)
            missing += [f"{path.relative_to(FRONTEND)}: {n} from {target.name}"
                        for n in names if n not in exported]  # fmt: skip
    assert not missing, missing


def reachable(g: dict[Path, set[Path]], start: Path) -> set[Path]:
    seen, todo = set(), [start]
    while todo:
        for t in g[todo.pop()] - seen:
            seen.add(t)
            todo.append(t)
    return seen


def test_index_preloads_exactly_the_modules_app_js_imports() -> None:
    """index.html fetches app.js's whole import tree at once (<link rel="modulepreload">): a
    module missing from the list is found three round trips late, one listed but no longer
    imported is downloaded for nothing."""
    html = (FRONTEND / "index.html").read_text(encoding="utf-8")
    listed = {(FRONTEND / href).resolve() for href in re.findall(
        r'<link rel="modulepreload" href="/static/([^"]+)">', html)}  # fmt: skip
    needed = reachable(graph(), (FRONTEND / "app.js").resolve())
    assert FRONTEND / "views" / "results.js" in needed  # imported through jobs.js, not app.js
    assert listed == needed, {"not preloaded": needed - listed, "not imported": listed - needed}
