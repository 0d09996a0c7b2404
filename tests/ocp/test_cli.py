"""The simulate and table subcommands, in-process (sharing the solver cache)."""

from __future__ import annotations

import json

import pytest

from reachlab.cli import main
from reachlab.costs import COST_NAMES


def test_simulate_json_has_the_documented_fields(capsys) -> None:
    assert main(["simulate", "--model", "angle_jerk", "--posture", "P2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("model", "posture", "converged", "status", "solve_time_s", "iterations", "cost",
                "costs", "contributions", "rp", "mv_deg", "sipc", "joint_coupling_r2",
                "endpoint", "certificate", "trajectory"):  # fmt: skip
        assert key in out
    assert set(out["costs"]) == set(COST_NAMES)
    assert out["model"] == "angle_jerk" and out["posture"] == "P2" and out["converged"]
    traj = out["trajectory"]
    assert len(traj["t"]) == len(traj["hand"]) and len(traj["theta"][0]) == 2
    assert out["endpoint"]["y"] == pytest.approx(traj["hand"][-1][1])


def test_simulate_with_weights_and_a_point_target(capsys) -> None:
    argv = ["simulate", "--model", "effort", "--weights", "torque_change=0.5",
            "--target", "0.6,0.1", "--posture", "P1", "--duration", "0.8", "--json"]  # fmt: skip
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["endpoint"]["x"] == pytest.approx(0.6, abs=1e-6)
    assert out["weights"]["torque_change"] == 0.5 and out["weights"]["effort"] == 1.0
    assert out["trajectory"]["t"][-1] == pytest.approx(0.8)


@pytest.mark.parametrize(
    "argv",
    [
        ["simulate", "--model", "nope"],
        ["simulate", "--posture", "P7"],
        ["simulate", "--weights", "energy=abc"],
        ["simulate", "--weights", "speed=1"],
        ["simulate", "--target", "5,5"],
        ["simulate", "--target", "left"],
        ["simulate", "--mass", "-1"],
        ["simulate", "--duration", "0"],
        ["simulate", "--nodes", "x"],
        ["simulate", "--plane", "diagonal"],
        ["table", "--nodes", "1"],
    ],
)
def test_bad_arguments_give_one_line_and_exit_2(argv, capsys) -> None:
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse errors
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith("reachlab: ") and err.count("\n") == 1
    assert "Traceback" not in err


@pytest.mark.slow
def test_table_json_lists_every_model_and_posture(capsys) -> None:
    assert main(["table", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)["rows"]
    assert len(rows) == 45 and all(r["converged"] for r in rows)
    assert {r["model"] for r in rows} >= {"hybrid", "energy", "hand_jerk"}
