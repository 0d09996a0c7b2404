"""Does the recommended design identify a cost mix better than the paper's five postures?

Validated by simulation on recordings reachlab did not make.  Per pair of rival mixes:

1. a pilot: the second generator (``tests/othergen``: its own arm model and transcription, 2 mm
   marker noise, soft-tissue drift, ±3° start and ±5 % duration jitter) records the truth (the
   pair's first mix) from the paper's five postures; its residuals give the noise model, and a
   fast IOC of it the model-error floor (``Noise.from_fit``), as a lab would measure them on
   pilot data;
2. ``reachlab.design.design`` ranks the workspace grid with that noise and recommends
   ``--conditions`` starts for ``--budget`` trials;
3. for each replicate seed, the generator records the truth under the recommended design and
   under the paper's five postures with the same number of trials (budget / 5 each), both read
   as a user's files (``bench.calibration.load_set``) and fitted with the fast IOC on the pair's
   costs, then bootstrapped (B = ``--bootstrap``, level 0.9);
4. per design, two estimands: (a) what the IOC reports, each searched cost's mean contribution
   over the design's own conditions (its truth: the generator's contributions over its planned
   movements of that design); (b) the one the design predicts, the same for both designs: the
   mean contribution at the paper's five postures (Table 2 durations) of the fitted weights,
   each bootstrap resample's weights solved there (its truth: the generator's own plans of the
   true mix there).  Per cost: the 90 % interval, its width, whether it covers the truth, and
   the predicted width beside it.

    nice .venv/bin/python bench/design.py [--pairs A,B] [--replicates 3] [--bootstrap 20]
        [--budget 15] [--conditions 3] [--out bench/results/design_<commit>.json]

Prints JSON (``--out`` also writes it after every set).  Sets go to ``--sets-dir``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.calibration import load_set  # noqa: E402
from reachlab.costs import COST_NAMES  # noqa: E402
from reachlab.design import Noise, design, paper_candidates, workspace_grid  # noqa: E402
from reachlab.ioc import run_ioc  # noqa: E402
from reachlab.ioc.measured import predict as measured_prediction  # noqa: E402
from reachlab.ioc.uncertainty.bootstrap import (  # noqa: E402
    aggregate_bootstrap,
    bootstrap_resamples,
    bootstrap_setup,
)
from reachlab.ocp import get_solver  # noqa: E402
from tests.othergen.sets import make_set, mean_contributions  # noqa: E402

# name: (rivals, the truth recorded); SI weights
PAIRS: dict[str, tuple[dict[str, dict[str, float]], str]] = {
    "A": (
        {
            "hybrid": {"angle_acceleration": 0.1, "energy": 1.0},
            "angle_jerk+energy": {"angle_jerk": 0.0015, "energy": 1.0},
        },
        "hybrid",
    ),
    "B": (
        {"angle_jerk": {"angle_jerk": 1.0}, "angle_acceleration": {"angle_acceleration": 1.0}},
        "angle_jerk",
    ),
    "C": (
        {
            "angle_jerk+energy": {"angle_jerk": 0.0015, "energy": 1.0},
            "hybrid": {"angle_acceleration": 0.1, "energy": 1.0},
        },
        "angle_jerk+energy",
    ),
}
SUBJECT = (70.0, 1.76)


def searched_of(rivals: dict[str, dict[str, float]]) -> list[str]:
    """The costs some rival uses, as ``reachlab.design`` searches them."""
    return [c for c in COST_NAMES if any(m.get(c, 0) > 0 for m in rivals.values())]


def reference_contributions(subject: Any, weights: np.ndarray, warm: dict) -> np.ndarray:
    """Mean contributions of a mix over the paper's five postures (reachlab's OCP, planned)."""
    solver = get_solver("bar")
    shares = []
    for c in paper_candidates():
        sol = solver.solve(weights, subject, np.array(c.theta0), c.duration,
                           warm_start=warm.get(c.name))  # fmt: skip
        if not sol.converged:
            return np.full(len(COST_NAMES), np.nan)
        warm[c.name] = sol
        shares.append(sol.contributions)
    return np.mean(shares, axis=0)


def _entry(true: float, fit: float, low: float, high: float) -> dict[str, Any]:
    return {
        "truth": true, "fit": fit, "low": low, "high": high, "width": high - low,
        "covered": bool(low - 1e-9 <= true <= high + 1e-9),
    }  # fmt: skip


def fit_set(
    folder: Path, searched: list[str], bootstrap: int, seed: int, reference_truth: dict
) -> dict[str, Any]:
    """The fast IOC on the searched costs and its bootstrap intervals, against the truths."""
    truth, subject, conds = load_set(folder)
    t0 = time.perf_counter()
    fit = run_ioc(subject, conds, costs=searched)
    fit_s = time.perf_counter() - t0
    res = bootstrap_resamples(bootstrap_setup(subject, conds, fit), range(bootstrap), seed=seed)
    unc = aggregate_bootstrap(res, level=0.9, requested=bootstrap, seed=seed)
    shares = dict(zip(COST_NAMES, fit.mean_contributions().tolist(), strict=True))
    own = {}
    for n in searched:
        iv = unc.get("contributions", {}).get(n)
        if iv is not None:
            true = float(truth["mean_contributions"].get(n, 0.0))
            own[n] = _entry(true, shares[n], iv["low"], iv["high"])
    # (b) the common estimand: contributions at the paper's postures of each resample's weights
    warm: dict = {}
    ref_fit = reference_contributions(subject, fit.weights, warm)
    ref = np.array([reference_contributions(subject, np.array(r["weights"]), warm)
                    for r in res if r["status"] != "failed"])  # fmt: skip
    ref = ref[np.isfinite(ref).all(axis=1)]
    pct = unc.get("percentile_level", 0.9)
    common = {}
    for n in searched:
        i = COST_NAMES.index(n)
        lo, hi = np.quantile(ref[:, i], [(1 - pct) / 2, (1 + pct) / 2])
        common[n] = _entry(reference_truth[n], float(ref_fit[i]), float(lo), float(hi))
    return {
        "set": folder.name,
        "conditions": {c.name: len(c.paths) for c in conds},
        "fit": {"status": fit.status, "phi_mm": 1e3 * fit.phi, "wall_s": round(fit_s, 1)},
        "bootstrap": {k: unc.get(k) for k in ("bootstrap", "used", "status")},
        "reference_resamples": len(ref),
        "wall_s": round(time.perf_counter() - t0, 1),
        "own_conditions": own,
        "paper_postures": common,
    }


def summary(rows: list[dict[str, Any]], searched: list[str], key: str) -> dict[str, Any]:
    out = {}
    for n in searched:
        cs = [r[key][n] for r in rows if n in r[key]]
        if not cs:
            continue
        out[n] = {
            "covered": sum(c["covered"] for c in cs),
            "n": len(cs),
            "median_width_pp": round(100 * statistics.median(c["width"] for c in cs), 2),
            "median_abs_error_pp": round(
                100 * statistics.median(abs(c["fit"] - c["truth"]) for c in cs), 2
            ),
        }
    return out


def run_pair(name: str, args: argparse.Namespace, report: dict[str, Any]) -> None:
    rivals, truth_name = PAIRS[name]
    mix = rivals[truth_name]
    entry: dict[str, Any] = {"rivals": rivals, "truth": truth_name}
    report["pairs"][name] = entry
    trials_paper = args.budget // 5
    sets = args.sets_dir
    # 1. pilot: the paper's design, first seed, gives the noise
    pilot = make_set(
        sets / f"{name}_paper_{args.seed}", mix, subject=SUBJECT, trials=trials_paper,
        seed=args.seed,
    )  # fmt: skip
    _, subject, pilot_conds = load_set(pilot)
    noise = Noise.from_conditions(pilot_conds)
    if args.floor:
        pilot_fit = run_ioc(subject, pilot_conds, costs=searched_of(rivals))
        solver = get_solver("bar")
        predicted = {
            c.name: measured_prediction(solver, pilot_fit.weights, subject, c)[1]
            for c in pilot_conds
        }
        noise = Noise.from_fit(pilot_conds, predicted)
    # 2. the design
    t0 = time.perf_counter()
    rep = design(
        rivals, subject, workspace_grid(subject), budget=args.budget,
        n_conditions=args.conditions, min_trials=args.min_trials, noise=noise,
        compare=paper_candidates(),
    )  # fmt: skip
    entry["design_wall_s"] = round(time.perf_counter() - t0, 1)
    entry["noise"] = noise.to_dict()
    entry["searched"] = rep["searched"]
    entry["ranking_top5"] = [
        {k: r[k] for k in ("name", "theta0_deg", "predicted_rms_width_if_all_here")}
        for r in rep["ranking"][:5]
    ]
    entry["ranking_bottom3"] = [
        {k: r[k] for k in ("name", "theta0_deg", "predicted_rms_width_if_all_here")}
        for r in rep["ranking"] if r["converged"]
    ][-3:]  # fmt: skip
    designs = {"recommended": rep["recommended"], "paper": rep["compared"]}
    entry["predicted"] = {
        k: {
            "conditions": {c["name"]: c["trials"] for c in d["conditions"]},
            "widths_pp": {
                n: round(100 * v["predicted_width"], 2)
                for n, v in d["predicted"][truth_name].items()
            },
            "rival_separation_sds": {k2: round(v["sds_apart"], 2)
                                     for k2, v in d["rival_separation"].items()},
        }
        for k, d in designs.items()
    }  # fmt: skip
    starts = {
        c["name"]: (tuple(c["theta0_deg"]), c["duration_s"])
        for c in rep["recommended"]["conditions"]
    }
    alloc = {c["name"]: c["trials"] for c in rep["recommended"]["conditions"]}
    entry["reference_truth"] = mean_contributions(mix, subject=SUBJECT)
    entry["replicates"] = {"recommended": [], "paper": []}
    for k in range(args.replicates):
        seed = args.seed + args.first_replicate + k
        folders = {
            "paper": make_set(
                sets / f"{name}_paper_{seed}", mix, subject=SUBJECT, trials=trials_paper,
                seed=seed,
            ),
            "recommended": make_set(
                sets / f"{name}_recommended_{seed}", mix, subject=SUBJECT, starts=starts,
                trials_per=alloc, seed=seed,
            ),
        }  # fmt: skip
        for kind, folder in folders.items():
            row = fit_set(folder, rep["searched"], args.bootstrap, seed, entry["reference_truth"])
            entry["replicates"][kind].append(row)
            print(json.dumps({name: {kind: row}}), file=sys.stderr, flush=True)
            entry["summary"] = {
                est: {kd: summary(rows, rep["searched"], est)
                      for kd, rows in entry["replicates"].items()}
                for est in ("paper_postures", "own_conditions")
            }  # fmt: skip
            report["load_average_1min"] = os.getloadavg()[0]
            if args.out:
                args.out.write_text(json.dumps(report, indent=1))


def pool(paths: list[Path]) -> dict[str, Any]:
    """The replicates of several runs of the same pairs, summarised together (with the
    predicted widths of the first run's design, and whether the runs' designs agree)."""
    runs = [json.loads(p.read_text()) for p in paths]
    out: dict[str, Any] = {"benchmark": "design_pooled", "runs": [str(p) for p in paths]}
    for name in runs[0]["pairs"]:
        entries = [r["pairs"][name] for r in runs if name in r["pairs"]]
        reps = {
            k: [row for e in entries for row in e["replicates"][k]]
            for k in ("recommended", "paper")
        }
        designs = [e["predicted"]["recommended"]["conditions"] for e in entries]
        out[name] = {
            "truth": entries[0]["truth"],
            "predicted": entries[0]["predicted"],
            "same_design_in_every_run": all(d == designs[0] for d in designs),
            "replicates": {k: len(v) for k, v in reps.items()},
            "summary": {
                est: {k: summary(rows, entries[0]["searched"], est) for k, rows in reps.items()}
                for est in ("paper_postures", "own_conditions")
            },
        }  # fmt: skip
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--pool",
        nargs="+",
        type=Path,
        metavar="RESULT",
        help="summarise the replicates of these result files together; run nothing",
    )
    ap.add_argument("--pairs", default="A,B,C")
    ap.add_argument("--replicates", type=int, default=3)
    ap.add_argument(
        "--first-replicate", type=int, default=0,
        help="replicate seeds from --seed + this (more replicates of the same pilot's design)",
    )  # fmt: skip
    ap.add_argument("--bootstrap", type=int, default=20)
    ap.add_argument("--budget", type=int, default=15)
    ap.add_argument("--conditions", type=int, default=5)
    ap.add_argument(
        "--no-floor", dest="floor", action="store_false",
        help="noise only (no model-error floor from a pilot fit)",
    )  # fmt: skip
    ap.add_argument("--min-trials", type=int, default=3)
    ap.add_argument("--seed", type=int, default=27)
    ap.add_argument("--sets-dir", type=Path, default=Path("/tmp/design_sets"))
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()
    if args.pool:
        json.dump(pool(args.pool), sys.stdout, indent=1)
        sys.stdout.write("\n")
        return
    report: dict[str, Any] = {
        "benchmark": "design_recommended_vs_paper",
        "budget": args.budget,
        "conditions": args.conditions,
        "min_trials": args.min_trials,
        "floor": args.floor,
        "replicate_seeds": [args.seed + args.first_replicate + k for k in range(args.replicates)],
        "bootstrap": args.bootstrap,
        "level": 0.9,
        "pairs": {},
    }
    t0 = time.perf_counter()
    for name in args.pairs.split(","):
        run_pair(name, args, report)
    report["wall_s"] = round(time.perf_counter() - t0, 1)
    if args.out:
        args.out.write_text(json.dumps(report, indent=1))
    json.dump(report, sys.stdout, indent=1)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
