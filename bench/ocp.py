"""Benchmark of the direct OCP solver; prints one JSON object.

For each of the 9 models over the 5 postures (mean participant, bar target, default grid):
cold solve (default strategy from the default guess; the solver structures already built) and
warm re-solve after a 10 % change of the objective (10 % of the model's typical objective added
as another cost: angle acceleration, or effort for the angle-acceleration model), started from
the cold solution.  Reported: median and max wall time, IPOPT iterations, converged counts, plus
the one-off build time of each structure, the machine load, the grid-refinement check (end-point
shift when the intervals are doubled), the exact-vs-smoothed absolute work difference and how
many IPOPT instances ran compiled C (libraries in the cache, reachlab.ocp.compiled).  Run:
``.venv/bin/python bench/ocp.py [--repeats R] [--nodes N]``.
"""

from __future__ import annotations

import argparse
import json
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core, as the targets are stated

import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

from reachlab import arm
from reachlab.costs import COST_NAMES, MODELS, TYPICAL_COST
from reachlab.ocp import OcpSolver, get_solver


def perturbed(w: np.ndarray, model: str) -> np.ndarray:
    other = "effort" if model == "angle_acceleration" else "angle_acceleration"
    j = COST_NAMES.index(other)
    out = w.copy()
    out[j] += 0.1 * float(w @ TYPICAL_COST) / TYPICAL_COST[j]
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--nodes", type=int, default=None)
    ap.add_argument("--no-grid", action="store_true", help="skip the grid-refinement check")
    args = ap.parse_args()
    subject = arm.Subject.from_anthropometry(70.0, 1.76)
    build = {}
    for energy in ("smooth", "exact"):  # one-off cost: transcription + one IPOPT instance
        t0 = time.perf_counter()
        OcpSolver("bar", args.nodes, energy)._instance("cold", MODELS["hybrid"])
        build[energy] = time.perf_counter() - t0
    solver = get_solver("bar", args.nodes)
    # warm-up: build every IPOPT instance the strategies use (one per active-cost set and
    # start kind), so that the timings below are solves only
    post = arm.POSTURES["P1"]
    for model, w in MODELS.items():
        sol = solver.solve(w, subject, post.theta, post.duration)
        solver.solve(perturbed(w, model), subject, post.theta, post.duration, warm_start=sol)
    out: dict = {
        "nodes": solver.nodes,
        "repeats": args.repeats,
        "load_average_1min": os.getloadavg()[0],
        "cpu_count": os.cpu_count(),
        "build_time_s": build,
        "models": {},
    }
    for model, w in MODELS.items():
        cold_t, warm_t, cold_it, warm_it, ok_cold, ok_warm, per_iter = [], [], [], [], 0, 0, []
        cold_cpu, warm_cpu = [], []
        for post in arm.POSTURES.values():
            best_cold, best_warm, cpu_cold, cpu_warm = np.inf, np.inf, np.inf, np.inf
            for _ in range(args.repeats):
                t0, c0 = time.perf_counter(), time.process_time()
                sol = solver.solve(w, subject, post.theta, post.duration)
                best_cold = min(best_cold, time.perf_counter() - t0)
                cpu_cold = min(cpu_cold, time.process_time() - c0)
                t0, c0 = time.perf_counter(), time.process_time()
                sol2 = solver.solve(
                    perturbed(w, model), subject, post.theta, post.duration, warm_start=sol
                )
                best_warm = min(best_warm, time.perf_counter() - t0)
                cpu_warm = min(cpu_warm, time.process_time() - c0)
            cold_t.append(best_cold)
            warm_t.append(best_warm)
            cold_cpu.append(cpu_cold)
            warm_cpu.append(cpu_warm)
            cold_it.append(sol.iterations)
            warm_it.append(sol2.iterations)
            per_iter.append(best_cold / max(sol.iterations, 1))
            ok_cold += sol.converged
            ok_warm += sol2.converged
        out["models"][model] = {
            "cold_s": {"median": statistics.median(cold_t), "max": max(cold_t)},
            "warm_s": {"median": statistics.median(warm_t), "max": max(warm_t)},
            # CPU time of this process: less sensitive than wall time to other load
            "cold_cpu_s": {"median": statistics.median(cold_cpu), "max": max(cold_cpu)},
            "warm_cpu_s": {"median": statistics.median(warm_cpu), "max": max(warm_cpu)},
            "cold_iterations": {"median": statistics.median(cold_it), "max": max(cold_it)},
            "warm_iterations": {"median": statistics.median(warm_it), "max": max(warm_it)},
            "converged_cold": f"{ok_cold}/5",
            "converged_warm": f"{ok_warm}/5",
            "ms_per_iteration_median": 1000 * statistics.median(per_iter),
        }
    if not args.no_grid:
        # grid refinement: end-point shift (mm) when doubling the intervals, max over postures
        fine = get_solver("bar", 2 * solver.nodes)
        grid = {}
        for model, w in MODELS.items():
            shifts = []
            for post in arm.POSTURES.values():
                a = solver.solve(w, subject, post.theta, post.duration)
                b = fine.solve(w, subject, post.theta, post.duration)
                shifts.append(1000 * float(np.hypot(*(np.subtract(a.endpoint, b.endpoint)))))
            grid[model] = {"max_mm": max(shifts), "median_mm": statistics.median(shifts)}
        out["grid_refinement"] = {"nodes": [solver.nodes, fine.nodes], "end_point_shift": grid}
    # exact |z| vs the paper's tanh(10 z) z, from the same solves (certificate report)
    smoothing = {}
    for model in ("energy", "hybrid"):
        shift, dcost = [], []
        for post in arm.POSTURES.values():
            rep = solver.solve(MODELS[model], subject, post.theta, post.duration).certificate[
                "energy_smoothing"
            ]
            shift.append(1000 * rep["endpoint_shift_m"])
            dcost.append(100 * rep["cost_relative_difference"])
        smoothing[model] = {
            "max_end_point_shift_mm": max(shift),
            "max_cost_difference_pct": max(dcost),
        }
    out["exact_vs_smoothed"] = smoothing
    # which IPOPT instances called compiled C (reachlab.ocp.compiled; REACHLAB_OCP_COMPILE)
    out["compiled_instances"] = {
        e: f"{sum(sib.compiled.values())}/{len(sib.compiled)}"
        for e, sib in solver._siblings.items()
    }
    out["load_average_1min_end"] = os.getloadavg()[0]
    json.dump(out, sys.stdout, indent=1)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
