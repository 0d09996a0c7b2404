"""The plotly.js bundle the service sends: to the dashboard (at a versioned address) and inlined
in the study report.  Reads files only; no web framework."""

from __future__ import annotations

import contextlib
import functools
import gzip
import json
import os
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# Plotly's partial bundle of the trace types the dashboard draws (scatter and bar, with error
# bars, shapes and annotations: tests/browser/test_researcher_day.py checks every figure against
# it), from npm (package.json; scripts/setup.sh installs it): 0.40 MB gzipped instead of 1.47.
# Where it is absent, or not of the plotly package's plotly.js version: the full bundle.
PLOTLY_BASIC = ROOT / "node_modules" / "plotly.js-basic-dist-min"


def _basic_bundle(version: str) -> bytes | None:
    if os.environ.get("REACHLAB_PLOTLY_BUNDLE") == "full":
        return None
    try:
        meta = json.loads((PLOTLY_BASIC / "package.json").read_text())
        if meta.get("version") == version:
            return (PLOTLY_BASIC / "plotly-basic.min.js").read_bytes()
    except (OSError, ValueError):
        pass
    return None


@functools.cache
def plotly_bundle() -> tuple[str, bytes, bytes]:
    """The dashboard's plotly.js: (its name and version, the bytes, gzipped once); the basic
    partial bundle (``basic-4.1.1``) when installed, else the plotly package's own full one."""
    import plotly
    from plotly.offline import get_plotlyjs_version

    version = get_plotlyjs_version()
    raw = _basic_bundle(version)
    if raw is not None:
        version = f"basic-{version}"
    else:
        raw = (Path(plotly.__file__).parent / "package_data" / "plotly.min.js").read_bytes()
    # gzip 6 takes 0.6 s of CPU: once per machine and version, then read back by every process
    cached = Path(tempfile.gettempdir()) / f"reachlab-plotly-{version}-{len(raw)}.js.gz"
    try:
        return version, raw, cached.read_bytes()
    except OSError:
        pass
    packed = gzip.compress(raw, 6)
    with contextlib.suppress(OSError):
        part = cached.with_suffix(f".{os.getpid()}.part")
        part.write_bytes(packed)
        part.replace(cached)  # whole or absent, whatever other processes do meanwhile
    return version, raw, packed
