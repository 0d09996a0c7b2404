"""MkDocs hooks of the documentation site (mkdocs.yml): generated files that are no page.

- ``service/openapi.json``: the HTTP API's schema, exported from the FastAPI app at build time
  (the API page renders it with Swagger UI), so the page can never describe another API.
- ``assets/vendor/plotly.min.js``: the Plotly.js of the installed ``plotly`` package, the one
  the tutorials' figures (``fig.to_html(include_plotlyjs=False)``) were made for.
- ``assets/vendor/mathjax/tex-svg.js``: MathJax from ``node_modules`` (package.json), so the
  equations render offline; without it they stay as TeX source, with a warning.

Nothing is fetched: the site works offline.
"""

from __future__ import annotations

import json
import logging
import os
import re
import sys
import time
from pathlib import Path

from mkdocs.structure.files import File, Files

ROOT = Path(__file__).resolve().parents[1]
log = logging.getLogger("mkdocs.hooks.reachlab")


def on_config(config):
    # the tutorials import reachlab from this checkout and read ../shared/data relative to it
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    os.environ.setdefault("REACHLAB_DOCS_ROOT", str(ROOT))
    # the tutorials' solves must not compete with the build for both cores of a shared machine
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    return config


def _generated(files: Files, config, path: str, content: str | bytes) -> None:
    files.append(File.generated(config, path, content=content))


def on_files(files: Files, config) -> Files:
    from backend.main import app

    schema = app.openapi()
    _generated(files, config, "service/openapi.json", json.dumps(schema, indent=1))

    import plotly

    plotly_js = Path(plotly.__file__).parent / "package_data" / "plotly.min.js"
    _generated(files, config, "assets/vendor/plotly.min.js", plotly_js.read_bytes())

    mathjax = ROOT / "node_modules" / "mathjax" / "es5" / "tex-svg.js"
    if mathjax.is_file():
        _generated(files, config, "assets/vendor/mathjax/tex-svg.js", mathjax.read_bytes())
    else:
        log.info("node_modules/mathjax is absent (npm ci): equations stay as TeX source")
    return files


# pages that read the real recordings beside the checkout (../shared/data): without them the
# code is shown, not run, under a note saying why
NEEDS_SHARED_DATA = {"tutorials/real-data.md": "ue_adl"}


def on_page_markdown(markdown: str, page, config, files) -> str:
    _started[page.file.src_uri] = (time.perf_counter(), _cpu())
    needed = NEEDS_SHARED_DATA.get(page.file.src_uri)
    if needed is None:
        return markdown
    folder = ROOT.parent / "shared" / "data" / needed
    if folder.is_dir():
        return markdown
    log.info("%s: %s is absent, its code is shown without running", page.file.src_uri, folder)
    note = (
        '!!! warning "Not run in this build"\n'
        f"    `../shared/data/{needed}/` is absent beside this checkout, so the code below was\n"
        "    not executed and shows no output. Build the site where the data is to see it.\n\n"
    )
    # the executed fences' options go: plain Python blocks, shown, not run
    body = re.sub(r"^```python .*$", "```python", markdown, flags=re.M)
    title_end = body.find("\n") + 1  # after the page's title line
    return body[:title_end] + "\n" + note + body[title_end:]


# each page's build time (its examples run while its Markdown is converted): the slow ones
# are named, with the CPU time of this process and its children
_started: dict[str, tuple[float, float]] = {}


def _cpu() -> float:
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def on_page_content(html: str, page, config, files) -> str:
    wall0, cpu0 = _started.pop(page.file.src_uri, (time.perf_counter(), _cpu()))
    wall = time.perf_counter() - wall0
    if wall > 1.0:
        log.info("%s: examples ran %.1f s (%.1f s CPU)", page.file.src_uri, wall, _cpu() - cpu0)
    return html
