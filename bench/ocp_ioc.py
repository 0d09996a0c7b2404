"""The fast IOC of one synthetic subject with collocation and with shooting inner solves; JSON.

The data are generated once (collocation, bench/ioc.py's hybrid subject); then ``run_ioc``
(method "fast", one process) runs with each transcription as the library default
(``reachlab.ocp.solver.DEFAULT_TRANSCRIPTION``: nothing in reachlab.ioc changes), alternating
``--repeats`` times after one untimed run each (the solver instances are built then), CPU time;
medians, the ratio, and the fits (Φ, mean contributions).
Run: ``nice -n 5 .venv/bin/python bench/ocp_ioc.py [--quick] [--repeats 2] [--out FILE]``.
"""

from __future__ import annotations

import argparse
import json
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

from reachlab.arm import Subject
from reachlab.costs import COST_NAMES, MODELS
from reachlab.ioc import run_ioc
from reachlab.ioc.synthetic import synthetic_conditions
from reachlab.ocp import solver as ocp_solver


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="three postures and three costs")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    subject = Subject.from_anthropometry(70.0, 1.76)
    postures = ("P1", "P2", "P4") if args.quick else ("P1", "P2", "P3", "P4", "P5")
    fitted = ("angle_acceleration", "energy", "geodesic") if args.quick else COST_NAMES
    conds, _ = synthetic_conditions(
        subject, MODELS["hybrid"], postures, trials=20, noise_mm=2.0, endpoint_sd=0.003,
        posture_sd_deg=0.5, seed=1,
    )  # fmt: skip
    runs: dict[str, list] = {"collocation": [], "shooting": []}
    for name in runs:  # build every solver instance first: timings are solves only
        ocp_solver.DEFAULT_TRANSCRIPTION = name
        run_ioc(subject, conds, method="fast", costs=fitted, processes=1)
    for _ in range(args.repeats):
        for name, rec in runs.items():
            ocp_solver.DEFAULT_TRANSCRIPTION = name
            c0 = time.process_time()
            res = run_ioc(subject, conds, method="fast", costs=fitted, processes=1)
            rec.append({
                "cpu_s": time.process_time() - c0, "phi": res.phi, "status": res.status,
                "inner_solves": res.n_solves, "failed_solves": res.failed_solves,
                "mean_contributions": {n: round(float(v), 4) for n, v in
                                       zip(COST_NAMES, res.mean_contributions(), strict=True)
                                       if v > 1e-4},
            })  # fmt: skip
    out: dict = {"load_average_1min": os.getloadavg()[0], "quick": args.quick}
    for name, rec in runs.items():
        out[name] = {"cpu_s_median": statistics.median(r["cpu_s"] for r in rec), "runs": rec}
    out["ratio_collocation_over_shooting"] = (
        out["collocation"]["cpu_s_median"] / out["shooting"]["cpu_s_median"]
    )
    out["phi_difference_mm"] = 1000 * float(
        np.subtract(runs["shooting"][0]["phi"], runs["collocation"][0]["phi"])
    )
    out["load_average_1min_end"] = os.getloadavg()[0]
    text = json.dumps(out, indent=1) + "\n"
    sys.stdout.write(text)
    if args.out:
        Path(args.out).write_text(text)


if __name__ == "__main__":
    main()
