"""What produced a result: the one provenance block every result carries (docs/provenance.md).

``provenance(...)`` is a JSON-ready dict::

    {"schema": "reachlab.provenance/1", "created": ISO time (UTC),
     "software": {"reachlab", "commit", "dirty", "python", "numpy", "scipy", "casadi", "ipopt"},
     "solver": the IPOPT options and wall-time cap of every OCP solve,
     "command": the ``reachlab`` arguments that re-run it (CLI results), "cwd",
     "inputs": [{"file", "sha256", "bytes"}], "seeds", "analysis", "grouping", "options"}

``reproduce`` (``reachlab reproduce RESULT.json``) re-runs ``command`` once the inputs' sha256
match and reports the largest numerical difference between the two results.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import math
import os
import platform
import re
import subprocess
from collections.abc import Iterable, Mapping
from datetime import UTC, datetime
from functools import cache
from pathlib import Path
from typing import Any

SCHEMA = "reachlab.provenance/1"
# keys whose values differ from one run to the next by nature (timings, the block itself)
VOLATILE = re.compile(r"(^|_)(time|times|time_s|wall_time_s|solve_time_s|seconds)$|^provenance$")


def sha256_file(path: str | Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def _version(dist: str) -> str | None:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return None


def _ipopt_version() -> str | None:
    """The IPOPT CasADi was built with (its feature list names the build's version)."""
    try:
        import casadi

        m = re.search(r"BUILD_IPOPT_VERSION=([\w.]+)", casadi.CasadiMeta.feature_list())
        if m:
            return m.group(1)
        libs = Path(casadi.__file__).parent.glob("libipopt.so.*.*")
        return max((p.name.removeprefix("libipopt.so.") for p in libs), default=None)
    except Exception:  # a version we cannot read is None, not a failed result
        return None


@cache
def _commit() -> tuple[str | None, bool | None]:
    """The git commit of the reachlab source (REACHLAB_COMMIT in an image without .git)."""
    if os.environ.get("REACHLAB_COMMIT"):
        return os.environ["REACHLAB_COMMIT"], None
    root = Path(__file__).resolve().parents[1]
    if not (root / ".git").exists():
        return None, None
    try:
        head = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"],
            capture_output=True, text=True, timeout=10, check=True,
        ).stdout.strip()  # fmt: skip
        status = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no", "reachlab"],
            capture_output=True, text=True, timeout=10, check=True,
        ).stdout  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        return None, None
    return head or None, bool(status.strip())


@cache
def software() -> dict[str, Any]:
    import numpy
    import scipy

    commit, dirty = _commit()
    return {
        "reachlab": _version("reachlab"),
        "commit": commit,
        "dirty": dirty,  # reachlab/ differs from the commit (None: not known)
        "python": platform.python_version(),
        "numpy": numpy.__version__,
        "scipy": scipy.__version__,
        "casadi": _version("casadi"),
        "ipopt": _ipopt_version(),
    }


def solver_options() -> dict[str, Any]:
    from reachlab.ocp import solver

    return {
        "ipopt": dict(solver._IPOPT_BASE),
        "ipopt_warm_start": dict(solver._IPOPT_WARM),
        "max_wall_time_s": solver.MAX_WALL_TIME,
        "default_nodes": solver.DEFAULT_NODES,
        "default_transcription": solver.DEFAULT_TRANSCRIPTION,
    }


def inputs(files: Iterable[str | Path], names: Iterable[str] | None = None) -> list[dict]:
    """Each file's name (as the result names it), sha256 and size."""
    files = list(files)
    labels = list(names) if names is not None else [str(f) for f in files]
    return [
        {"file": label, "sha256": sha256_file(f), "bytes": Path(f).stat().st_size}
        for f, label in zip(files, labels, strict=True)
    ]


def provenance(
    *,
    command: list[str] | None = None,
    files: Iterable[str | Path] = (),
    trials: list[dict] | None = None,
    seeds: Mapping[str, Any] | None = None,
    analysis: Mapping[str, Any] | None = None,
    grouping: Mapping[str, Any] | None = None,
    options: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The block (module doc). ``files``: read and hashed here; ``trials``: already hashed."""
    return {
        "schema": SCHEMA,
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
        "software": software(),
        "solver": solver_options(),
        "command": command,
        "cwd": os.getcwd() if command is not None else None,
        "inputs": [*(trials or []), *inputs(files)],
        "seeds": dict(seeds or {}),
        "analysis": dict(analysis or {}),
        "grouping": dict(grouping or {}),
        "options": dict(options or {}),
    }


def largest_difference(a: Any, b: Any, path: str = "") -> tuple[float, str, list[str]]:
    """The largest |a − b| over the numbers both results hold at the same place, where, and
    the places that differ otherwise (a key, a length, a text); timings are left out."""
    if isinstance(a, bool) or isinstance(b, bool) or a is None or b is None:
        return (0.0, path, []) if a == b else (0.0, path, [path or "(root)"])
    if isinstance(a, int | float) and isinstance(b, int | float):
        if math.isnan(a) and math.isnan(b):
            return 0.0, path, []
        return abs(float(a) - float(b)), path, []
    if isinstance(a, Mapping) and isinstance(b, Mapping):
        worst, where, other = 0.0, path, []
        for k in sorted(set(a) | set(b), key=str):
            if VOLATILE.search(str(k)):
                continue
            sub = f"{path}.{k}" if path else str(k)
            if k not in a or k not in b:
                other.append(sub)
                continue
            d, w, o = largest_difference(a[k], b[k], sub)
            other += o
            if d > worst:
                worst, where = d, w
        return worst, where, other
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return 0.0, path, [f"{path} (length {len(a)} vs {len(b)})"]
        worst, where, other = 0.0, path, []
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            d, w, o = largest_difference(x, y, f"{path}[{i}]")
            other += o
            if d > worst:
                worst, where = d, w
        return worst, where, other
    return (0.0, path, []) if a == b else (0.0, path, [path or "(root)"])
