"""Benchmark of ``reachlab paper``: the whole reproduction (20 participants x 5 postures x 9
models, Figs. 9-10 and the claims table); prints one JSON object.

Reported: wall time (the target is <= 5 min on this 2-core machine), solves per second, the
solves that did not converge, the load average before and after (the machine is shared) and the
claims that disagree.  Run: ``nice .venv/bin/python bench/paper.py [--subjects N] [--seed S]``.
"""

from __future__ import annotations

import argparse
import json
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from reachlab.paper import run_paper


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--subjects", type=int, default=None)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    load_before = os.getloadavg()[0]
    t0 = time.perf_counter()
    result = run_paper(args.subjects, args.seed)
    wall = time.perf_counter() - t0
    n_solves = sum(  # geodesic_mj is the geodesic re-timed, not a solve
        len(rows)
        for m, by_p in result["features"].items()
        if m != "geodesic_mj"
        for rows in by_p.values()
    )
    print(
        json.dumps(
            {
                "participants": result["n_participants"],
                "seed": args.seed,
                "wall_s": round(wall, 1),
                "solve_loop_s": round(result["seconds"], 1),
                "solves": n_solves,
                "solves_per_s": round(n_solves / result["seconds"], 2),
                "not_converged": len(result["not_converged"]),
                "target_s": 300,
                "within_target": wall <= 300,
                "load_average_1min": {"before": load_before, "after": os.getloadavg()[0]},
                "claims": len(result["claims"]),
                "disagree": [c["claim"] for c in result["claims"] if not c["agrees"]],
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    main()
