"""Does the parsimony rule (``reachlab/ioc/parsimony.py``) snap a true mix near a corner to it?

The second generator plans mixes whose contributions are 85/15 (5 postures × 5 trials, 2 mm
noise, drift and gaps, as ``bench/othergen_sets.py``); ``run_ioc``'s defaults fit them.  The
result's ``parsimony`` entry holds both answers: the reported one and the best mix, which is
what ``parsimony=False`` reports (the same search).  Per set: the truth, both answers, their
largest errors, Φ1 of the mix and of the best cost alone, and the paired test.  Prints JSON.

Usage: nice .venv/bin/python bench/studies/parsimony_near_vertex.py OUT_DIR [--seeds 0,1]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from calibration import load_set  # noqa: E402

from reachlab.costs import COST_NAMES  # noqa: E402
from reachlab.ioc import run_ioc  # noqa: E402
from tests.othergen.sets import make_set, weights_for_contributions  # noqa: E402

MIXES = {
    "energy_angle_acceleration_85_15": {"energy": 0.85, "angle_acceleration": 0.15},
    "angle_acceleration_torque_85_15": {"angle_acceleration": 0.85, "torque": 0.15},
}


def _pp(shares: dict[str, float]) -> dict[str, float]:
    return {n: round(100 * v, 1) for n, v in shares.items() if v >= 5e-4}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("--seeds", default="0")
    args = ap.parse_args()
    commit = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True, text=True
    ).stdout.strip()
    out: dict = {"benchmark": "parsimony_near_vertex", "reachlab_commit": commit, "sets": {}}
    for name, target in MIXES.items():
        weights = weights_for_contributions(target)
        for seed in (int(s) for s in args.seeds.split(",")):
            folder = make_set(args.out / f"{name}_s{seed}", weights, fmt="trc", seed=seed)
            truth, subject, conds = load_set(folder)
            fit = run_ioc(subject, conds, processes=2)
            true = {n: float(truth["mean_contributions"].get(n, 0.0)) for n in COST_NAMES}
            reported = dict(zip(COST_NAMES, fit.mean_contributions().tolist(), strict=True))
            rep = fit.extra.get("parsimony", {})
            mix = rep.get("best_mix", {}).get("mean_contributions", reported)
            row = {
                "status": fit.status,
                "truth": _pp(true),
                "reported": _pp(reported),
                "reported_kind": rep.get("reported"),
                "best_mix": _pp(mix),
                "max_error_reported_pp": round(
                    100 * max(abs(reported[n] - true[n]) for n in COST_NAMES), 1
                ),
                "max_error_best_mix_pp": round(
                    100 * max(abs(mix[n] - true[n]) for n in COST_NAMES), 1
                ),
                "phi_mix_mm": round(1e3 * rep.get("best_mix", {}).get("phi", fit.phi), 3),
                "pure_cost": rep.get("pure_cost"),
                "phi_pure_mm": None if "pure_phi" not in rep else round(1e3 * rep["pure_phi"], 3),
                "test": rep.get("test"),
                "fit_s": round(fit.wall_time_s, 1),
            }
            out["sets"][f"{name}_s{seed}"] = row
            print(name, seed, json.dumps(row), file=sys.stderr, flush=True)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
