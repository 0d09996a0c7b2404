"""The default fit on other draws of the second generator's sets (issue 21): same mix, other seeds.

One calibration set per mix says little about a bias that depends on the noise's draw.  Here
each mix is drawn with several seeds (5 postures × 5 trials, 2 mm white noise, drift, spread,
the format of ``bench/othergen_sets.py``), and fitted by ``run_ioc``'s defaults; per set the
fit, its largest error in points and Φ1 of the fit and of the truth.  Prints JSON.  Run it with
an older checkout first on ``PYTHONPATH`` to compare two versions on the same files.

Usage: nice .venv/bin/python bench/studies/othergen_seeds.py OUT_DIR [--mixes a,b] [--seeds 100,101]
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
sys.path.insert(0, str(ROOT / "bench"))

from calibration import fit_against_truth  # noqa: E402
from othergen_sets import FORMATS, MIXES  # noqa: E402

from tests.othergen.sets import make_set, weights_for_contributions  # noqa: E402


def fit_set(folder: Path) -> dict:
    r = fit_against_truth(folder)
    return {
        "status": r["status"],
        "fit_s": round(r["fit_s"], 1),
        "fit_phi_mm": round(1e3 * r["fit_phi"], 3),
        "truth_phi_mm": round(1e3 * r["truth_phi"], 3),
        "max_error_pp": round(100 * r["max_error"], 2),
        "fit": {n: round(100 * v, 1) for n, v in r["fit"].items() if v >= 1e-3},
        "truth": {n: round(100 * v, 1) for n, v in r["truth"].items() if v >= 1e-3},
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("--mixes", default="angle_acceleration,angle_jerk_energy_50_50")
    ap.add_argument("--seeds", default="100,101,102,103")
    args = ap.parse_args()
    names = list(MIXES)
    commit = subprocess.run(
        ["git", "-C", str(Path(sys.modules["reachlab"].__file__).parents[1]), "rev-parse",
         "--short", "HEAD"], capture_output=True, text=True,
    ).stdout.strip()  # fmt: skip
    out: dict = {"benchmark": "othergen_seeds", "reachlab_commit": commit, "mixes": {}}
    for name in args.mixes.split(","):
        kind, spec = MIXES[name]
        weights = spec if kind == "weights" else weights_for_contributions(spec)
        fmt = FORMATS[names.index(name) % len(FORMATS)]
        rows = {}
        for seed in (int(s) for s in args.seeds.split(",")):
            folder = make_set(args.out / f"{name}_s{seed}", weights, fmt=fmt, seed=seed)
            rows[str(seed)] = fit_set(folder)
            print(name, seed, json.dumps(rows[str(seed)]), file=sys.stderr, flush=True)
        errs = [r["max_error_pp"] for r in rows.values()]
        out["mixes"][name] = {
            "sets": rows,
            "median_max_error_pp": float(np.median(errs)),
            "within_10pp": sum(e <= 10 for e in errs),
            "within_5pp": sum(e <= 5 for e in errs),
        }
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
