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
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from calibration import fit_against_truth  # noqa: E402
from othergen_sets import FORMATS, MIXES  # noqa: E402

from tests.othergen.sets import make_set, weights_for_contributions  # noqa: E402

VARIANTS = {
    "as_calibrated": {"noise_mm": 2.0},
    "no_white_noise": {"noise_mm": 0.0},
    "no_noise_drift_or_spread": {"noise_mm": 0.0, "drift": False, "jitter": False},
}


def run(folder: Path) -> dict:
    r = fit_against_truth(folder)
    return {
        "status": r["status"],
        "fit_s": round(r["fit_s"], 1),
        "fit_phi_mm": 1e3 * r["fit_phi"],
        "truth_phi_mm": 1e3 * r["truth_phi"],
        "max_error_pp": 100 * r["max_error"],
        "fit": {n: round(v, 4) for n, v in r["fit"].items() if v >= 1e-3},
        "truth": {n: round(v, 4) for n, v in r["truth"].items() if v >= 1e-3},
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
