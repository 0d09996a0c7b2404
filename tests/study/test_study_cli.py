"""`reachlab synth` and `reachlab study` from the shell: files written, bad arguments refused."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # each runs the CLI in a fresh interpreter


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "reachlab", *args], capture_output=True, text=True, timeout=600
    )


def test_synth_writes_files_and_a_manifest(tmp_path: Path) -> None:
    out = run(
        "synth",
        str(tmp_path),
        "--subjects",
        "1",
        "--trials",
        "2",
        "--postures",
        "P2",
        "--format",
        "c3d",
        "--json",
    )
    assert out.returncode == 0, out.stderr
    manifest = json.loads(out.stdout)
    assert [t["file"] for t in manifest["trials"]] == ["S01_P2_01.c3d", "S01_P2_02.c3d"]
    assert all((tmp_path / t["file"]).stat().st_size > 1000 for t in manifest["trials"])


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("synth", "x", "--postures", "P9"), "unknown posture"),
        (("synth", "x", "--model", "laziness"), "unknown model"),
        (("synth", "x", "--trials", "0"), "at least one trial"),
        (("study", "/nonexistent-folder"), "study.json"),
    ],
)
def test_bad_arguments_give_one_line_and_exit_2(
    args: tuple[str, ...], message: str, tmp_path: Path
) -> None:
    out = run(*[str(tmp_path / a) if a == "x" else a for a in args])
    assert out.returncode == 2
    assert message in out.stderr
    assert "Traceback" not in out.stderr and len(out.stderr.strip().splitlines()) == 1


def test_the_study_target_follows_its_task(tmp_path: Path, shared_data: Path, capsys) -> None:
    """UE-ADL reaches touch a target (no bar): point unless asked; a synthetic study: the bar."""
    from reachlab.cli.study import study_target
    from reachlab.synth import write_study

    assert study_target(str(shared_data / "ue_adl"), None) == "point"
    assert "the study's task (point)" in capsys.readouterr().err
    assert study_target(str(shared_data / "ue_adl"), "bar") == "bar"  # asked for
    write_study(tmp_path, n_subjects=1, trials=1, postures=("P1",), nodes=10)
    assert study_target(str(tmp_path), None) == "bar"
    assert "does not say its task" in capsys.readouterr().err
