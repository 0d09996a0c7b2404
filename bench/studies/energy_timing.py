"""Is pure energy's prediction a function of its weights?  Its OCP cost against planned duration,
and what the motion analysis measures of each plan.

For one set of the second generator (default: its pure-energy set) and each posture, the mix
(default: energy alone) is planned from the posture's measured start over a grid of planned
durations, warm-started along the grid as the measured match does, and each plan is measured as
the recordings are (``reachlab.ioc.measured.measure``, the condition's noise draws).  Per posture:
the OCP cost J over the grid (its relative spread), the measured duration (its range against the
recordings' mean) and Φ1 of the measured path against the recordings.  Prints JSON.

Usage: nice .venv/bin/python bench/studies/energy_timing.py SET_DIR [--mix JSON] [--grid lo,hi,n]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from bench.calibration import load_set  # noqa: E402
from reachlab.costs import weights_vector  # noqa: E402
from reachlab.ioc.inner import InnerConfig, InnerEvaluator  # noqa: E402
from reachlab.ioc.measured import first_guess, measure  # noqa: E402
from reachlab.ioc.metrics import Phi1  # noqa: E402
from reachlab.ocp import angles_at  # noqa: E402


def scan(ev: InnerEvaluator, alpha: np.ndarray, cond, grid: np.ndarray) -> dict:
    rest = first_guess(cond.theta0, cond.duration, None).rest
    metric = Phi1(cond.paths)
    rows, warm = [], None
    for planned in map(float, grid):
        sol = ev.solve_ocp(alpha, rest, planned, warm)
        if not sol.converged:
            rows.append({"planned_s": planned, "converged": False})
            continue
        warm = sol
        m = measure(planned, lambda t, s=sol, p=planned: angles_at(ev.solver, s, p, t),
                    ev.subject, cond.measurement)  # fmt: skip
        rows.append({
            "planned_s": planned, "converged": True, "J": float(sol.cost),
            "measured_s": m.duration, "phi1_mm": 1e3 * metric.errors(m.path).phi,
        })  # fmt: skip
    ok = [r for r in rows if r["converged"]]
    j = np.array([r["J"] for r in ok])
    md = np.array([r["measured_s"] for r in ok])
    phi = np.array([r["phi1_mm"] for r in ok])
    return {
        "recordings_measured_s": float(cond.duration),
        "J_relative_spread": float((j.max() - j.min()) / j.min()),
        "measured_s_range": [float(md.min()), float(md.max())],
        "measured_s_monotone": bool(np.all(np.diff(md) >= 0)),
        "phi1_mm_range": [float(phi.min()), float(phi.max())],
        "rows": rows,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("set_dir", type=Path)
    ap.add_argument("--mix", default='{"energy": 1.0}', help="weights by cost name, JSON")
    ap.add_argument("--grid", default="0.6,1.0,17", help="planned durations: lo,hi,n (s)")
    args = ap.parse_args()
    lo, hi, n = args.grid.split(",")
    grid = np.linspace(float(lo), float(hi), int(n))
    truth, subject, conds = load_set(args.set_dir)
    alpha = weights_vector(weights=json.loads(args.mix))
    ev = InnerEvaluator(subject, conds, [Phi1(c.paths) for c in conds], InnerConfig())
    out = {"set": args.set_dir.name, "mix": json.loads(args.mix), "truth_mix": truth["mix"],
           "postures": {c.name: scan(ev, alpha, c, grid) for c in conds}}  # fmt: skip
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
