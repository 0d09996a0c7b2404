"""Benchmark: the full synthetic study (IOC + model comparison per subject) with 1 and 2 workers.

Prints JSON: wall time per worker count, OCP solves per second, the share of failed solves, the
speed-up of 2 workers over 1, and the recovery of the generating mix.  Workers are processes
running ``reachlab.study.run_subject`` (what a Celery worker runs per subject).

    .venv/bin/python bench/study.py [--subjects 20] [--trials 20] [--workers 1,2]
        [--bootstrap B [--profile]] [--postures P1,...]

With --bootstrap every subject's fit is followed by B bootstrap resamples and the processing
bias (and with --profile the identifiability profile), as ``reachlab study --bootstrap``
runs them; issue 12's target: 20 subjects, B = 20, 2 workers ≤ 30 min.
Measured: 20 subjects × 5 postures × 20 trials, B = 20 with the processing bias, 2 workers
(not niced, the shared machine at load 1–4): 795 s wall (target ≤ 30 min), 1127 s CPU (56 s
per subject; median per subject: fit 6.5 s, bootstrap 49 s), synthesis 21 s before it.  At
load 9–14 (nice 10) 2 subjects took 553 s (60 s CPU per subject).  Again in the sixth session
(the engine of issue 16, the rank-quantile floor; load ≈ 1.7, not niced; bench/results/
study_20x20_b20_2workers_s6.json): **460 s wall**, 891 s CPU (44.5 s per subject; median per
subject: fit 4.7 s, bootstrap + bias 31.0 s), 2277 OCP solves, none failed.
Without the bootstrap (issue 16's target: 20 subjects ≤ 2 min on 2 workers, 2 workers ≥ 1.8×
one), after the sensitivity fix (bench/results/study_20x20_1and2workers_s5.json; a helper's
small runs beside it, load 1.9–2.2): 1 worker 168 s, 2 workers 113 s, 1.48×; 8.3 s CPU per
subject against 10.0 s.  Again on the quiet machine (…_s5_quiet.json, load ≤ 1.7): 1 worker
170 s, **2 workers 94 s, 1.82×** (last session 106 s and 1.80×).  Recovery of the
typical mixes 8/18 within 5 pp (10/18 before): of the 12 misses, 10 fit the recordings as well
as the truth or better (7 of 10 before).  The fits are better by Φ and further from the truth:
the search now finds the optimum of an objective the motion analysis's trimming biases
(reachlab.ioc.recording), which the bootstrap's processing bias and vertex gaps report.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import sys
import tempfile
import time

from reachlab.study import run_study_dir
from reachlab.synth import write_study


def _cpu() -> float:
    """CPU seconds of this process and its reaped children (the subject workers)."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def count_solves(study: dict) -> tuple[int, int]:
    solves = failed = 0
    for result in study["per_subject"].values():
        solves += int(result["ioc"].get("n_solves", 0))
        failed += int(result["ioc"].get("failed_solves", 0) or 0)
        for per_condition in result["compare"]["predicted"].values():
            for prediction in per_condition.values():
                solves += 1
                failed += not prediction["converged"]
    return solves, failed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--subjects", type=int, default=20)
    parser.add_argument("--trials", type=int, default=20)
    parser.add_argument("--workers", default="1,2")
    parser.add_argument("--method", default="fast", choices=("fast", "bilevel"))
    parser.add_argument("--bootstrap", type=int, default=0)
    parser.add_argument("--profile", action="store_true")
    parser.add_argument("--postures", default=None, help="comma-separated (default: all five)")
    args = parser.parse_args()
    uncertainty = {"bootstrap": args.bootstrap, "profile": args.profile} if args.bootstrap else None
    postures = {} if args.postures is None else {"postures": tuple(args.postures.split(","))}
    out: dict = {
        "subjects": args.subjects,
        "trials_per_condition": args.trials,
        "ioc_method": args.method,
        "bootstrap": args.bootstrap,
        "profile": args.profile,
        "postures": args.postures or "P1-P5",
        "runs": {},
    }
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        write_study(tmp, n_subjects=args.subjects, trials=args.trials, **postures)
        out["synthesis_s"] = time.perf_counter() - t0
        for workers in (int(w) for w in args.workers.split(",")):
            t0, cpu0 = time.perf_counter(), _cpu()
            study = run_study_dir(
                tmp, processes=workers, ioc_method=args.method, uncertainty=uncertainty
            )
            wall, cpu = time.perf_counter() - t0, _cpu() - cpu0
            solves, failed = count_solves(study)
            out["runs"][str(workers)] = {
                "wall_s": wall,
                # the work done, whatever else runs on the shared machine: on an idle one the
                # wall of a study is about CPU / workers
                "cpu_s": cpu,
                "cpu_s_per_subject": cpu / args.subjects,
                "ocp_solves": solves,
                "solves_per_s": solves / wall,
                "failed_share": failed / max(solves, 1),
                "load_average_1min_after": os.getloadavg()[0],
            }
            if uncertainty:
                per = [r["ioc"] for r in study["per_subject"].values()]
                out["runs"][str(workers)]["median_s_per_subject"] = {
                    k: statistics.median(
                        float((p.get(k) or {}).get("wall_time_s") or 0.0) for p in per
                    )
                    for k in ("uncertainty", "identifiability")
                } | {"ioc": statistics.median(p["wall_time_s"] for p in per)}
            rec = study.get("recovery", {})
            out["recovery"] = {
                k: rec.get(k)
                for k in (
                    "typical_recovered",
                    "typical_total",
                    "median_max_abs_difference_pp",
                    "missed",
                    "missed_fitting_as_well_as_truth",
                )
            }
            print(f"{workers} worker(s): {wall:.0f} s", file=sys.stderr)
    runs = out["runs"]
    if "1" in runs and "2" in runs:
        out["speedup_2_over_1"] = runs["1"]["wall_s"] / runs["2"]["wall_s"]
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
