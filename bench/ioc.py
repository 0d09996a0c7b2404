"""Benchmark of the inverse optimal control: one synthetic subject, five postures, all 8 costs.

Prints JSON: for the bi-level (paper) and the fast (sensitivity trust-region) methods, on one and
on two worker processes, the wall time, outer iterations, inner OCP solves, Φ1 reached and how
well the true cost contributions are recovered; and the ratios within this run: bi-level time
over fast time, and the fast method's time to reach the bi-level's final Φ ("at equal Φ").

    .venv/bin/python bench/ioc.py [--repeats N] [--max-evaluations N] [--quick]
    .venv/bin/python bench/ioc.py --bootstrap B [--profile] [--processes 2] [--quick]

--quick: three postures and three costs (a smoke run of a few seconds).

--bootstrap B: instead of the method comparison, the fast fit followed by what ``reachlab ioc
--bootstrap B [--profile]`` runs (``reachlab.ioc.uncertainty.assess.assess``) on ``--processes``
processes, with wall and CPU times.  Earlier sessions' figures: bench/results/ioc_notes.md.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from reachlab.arm import Subject
from reachlab.costs import COST_NAMES, MODELS
from reachlab.ioc import run_ioc
from reachlab.ioc.metrics import Phi1, time_normalised
from reachlab.ioc.synthetic import synthetic_conditions


def _cpu() -> float:
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def _time_to(history: list[dict], phi: float) -> float | None:
    for h in history:
        if h["best_phi"] is not None and h["best_phi"] <= phi:
            return h["time_s"]
    return None


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--max-evaluations", type=int, default=None)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--bootstrap", type=int, default=0)
    ap.add_argument("--profile", action="store_true")
    ap.add_argument("--processes", type=int, default=2)
    args = ap.parse_args()

    subject = Subject.from_anthropometry(70.0, 1.76)
    postures = ("P1", "P2", "P4") if args.quick else ("P1", "P2", "P3", "P4", "P5")
    costs = ("angle_acceleration", "energy", "geodesic") if args.quick else COST_NAMES
    t0 = time.perf_counter()
    conds, nominal = synthetic_conditions(
        subject, MODELS["hybrid"], postures, trials=20, noise_mm=2.0, endpoint_sd=0.003,
        posture_sd_deg=0.5, seed=1,
    )  # fmt: skip
    data_time = time.perf_counter() - t0
    true = {c.name: n.contributions for c, n in zip(conds, nominal, strict=True)}
    phis = [
        Phi1(c.paths).errors(time_normalised(n.t, n.hand)).phi
        for c, n in zip(conds, nominal, strict=True)
    ]
    phi_true = float(np.mean(phis))

    if args.bootstrap:
        _bench_uncertainty(args, subject, conds, costs, postures, phi_true)
        return
    runs: dict[str, dict] = {}
    for method in ("bilevel", "fast"):
        for processes in (1, 2):
            key = f"{method}_{processes}p"
            reps = []
            for _ in range(args.repeats):
                cpu0 = _cpu()
                res = run_ioc(
                    subject, conds, method=method, costs=costs, processes=processes,
                    max_evaluations=args.max_evaluations,
                )  # fmt: skip
                err = max(100 * float(np.max(np.abs(res.contributions[c] - true[c]))) for c in true)
                mean_err = 100 * float(
                    np.max(np.abs(res.mean_contributions() - np.mean(list(true.values()), axis=0)))
                )
                cpu = _cpu() - cpu0
                reps.append(
                    {
                        "wall_time_s": res.wall_time_s,
                        # CPU seconds of this process and its joined workers: the work done,
                        # independent of what else runs on the shared machine
                        "cpu_time_s": cpu,
                        "outer_iterations": res.outer_iterations,
                        "inner_solves": res.n_solves,
                        "phi": res.phi,
                        "status": res.status,
                        "contribution_error_pp_max": err,
                        "mean_contribution_error_pp": mean_err,
                        "mean_contributions": {
                            n: round(float(v), 4)
                            for n, v in zip(COST_NAMES, res.mean_contributions(), strict=True)
                            if v > 1e-4
                        },
                        "basin_checks": res.basin_checks,
                        "basin_jumps": res.basin_jumps,
                        "failed_solves": res.failed_solves,
                        "history": [(h["time_s"], h["best_phi"]) for h in res.history],
                    }
                )
            med = sorted(reps, key=lambda r: r["wall_time_s"])[len(reps) // 2]
            med = dict(med)
            med["wall_time_s_median"] = statistics.median(r["wall_time_s"] for r in reps)
            med["repeats"] = len(reps)
            runs[key] = med

    ratios = {}
    for p in (1, 2):
        b, f = runs[f"bilevel_{p}p"], runs[f"fast_{p}p"]
        hist = [{"time_s": t, "best_phi": v} for t, v in f["history"]]
        t_equal = _time_to(hist, b["phi"])
        ratios[f"bilevel_over_fast_wall_{p}p"] = b["wall_time_s_median"] / f["wall_time_s_median"]
        ratios[f"fast_time_to_bilevel_phi_{p}p_s"] = t_equal
        ratios[f"speedup_at_equal_phi_{p}p"] = (
            None if t_equal is None else b["wall_time_s_median"] / t_equal
        )
        ratios[f"fast_phi_over_bilevel_phi_{p}p"] = f["phi"] / b["phi"]
        ratios[f"solves_bilevel_over_fast_{p}p"] = b["inner_solves"] / f["inner_solves"]
    ratios["bilevel_over_fast_cpu_1p"] = (
        runs["bilevel_1p"]["cpu_time_s"] / runs["fast_1p"]["cpu_time_s"]
    )
    for p in ("bilevel", "fast"):
        ratios[f"{p}_two_process_speedup"] = (
            runs[f"{p}_1p"]["wall_time_s_median"] / runs[f"{p}_2p"]["wall_time_s_median"]
        )
    for r in runs.values():
        del r["history"]
    out = {
        "benchmark": "ioc",
        "load_average_1min": os.getloadavg()[0],
        "cpu_count": os.cpu_count(),
        "subject": {"mass": 70.0, "height": 1.76, "postures": list(postures), "trials": 20},
        "true_model": "hybrid (0.1 C3 + C7)",
        "true_mean_contributions": {
            n: round(float(v), 4)
            for n, v in zip(COST_NAMES, np.mean(list(true.values()), axis=0), strict=True)
            if v > 0
        },
        "searched_costs": list(costs),
        "phi_true_weights": phi_true,
        "data_generation_s": data_time,
        "runs": runs,
        "ratios": ratios,
        "targets": {"bilevel_1p_wall_s_max": 60.0, "fast_speedup_at_equal_phi_min": 5.0},
    }
    json.dump(out, sys.stdout, indent=1)
    sys.stdout.write("\n")


def _bench_uncertainty(args, subject, conds, costs, postures, phi_true) -> None:
    from reachlab.ioc.uncertainty.assess import assess

    cpu0 = _cpu()
    fit = run_ioc(subject, conds, method="fast", costs=costs, processes=args.processes)
    cpu1 = _cpu()
    t0 = time.perf_counter()
    # what `reachlab ioc --bootstrap B [--profile]` runs: the bootstrap, (the profile with its
    # anchors at the pure costs) and the reported intervals
    res = assess(
        subject, conds, fit, bootstrap=args.bootstrap, profile=args.profile,
        processes=args.processes,
    )  # fmt: skip
    total = time.perf_counter() - t0
    cpu2 = _cpu()
    unc = res["uncertainty"]
    boot_wall = unc["wall_time_s"]
    out: dict = {
        "benchmark": "ioc_uncertainty",
        "load_average_1min": os.getloadavg()[0],
        "cpu_count": os.cpu_count(),
        "postures": list(postures),
        "trials": 20,
        "searched_costs": list(costs),
        "processes": args.processes,
        "fit": {"wall_time_s": fit.wall_time_s, "n_solves": fit.n_solves, "phi": fit.phi},
        "phi_true_weights": phi_true,
        "bootstrap": {
            "resamples": args.bootstrap,
            "wall_s": boot_wall,
            "n_solves": unc["n_solves"],
            "solves_per_resample": unc["n_solves"] / args.bootstrap,
            "wall_s_per_resample": boot_wall / args.bootstrap,
            "extrapolated_wall_s_for_50": 50 * boot_wall / args.bootstrap,
            "phi_floor": unc.get("phi_floor"),
            "contributions": {
                n: iv for n, iv in unc.get("contributions", {}).items() if iv["high"] > 1e-4
            },
        },
        "assess_wall_s": total,
        "fit_plus_assess_wall_s": fit.wall_time_s + total,
        # CPU seconds of this process and its reaped workers: the work, whatever else runs on
        # the shared machine; on an idle machine the wall is about CPU / processes
        "fit_cpu_s": cpu1 - cpu0,
        "assess_cpu_s": cpu2 - cpu1,
        "targets": {"bootstrap_50_wall_s_max": 600.0, "profile_wall_s_max": 120.0},
    }
    ident = res.get("identifiability")
    if ident is not None and "wall_time_s" in ident:
        out["profile"] = {
            "wall_s": ident["wall_time_s"],
            "phi_floor": ident["phi_floor"],
            "verification_rounds": ident["verification_rounds"],
            "ranges": {n: [ident[n]["min"], ident[n]["max"]] for n in costs},
        }
    json.dump(out, sys.stdout, indent=1)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
