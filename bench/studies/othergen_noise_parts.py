"""What each part of the second generator's recording model does to the default fit (issue 21).

For each mix: the set as calibrated (2 mm white noise, soft-tissue drift, trials spread in rest
posture and duration), then without the white noise, then also without drift and spread, all
from the same seed and plans.  Per variant: the fit's mean contributions and largest error, Φ1 of
the fit and of the truth (the generating weights through reachlab's measured forward model).
Prints JSON.

Usage: nice .venv/bin/python bench/studies/othergen_noise_parts.py OUT_DIR [--mixes a,b]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from calibration import load_set  # noqa: E402
from othergen_sets import FORMATS, MIXES  # noqa: E402

from reachlab.costs import COST_NAMES, weights_vector  # noqa: E402
from reachlab.ioc import run_ioc  # noqa: E402
from reachlab.ioc.inner import InnerConfig, InnerEvaluator  # noqa: E402
from reachlab.ioc.metrics import Phi1  # noqa: E402
from tests.othergen.sets import make_set, weights_for_contributions  # noqa: E402

VARIANTS = {
    "as_calibrated": {"noise_mm": 2.0},
    "no_white_noise": {"noise_mm": 0.0},
    "no_noise_drift_or_spread": {"noise_mm": 0.0, "drift": False, "jitter": False},
}


def run(folder: Path) -> dict:
    truth, subject, conds = load_set(folder)
    weights = weights_vector(weights=truth["mix"])
    ev = InnerEvaluator(subject, conds, [Phi1(c.paths) for c in conds], InnerConfig())
    truth_phi = float(np.mean([r.phi for r in ev.solve_all(weights)]))
    t0 = time.perf_counter()
    fit = run_ioc(subject, conds, processes=2)
    shares = dict(zip(COST_NAMES, fit.mean_contributions().tolist(), strict=True))
    true = {n: float(truth["mean_contributions"].get(n, 0.0)) for n in COST_NAMES}
    return {
        "status": fit.status,
        "fit_s": round(time.perf_counter() - t0, 1),
        "fit_phi_mm": 1e3 * fit.phi,
        "truth_phi_mm": 1e3 * truth_phi,
        "max_error_pp": 100 * max(abs(shares[n] - true[n]) for n in COST_NAMES),
        "fit": {n: round(v, 4) for n, v in shares.items() if v >= 1e-3},
        "truth": {n: round(v, 4) for n, v in true.items() if v >= 1e-3},
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("--mixes", default="angle_jerk_energy_50_50,angle_acceleration,energy")
    args = ap.parse_args()
    names = list(MIXES)
    out: dict = {"benchmark": "othergen_noise_parts", "mixes": {}}
    for name in args.mixes.split(","):
        i = names.index(name)  # the seed and format bench/othergen_sets.py gives this mix
        kind, spec = MIXES[name]
        weights = spec if kind == "weights" else weights_for_contributions(spec)
        rows = {}
        for variant, knobs in VARIANTS.items():
            folder = make_set(
                args.out / name / variant, weights, fmt=FORMATS[i % len(FORMATS)], seed=i,
                **knobs,
            )  # fmt: skip
            rows[variant] = run(folder)
        out["mixes"][name] = rows
    json.dump(out, sys.stdout, indent=1)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
