"""Independence check of the second generator: its plans vs ``reachlab simulate`` (run as a
program; its OCP code is not read or imported).

For each model (the eight pure costs and the paper's hybrid) and posture P1–P5 at Table 2's
durations: end-point distance, largest distance between the two fingertip paths at equal
times and as curves (Hausdorff, 201 points each), each cost's relative difference, and the
contributions (hybrid).  reachlab runs with ``--energy exact`` (its default is the paper's
tanh smoothing) and ``--multistart 2``.  Prints JSON.
Usage: nice .venv/bin/python bench/studies/othergen_compare.py [--models hybrid energy ...]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from tests.othergen.model import COSTS, POSTURES  # noqa: E402
from tests.othergen.ocp import sample, symbols_for  # noqa: E402
from tests.othergen.sets import nominal, plan  # noqa: E402

REACHLAB = str(Path(sys.executable).with_name("reachlab"))
HYBRID = {"angle_acceleration": 0.1, "energy": 1.0}


def hausdorff(a: np.ndarray, b: np.ndarray) -> float:
    """Largest distance from a point of either path to the other path (as point sets)."""
    d = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)
    return float(max(d.min(axis=1).max(), d.min(axis=0).max()))


def compare(model: str, posture: str) -> dict:
    out = subprocess.run(
        [
            REACHLAB,
            "simulate",
            "--model",
            model,
            "--posture",
            posture,
            "--energy",
            "exact",
            "--multistart",
            "2",
            "--json",
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    ref = json.loads(out.stdout)
    weights = HYBRID if model == "hybrid" else {model: 1.0}
    ours = plan(weights, *nominal(posture))
    t = np.asarray(ref["trajectory"]["t"])
    hand_ref = np.asarray(ref["trajectory"]["hand"])
    tip = symbols_for(ours.arm).tip
    hand = np.array([np.asarray(tip(x[:2])).ravel() for x in sample(ours, t)])
    end_ref = np.array([ref["endpoint"]["x"], ref["endpoint"]["y"]])
    row = {
        "reachlab_converged": ref["converged"],
        "ours_converged": ours.converged,
        "end_mm": round(1000 * float(np.linalg.norm(ours.end_point() - end_ref)), 2),
        "end_y_ours_m": round(float(ours.end_point()[1]), 4),
        "end_y_reachlab_m": round(float(end_ref[1]), 4),
        "path_max_mm": round(1000 * float(np.linalg.norm(hand - hand_ref, axis=1).max()), 2),
        "geometric_max_mm": round(1000 * hausdorff(hand, hand_ref), 2),
        "cost_rel_diff": {
            k: round((ours.costs[k] - ref["costs"][k]) / abs(ref["costs"][k]), 4)
            for k in COSTS
            if abs(ref["costs"][k]) > 0
        },
    }
    if model == "hybrid":
        row["contributions_ours"] = {k: round(ours.contributions[k], 4) for k in HYBRID}
        row["contributions_reachlab"] = {k: round(ref["contributions"][k], 4) for k in HYBRID}
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", nargs="+", default=["hybrid", *COSTS])
    parser.add_argument("--postures", nargs="+", default=list(POSTURES))
    args = parser.parse_args()
    report: dict = {}
    for model in args.models:
        report[model] = {}
        for posture in args.postures:
            try:
                report[model][posture] = compare(model, posture)
            except (subprocess.CalledProcessError, RuntimeError) as exc:
                report[model][posture] = {"error": str(exc)[-400:]}
            print(
                json.dumps({model: {posture: report[model][posture]}}), file=sys.stderr, flush=True
            )
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
