"""Write the second generator's sets (issue 21) to a folder and check reachlab reads them.

Eight mixes (pure energy, angle jerk, angle acceleration; the paper's hybrid; two- and
three-cost mixes whose *contributions* lie inside the simplex, found by
``weights_for_contributions``), 5 postures × 5 trials, 2 mm noise, the formats in turn.  Per set
it times ``make_set`` (cold: plans not yet cached), and runs ``reachlab analyze --json`` on
every file to compare the vertical axis and the start posture with ``truth.json``.  With
``--ioc`` it also times ``reachlab ioc --method fast`` on each set.  Prints JSON.

Usage: nice .venv/bin/python bench/othergen_sets.py OUT_DIR [--only NAME ...] [--ioc]
Plans are cached (``OTHERGEN_CACHE``, default ~/.cache/reachlab-othergen).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.othergen.sets import make_set, weights_for_contributions  # noqa: E402

REACHLAB = str(Path(sys.executable).with_name("reachlab"))
# name: ("weights", SI weights) or ("contributions", target mean contributions)
MIXES = {
    "energy": ("weights", {"energy": 1.0}),
    "angle_jerk": ("weights", {"angle_jerk": 1.0}),
    "angle_acceleration": ("weights", {"angle_acceleration": 1.0}),
    "hybrid": ("weights", {"angle_acceleration": 0.1, "energy": 1.0}),
    "angle_jerk_energy_50_50": ("contributions", {"angle_jerk": 0.5, "energy": 0.5}),
    "angle_acceleration_energy_30_70": (
        "contributions",
        {"angle_acceleration": 0.3, "energy": 0.7},
    ),
    "hand_jerk_torque_effort": (
        "contributions",
        {"hand_jerk": 0.35, "torque": 0.25, "effort": 0.4},
    ),
    "angle_acceleration_torque_energy": (
        "contributions",
        {"angle_acceleration": 0.3, "torque": 0.2, "energy": 0.5},
    ),
}
FORMATS = ("trc", "csv", "vicon")


def reachlab(args: list[str], truth: dict, *, check: bool = False):
    """Run reachlab's CLI with the set's subject, JSON output."""
    subject = truth["subject"]
    extra = ["--json", "--height", str(subject["height_m"]), "--mass", str(subject["mass_kg"])]
    return subprocess.run([REACHLAB, *args, *extra], capture_output=True, text=True, check=check)


def check_reading(folder: Path, truth: dict) -> dict:
    """``reachlab analyze`` on every file: vertical axis, start posture and duration vs truth."""
    d_theta, d_md, axes = [], [], set()
    for trial in truth["trials"]:
        out = reachlab(["analyze", str(folder / trial["file"])], truth, check=True)
        result = json.loads(out.stdout)
        axes.add(result["vertical"]["axis"])
        d_theta.append(np.degrees(result["theta0"]) - np.array(trial["rest_posture_deg"]))
        d_md.append(result["features"]["md"] - trial["planned_duration_s"])
    d_theta = np.abs(np.array(d_theta))
    return {
        "axes_read": sorted(axes),
        "axis_intended": "+" + truth["up"],
        "theta0_error_deg_max": d_theta.max(axis=0).round(2).tolist(),
        "measured_minus_planned_duration_s": {
            "min": round(float(np.min(d_md)), 3),
            "max": round(float(np.max(d_md)), 3),
        },
    }


def run_ioc(folder: Path, truth: dict) -> dict:
    files = [str(folder / t["file"]) for t in truth["trials"]]
    start = time.perf_counter()
    out = reachlab(["ioc", "--method", "fast", "--trials", *files], truth)
    seconds = time.perf_counter() - start
    if out.returncode != 0:
        return {"returncode": out.returncode, "stderr": out.stderr[-500:], "seconds": seconds}
    result = json.loads(out.stdout)
    fit = result["mean_contributions"]
    truth_mean = truth["mean_contributions"]
    return {
        "status": result["status"],
        "fit": {k: round(v, 4) for k, v in fit.items() if v > 1e-4},
        "max_abs_error_points": round(100 * max(abs(fit[k] - truth_mean[k]) for k in fit), 1),
        "seconds": round(seconds, 1),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path)
    parser.add_argument("--only", nargs="+", choices=list(MIXES))
    parser.add_argument("--trials", type=int, default=5)
    parser.add_argument("--ioc", action="store_true", help="also time reachlab ioc --method fast")
    args = parser.parse_args()
    report = {}
    for i, (name, (kind, values)) in enumerate(MIXES.items()):
        if args.only and name not in args.only:
            continue
        entry: dict = {"kind": kind, "given": values}
        start = time.perf_counter()
        weights = weights_for_contributions(values) if kind == "contributions" else values
        entry["weights"] = weights
        entry["weights_seconds"] = round(time.perf_counter() - start, 1)
        fmt = FORMATS[i % len(FORMATS)]
        start = time.perf_counter()
        folder = make_set(args.out / name, weights, trials=args.trials, fmt=fmt, seed=i)
        entry["set_seconds"] = round(time.perf_counter() - start, 1)
        truth = json.loads((folder / "truth.json").read_text())
        entry["format"], entry["rate_hz"] = fmt, truth["rate_hz"]
        entry["mean_contributions"] = {
            k: round(v, 4) for k, v in truth["mean_contributions"].items() if v > 1e-4
        }
        entry["trials_with_gaps"] = sum(bool(t["gaps"]) for t in truth["trials"])
        entry["reading"] = check_reading(folder, truth)
        if args.ioc:
            entry["ioc_fast"] = run_ioc(folder, truth)
        report[name] = entry
        print(json.dumps({name: entry}), file=sys.stderr, flush=True)
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
