"""``reachlab ioc`` end to end: marker files written by the synthetic protocol, read by the
motion analysis, grouped by start posture and fitted."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from reachlab.cli import main
from reachlab.synth import write_study


@pytest.fixture(scope="module")
def study(tmp_path_factory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("ioc_study")
    manifest = write_study(out, n_subjects=1, trials=2, postures=("P1", "P2", "P4"), model="hybrid")
    return out, manifest


@pytest.mark.slow
def test_cli_groups_trials_by_posture_and_fits_the_hybrid(study, capsys) -> None:
    out, manifest = study
    subj = manifest["subjects"][0]
    files = [str(out / t["file"]) for t in manifest["trials"]]
    code = main(
        ["ioc", "--trials", *files, "--height", str(subj["height"]), "--mass", str(subj["mass"]),
         "--method", "fast", "--costs", "angle_acceleration,energy", "--json"]
    )  # fmt: skip
    captured = capsys.readouterr()
    assert code == 0, captured.err
    result = json.loads(captured.out)
    assert set(result["conditions"]) == {"P1", "P2", "P4"}
    for name, cond in result["conditions"].items():
        assert sorted(Path(f).name for f in cond["files"]) == sorted(
            t["file"] for t in manifest["trials"] if t["condition"] == name
        )
    assert "evaluation" in captured.err and "%]" in captured.err  # progress on stderr
    energy_true = np.mean([o["contributions"]["energy"] for o in subj["optimal"].values()])
    assert result["mean_contributions"]["energy"] == pytest.approx(energy_true, abs=0.1)
    assert result["status"] in ("converged", "not_converged")


def test_cli_rejects_a_condition_for_an_unknown_file(study, capsys) -> None:
    out, manifest = study
    files = [str(out / t["file"]) for t in manifest["trials"][:2]]
    code = main(
        ["ioc", "--trials", *files, "--height", "1.76", "--mass", "70",
         "--condition", "nothere.trc=P1"]
    )  # fmt: skip
    assert code == 2
    assert "nothere.trc" in capsys.readouterr().err


def test_cli_explicit_conditions_override_the_posture(study, capsys) -> None:
    from reachlab.cli.ioc import parse_mapping

    out, manifest = study
    files = [str(out / t["file"]) for t in manifest["trials"][:2]]
    names = [Path(f).name for f in files]
    mapping = parse_mapping([f"{names[0]}=A,{names[1]}=B"], files)
    assert mapping == {files[0]: "A", files[1]: "B"}


def test_cli_says_when_the_search_did_not_converge(study, capsys) -> None:
    out, manifest = study
    subj = manifest["subjects"][0]
    files = [str(out / t["file"]) for t in manifest["trials"] if t["condition"] == "P1"]
    code = main(
        ["ioc", "--trials", *files, "--height", str(subj["height"]), "--mass", str(subj["mass"]),
         "--method", "bilevel", "--costs", "hand_jerk,angle_acceleration", "--nodes", "10",
         "--max-evaluations", "4"]
    )  # fmt: skip
    text = capsys.readouterr().out
    assert code == 0  # a result, flagged
    assert ": not_converged," in text and "not converged: stopped at the evaluation cap" in text


def test_cli_refuses_cross_validation_of_one_posture_before_fitting(study, capsys) -> None:
    out, manifest = study
    files = [str(out / t["file"]) for t in manifest["trials"] if t["condition"] == "P1"]
    code = main(
        ["ioc", "--trials", *files, "--height", "1.76", "--mass", "70", "--method", "fast",
         "--cross-validate"]
    )  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2
    assert "--cross-validate" in err and "1 condition (P1)" in err
    assert "evaluation" not in err  # refused before the fit, not after it
