"""Calibration of the IOC and its intervals on recordings reachlab did not make.

The sets come from the second generator (``tests/othergen``: its own arm model, a
multiple-shooting RK4 transcription on 50 uniform stages with exact |power| slacks, markers with
soft-tissue drift and 2 mm noise at 100–200 Hz, varying rest lengths and durations, occasional
gaps, TRC / plain CSV / Vicon Nexus CSV), written by ``bench/othergen_sets.py`` with a
``truth.json`` each.  Every set is read as a user's files are (``reachlab.analysis.load_trial``,
each format by its own conventions), fitted with the default method on all eight costs, then
assessed (bootstrap B at ``--level``; ``--profile``: the identifiability ranges).  Per set and
cost: the truth (the generator's mean contributions over its planned movements), the fit, the
confidence interval, its width and whether it covers the truth; a negative control (the pure
searched cost farthest from the truth: its contribution of 100 % must lie outside that cost's
interval, and with a profile its Φ above its own threshold).  Pooled: coverage and median width
per cost over the costs the truth uses (share ≥ 5 %) and over the others (absent costs, truth 0).

    nice .venv/bin/python bench/calibration.py SETS_DIR [--sets a,b] [--bootstrap 20]
        [--level 0.9] [--profile] [--processes 2] [--out FILE]

Prints JSON (``--out`` also writes it after every set).  Results and their story:
``bench/results/calibration_notes.md``.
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
DOMINANT = 0.2  # a share of the truth that makes a cost one of its dominant ones
sys.path.insert(0, str(ROOT))

from reachlab.analysis import load_trial  # noqa: E402
from reachlab.arm import Subject  # noqa: E402
from reachlab.costs import COST_NAMES  # noqa: E402
from reachlab.ioc import conditions_from_trials, group_by_posture, run_ioc  # noqa: E402
from reachlab.ioc.uncertainty.anchors import NOT_IDENTIFIABLE_SPAN  # noqa: E402
from reachlab.ioc.uncertainty.assess import assess  # noqa: E402

USED_SHARE = 0.05  # a cost the truth uses


def load_set(folder: Path) -> tuple[dict[str, Any], Subject, list[Any]]:
    """truth.json, the subject (its mass and height, the segment lengths the trials measure)
    and the conditions, grouped by start posture as ``reachlab ioc`` groups them."""
    truth = json.loads((folder / "truth.json").read_text())
    files = sorted(p for p in folder.iterdir() if p.suffix in (".trc", ".csv", ".c3d"))
    mass, height = truth["subject"]["mass_kg"], truth["subject"]["height_m"]
    prelim = Subject.from_anthropometry(mass, height)
    trials = [load_trial(p, subject=prelim) for p in files]
    upper = float(np.median([t.segment_lengths["upper_arm"] for t in trials]))
    fore = float(np.median([t.segment_lengths["forearm_hand"] for t in trials]))
    subject = Subject.from_anthropometry(
        mass, height, upper_arm_length=upper, forearm_hand_length=fore
    )
    labels = group_by_posture([t.theta0 for t in trials])
    return truth, subject, conditions_from_trials(trials, labels)


def fit_against_truth(folder: Path) -> dict[str, Any]:
    """The default fit of a set beside its truth: status, times, Φ1 of the fit and of the
    generating mix (m), the largest error (fraction) and both mean contributions by cost."""
    from reachlab.costs import weights_vector
    from reachlab.ioc.inner import InnerConfig, InnerEvaluator
    from reachlab.ioc.metrics import Phi1

    truth, subject, conds = load_set(folder)
    ev = InnerEvaluator(subject, conds, [Phi1(c.paths) for c in conds], InnerConfig())
    truth_phi = float(np.mean([r.phi for r in ev.solve_all(weights_vector(weights=truth["mix"]))]))
    t0 = time.perf_counter()
    fit = run_ioc(subject, conds, processes=2)
    shares = dict(zip(COST_NAMES, fit.mean_contributions().tolist(), strict=True))
    true = {n: float(truth["mean_contributions"].get(n, 0.0)) for n in COST_NAMES}
    return {
        "status": fit.status, "fit_s": time.perf_counter() - t0, "fit_phi": fit.phi,
        "truth_phi": truth_phi, "max_error": max(abs(shares[n] - true[n]) for n in COST_NAMES),
        "fit": shares, "truth": true,
    }  # fmt: skip


def calibrate_set(folder: Path, args: argparse.Namespace) -> dict[str, Any]:
    truth, subject, conds = load_set(folder)
    t0 = time.perf_counter()
    fit = run_ioc(subject, conds, processes=args.processes)
    fit_s = time.perf_counter() - t0
    shares = dict(zip(COST_NAMES, fit.mean_contributions().tolist(), strict=True))
    t1 = time.perf_counter()
    rep = assess(
        subject, conds, fit, bootstrap=args.bootstrap, level=args.level, profile=args.profile,
        processes=args.processes, seed=args.seed, bias=args.bias,
    )  # fmt: skip
    assess_s = time.perf_counter() - t1
    bias = rep.get("bias", {})
    unc, ident = rep.get("uncertainty", {}), rep.get("identifiability")
    true = {n: float(truth["mean_contributions"].get(n, 0.0)) for n in COST_NAMES}
    per_cost = {}
    for n in COST_NAMES:
        iv = unc.get("contributions", {}).get(n)
        entry: dict[str, Any] = {"truth": true[n], "fit": shares[n], "used": true[n] >= USED_SHARE}
        if iv is not None:
            entry.update(
                low=iv["low"], high=iv["high"], median=iv["median"], width=iv["high"] - iv["low"],
                covered=bool(iv["low"] - 1e-9 <= true[n] <= iv["high"] + 1e-9),
            )  # fmt: skip
        bc = bias.get("intervals", {}).get(n)
        if bc is not None:  # corrected for the fit's bias (reachlab.ioc.uncertainty.bias)
            entry.update(
                bias=bias["estimate"][n], corrected=bc["estimate"], corrected_low=bc["low"],
                corrected_high=bc["high"], corrected_width=bc["high"] - bc["low"],
                corrected_covered=bool(bc["low"] - 1e-9 <= true[n] <= bc["high"] + 1e-9),
            )  # fmt: skip
        if ident is not None and isinstance(ident.get(n), dict) and ident[n].get("searched"):
            entry["identifiability"] = [ident[n]["min"], ident[n]["max"]]
            entry["in_identifiability_range"] = bool(
                ident[n]["min"] - 1e-9 <= true[n] <= ident[n]["max"] + 1e-9
            )
        per_cost[n] = entry
    # negative control: the pure cost farthest from the truth (least used by it)
    wrong = min(COST_NAMES, key=lambda n: true[n])
    control: dict[str, Any] = {"mix": f"pure {wrong}"}
    if "contributions" in unc:
        iv = unc["contributions"][wrong]
        control["excluded_by_interval"] = bool(iv["high"] < 1.0 - 1e-9)
    return {
        "set": folder.name,
        "mix": truth["mix"],
        "format": truth["format"],
        "rate_hz": truth["rate_hz"],
        "fit": {
            "status": fit.status, "detail": fit.status_detail, "phi_mm": 1e3 * fit.phi,
            "wall_s": fit_s, "n_solves": fit.n_solves, "iterations": fit.outer_iterations,
        },
        "max_error_pp": 100 * max(abs(shares[n] - true[n]) for n in COST_NAMES),
        "dominant_right": max(true, key=true.__getitem__) == max(shares, key=shares.__getitem__),
        "assess_wall_s": assess_s,
        "bootstrap": {k: unc.get(k) for k in ("bootstrap", "used", "status", "level")},
        "bias": {k: bias.get(k) for k in ("simulations", "used", "status", "notes")}
        | {"fits": [_bias_row(f) for f in bias.get("fits", [])]},
        "corrected_max_error_pp": 100 * max(abs(bias["corrected"][n] - true[n]) for n in COST_NAMES)
        if "corrected" in bias
        else None,
        # each refit's end, to see how far the refits travel from the fit and whether they stop
        "resamples": [_resample_row(r) for r in unc.get("resamples", [])],
        "costs": per_cost,
        "negative_control": control,
    }


def _bias_row(f: dict[str, Any]) -> dict[str, Any]:
    return {
        "status": f["status"],
        "phi_mm": None if f["phi"] is None else 1e3 * f["phi"],
        "contributions": dict(zip(COST_NAMES, f["mean_contributions"] or [], strict=False)),
    }


def _resample_row(r: dict[str, Any]) -> dict[str, Any]:
    return {
        "status": r["status"],
        "iterations": r["iterations"],
        "phi_mm": 1e3 * r["phi"],
        "contributions": dict(zip(COST_NAMES, r["mean_contributions"], strict=True)),
    }


def identifiable(cost: dict[str, Any]) -> bool | None:
    """What the identifiability analysis (``--profile``) says of a cost: its range spans less
    than NOT_IDENTIFIABLE_SPAN (None without the analysis)."""
    r = cost.get("identifiability")
    return None if r is None else bool(r[1] - r[0] < NOT_IDENTIFIABLE_SPAN)


def dominant_set_right(costs: dict[str, dict[str, Any]]) -> bool:
    """The costs carrying ≥ DOMINANT of the truth are the fit's largest as many (a 50/50 mix
    has a dominant pair, and which of its two the fit puts first is a coin's toss)."""
    truth = {n: c["truth"] for n, c in costs.items() if c["truth"] >= DOMINANT}
    largest = sorted(costs, key=lambda n: costs[n]["fit"], reverse=True)[: len(truth)]
    return set(largest) == set(truth)


def pooled(results: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    # the target: used costs that the identifiability analysis calls identifiable
    for kind in ("used", "absent", "used_identifiable"):
        rows: dict[str, list[dict]] = {}
        for r in results:
            for n, c in r["costs"].items():
                if "covered" not in c or c["used"] != (kind != "absent"):
                    continue
                if kind == "used_identifiable" and identifiable(c) is not True:
                    continue
                rows.setdefault(n, []).append(c)
        out[kind] = {
            n: {
                "covered": sum(c["covered"] for c in cs),
                "n": len(cs),
                "median_width_pp": 100 * statistics.median(c["width"] for c in cs),
            }
            | (
                {
                    "corrected_covered": sum(c["corrected_covered"] for c in cs),
                    "corrected_median_width_pp": 100
                    * statistics.median(c["corrected_width"] for c in cs),
                }
                if all("corrected_covered" in c for c in cs)
                else {}
            )
            for n, cs in rows.items()
        }
    out["fits_converged"] = sum(r["fit"]["status"] == "converged" for r in results)
    out["within_10pp"] = sum(r["max_error_pp"] <= 10 for r in results)
    out["within_5pp"] = sum(r["max_error_pp"] <= 5 for r in results)
    corrected = [e for r in results if (e := r.get("corrected_max_error_pp")) is not None]
    if corrected:
        out["corrected_within_10pp"] = sum(e <= 10 for e in corrected)
        out["corrected_within_5pp"] = sum(e <= 5 for e in corrected)
    out["dominant_right"] = sum(r["dominant_right"] for r in results)
    out["dominant_set_right"] = sum(dominant_set_right(r["costs"]) for r in results)
    out["negative_controls_excluded"] = sum(
        bool(r["negative_control"].get("excluded_by_interval")) for r in results
    )
    out["sets"] = len(results)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sets_dir", type=Path, help="folder of sets (bench/othergen_sets.py)")
    ap.add_argument("--sets", help="comma-separated set names (default: every set there)")
    ap.add_argument("--bootstrap", type=int, default=20)
    ap.add_argument("--level", type=float, default=0.9)
    ap.add_argument("--profile", action="store_true")
    ap.add_argument("--processes", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--bias", type=int, default=0, help="simulations of the bias check (0: none)")
    ap.add_argument("--out", type=Path)
    ap.add_argument(
        "--pool", type=Path, nargs="+", metavar="JSON",
        help="no runs: merge these outputs' sets (the later run of a set wins) and pool them",
    )  # fmt: skip
    args = ap.parse_args()
    if args.pool:
        runs = [json.loads(f.read_text()) for f in args.pool]
        merged = {r["set"]: r for run in runs for r in run["sets"]}
        out = {
            "benchmark": "calibration_othergen",
            "merged_from": [str(f) for f in args.pool],
            "load_average_1min": [r["load_average_1min"] for r in runs],
            "level": runs[0]["level"], "bootstrap": runs[0]["bootstrap"],
            "profile": [r["profile"] for r in runs],
            "wall_s": sum(r["wall_s"] for r in runs),
            "pooled": pooled(list(merged.values())),
            "sets": list(merged.values()),
        }  # fmt: skip
        if args.out:
            args.out.write_text(json.dumps(out, indent=1))
        _print(out)
        return
    names = args.sets.split(",") if args.sets else sorted(
        p.name for p in args.sets_dir.iterdir() if (p / "truth.json").exists()
    )  # fmt: skip
    results = []
    t0 = time.perf_counter()
    for name in names:
        results.append(calibrate_set(args.sets_dir / name, args))
        out = {
            "benchmark": "calibration_othergen",
            "load_average_1min": os.getloadavg()[0],
            "level": args.level,
            "bootstrap": args.bootstrap,
            "profile": args.profile,
            "wall_s": time.perf_counter() - t0,
            "pooled": pooled(results),
            "sets": results,
        }
        if args.out:
            args.out.write_text(json.dumps(out, indent=1))
    _print(out)


def _print(out: dict[str, Any]) -> None:
    json.dump(out, sys.stdout, indent=1)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
