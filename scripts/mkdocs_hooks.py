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
import sys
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
