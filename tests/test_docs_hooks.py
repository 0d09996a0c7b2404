"""The documentation site's build hooks (scripts/mkdocs_hooks.py): the UE-ADL page runs only
where the data is (and says so where it is not, its code still shown), and the HTTP API page's
schema is the FastAPI app's own.  The whole build runs in scripts/test.sh (mkdocs --strict)."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path
from types import SimpleNamespace

import pytest

ROOT = Path(__file__).resolve().parents[1]

PAGE = """# Real reaches

Some text.

```python exec="on" source="material-block" session="adl" result="text"
print("ran")
```
"""


@pytest.fixture
def hooks():
    spec = importlib.util.spec_from_file_location("mkdocs_hooks", ROOT / "scripts/mkdocs_hooks.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _page(uri: str):
    return SimpleNamespace(file=SimpleNamespace(src_uri=uri))


def test_the_ue_adl_page_without_the_data_is_shown_not_run(hooks, tmp_path):
    hooks.ROOT = tmp_path / "checkout"  # no ../shared/data beside it
    out = hooks.on_page_markdown(PAGE, _page("tutorials/real-data.md"), None, None)
    assert 'exec="on"' not in out and "```python\nprint(\"ran\")\n```" in out
    assert out.startswith("# Real reaches\n") and "Not run in this build" in out
    assert "../shared/data/ue_adl/" in out
    # other pages are left alone, data or not
    other = hooks.on_page_markdown(PAGE, _page("tutorials/ioc-synthetic.md"), None, None)
    assert other == PAGE


def test_the_ue_adl_page_with_the_data_runs(hooks, tmp_path):
    (tmp_path / "shared" / "data" / "ue_adl").mkdir(parents=True)
    hooks.ROOT = tmp_path / "checkout"
    assert hooks.on_page_markdown(PAGE, _page("tutorials/real-data.md"), None, None) == PAGE


def test_the_api_page_gets_the_apps_own_schema():
    from mkdocs.config import load_config
    from mkdocs.structure.files import Files

    from backend.main import app

    config = load_config(str(ROOT / "mkdocs.yml"))  # its hooks among its plugins
    config = config.plugins.on_config(config)
    files = config.plugins.on_files(Files([]), config=config)
    generated = {f.src_uri: f for f in files}
    schema = json.loads(generated["service/openapi.json"].content_string)
    assert schema["paths"].keys() == app.openapi()["paths"].keys()
    assert "IocParams" in schema["components"]["schemas"]
    assert generated["assets/vendor/plotly.min.js"].content_bytes.startswith(b"/**")
