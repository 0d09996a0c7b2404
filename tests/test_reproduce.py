"""Every CLI result carries one provenance block, and ``reachlab reproduce RESULT.json`` re-runs
it and reports the largest difference: on an IOC and on a study of tiny synthetic recordings."""

from __future__ import annotations

import hashlib
import importlib.metadata
import json
import subprocess
import sys
from pathlib import Path

import pytest

from reachlab.provenance import SCHEMA, largest_difference
from reachlab.synth import write_study

pytestmark = pytest.mark.slow


def reachlab(cwd: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "reachlab", *args],
        cwd=cwd, capture_output=True, text=True, timeout=900,
    )  # fmt: skip


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("reproduce")
    write_study(root / "trials", n_subjects=1, trials=2, postures=("P1", "P2"), nodes=12, seed=3)
    write_study(root / "study", n_subjects=1, trials=2, postures=("P1", "P2"), nodes=12, seed=4)
    return root


def _ioc(work: Path) -> Path:
    files = sorted(str(p.relative_to(work)) for p in (work / "trials").glob("*.trc"))
    out = reachlab(
        work, "ioc", "--trials", *files, "--height", "1.7", "--mass", "70", "--method", "fast",
        "--costs", "angle_acceleration,energy", "--nodes", "10", "--json",
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    (work / "ioc.json").write_text(out.stdout)
    return work / "ioc.json"


def test_an_ioc_result_says_what_made_it_and_reproduces(work: Path) -> None:
    path = _ioc(work)
    result = json.loads(path.read_text())
    prov = result["provenance"]
    assert prov["schema"] == SCHEMA
    # the trials' sha256, computed here independently of reachlab
    files = sorted((work / "trials").glob("*.trc"))
    assert {e["file"]: e["sha256"] for e in prov["inputs"]} == {
        str(f.relative_to(work)): hashlib.sha256(f.read_bytes()).hexdigest() for f in files
    }
    sw = prov["software"]
    for dist in ("numpy", "scipy", "casadi", "reachlab"):
        assert sw[dist] == importlib.metadata.version(dist), dist
    assert sw["ipopt"] and sw["ipopt"][0].isdigit(), sw
    assert prov["solver"]["ipopt"]["tol"] == 1e-8
    assert prov["grouping"]["conditions"] == {
        str(f.relative_to(work)): f.name.split("_")[1] for f in files
    }
    assert prov["options"]["method"] == "fast" and prov["seeds"] == {"bootstrap": 0, "starts": 1}

    again = reachlab(work, "reproduce", str(path), "--json")
    assert again.returncode == 0, again.stderr
    report = json.loads(again.stdout)
    assert report["reproduced"] is True and report["largest_difference"] <= 1e-6, report

    # a result that differs from its re-run is said to, where it differs most
    tampered = dict(result)
    shares = dict(result["weights_normalised"])
    shares["energy"] += 0.01
    tampered["weights_normalised"] = shares
    (work / "tampered.json").write_text(json.dumps(tampered))
    off = reachlab(work, "reproduce", "tampered.json", "--json")
    assert off.returncode == 1, off.stderr
    report = json.loads(off.stdout)
    assert report["reproduced"] is False and report["at"] == "weights_normalised.energy"
    assert report["largest_difference"] == pytest.approx(0.01, abs=1e-9)

    # an input changed since: refused before anything runs, naming the file
    changed = files[0]
    original = changed.read_bytes()
    try:
        changed.write_bytes(original + b"\n")
        refused = reachlab(work, "reproduce", str(path))
    finally:
        changed.write_bytes(original)
    assert refused.returncode == 2
    assert changed.name in refused.stderr and "sha256" in refused.stderr, refused.stderr
    assert "re-running" not in refused.stderr and "Traceback" not in refused.stderr


def test_a_study_result_reproduces(work: Path) -> None:
    out = reachlab(work, "study", "study", "--json")
    assert out.returncode == 0, out.stderr
    (work / "study.json").write_text(out.stdout)
    prov = json.loads(out.stdout)["provenance"]
    manifest = json.loads((work / "study" / "study.json").read_text())
    hashed = {e["file"] for e in prov["inputs"]}
    assert hashed == {f"study/{t['file']}" for t in manifest["trials"]} | {"study/study.json"}
    assert prov["grouping"]["conditions"] == {t["file"]: t["condition"] for t in manifest["trials"]}
    again = reachlab(work, "reproduce", "study.json", "--json")
    assert again.returncode == 0, again.stderr
    report = json.loads(again.stdout)
    assert report["reproduced"] is True and report["other_differences"] == [], report


def test_largest_difference_finds_numbers_keys_and_lengths() -> None:
    a = {"w": {"x": 1.0, "y": [1, 2, 3]}, "wall_time_s": 3.0, "name": "P1", "gone": 1}
    b = {"w": {"x": 1.25, "y": [1, 2.5, 3]}, "wall_time_s": 9.0, "name": "P1"}
    assert largest_difference(a, b) == (0.5, "w.y[1]", ["gone"])
    assert largest_difference({"p": [1, 2]}, {"p": [1]})[2] == ["p (length 2 vs 1)"]
    assert largest_difference({"s": "a"}, {"s": "b"})[2] == ["s"]
