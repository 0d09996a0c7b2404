"""Calibration of "how sure are we?" on synthetic studies with known generating mixes.

For several mixes (the default study mix energy + angle acceleration with subject-to-subject
variation; pure energy: no angle acceleration; pure angle jerk: neither; pure angle
acceleration: no energy), ``reachlab synth`` writes a small study (marker files), ``reachlab
study`` fits every subject (fast method) with a bootstrap, the processing bias and the
identifiability profile, and the known truth is compared with them:

- coverage: the share of subjects whose true mean contribution lies inside the reported
  interval (``reachlab.ioc.uncertainty.reported_intervals``) at the given level, per cost with
  a true share ≥ 5 % (target ≥ 85 % at 0.9), and for comparison inside the plain bootstrap
  percentile interval (``percentile_covered``);
- interval widths (percentage points);
- the recovery outcomes: recovered (within 5 pp) / missed but not identifiable (the truth lies
  inside every identifiability range) / missed.

Prints JSON (``--out`` also writes it after every mix).  Sizes are small by default (the
machine is 2 shared cores).  Development used seeds 101 and 2027; the figures below are from
seeds the method was not developed on:

    .venv/bin/python bench/calibration.py [--subjects 3] [--trials 10] [--bootstrap 10]
        [--postures P1,P2,P4] [--mixes default,energy,angle_jerk,angle_acceleration]
        [--seed 3031] [--processes 2] [--out FILE]

Before (percentile intervals only, 9 subjects, seed 7): coverage angle jerk 0/3, angle
acceleration 0/3, energy 1/6.  Why: every resample is searched from the full-data optimum α*,
so the interval is the sampling spread around α*; but α* is biased.  (1) The motion analysis's
onset/offset trimming: noise-free recordings of a mix are fitted best by another one, and Φ of
the true mix sits 2–5 mm above the optimum's against a noise floor of 0.1–0.6 mm; (2) mixes the
data cannot tell apart (angle jerk ↔ angle acceleration ↔ geodesic); (3) local optima of the
fast search (pure energy: Φ fitted 47–54 mm where the truth has 23–25 mm).

Then (``reported_intervals``: the hull of the percentile interval, that interval shifted by −δ
the processing bias, the full-data estimate and the identifiability range whose floor adds the
processing gap at α*; seeds 3031 and 4049: 4 mixes × 3 subjects each, 3 postures × 10 trials, 4
searched costs, B = 10; 1364 s and 1014 s at load 5–14), coverage at 0.9 over 24 subjects:
angle acceleration 11/12 (92 %, median width 30.8 pp), energy 12/12 (100 %, 37.9 pp), angle
jerk 4/6 (67 %, 100.0 pp); outcomes 7 recovered, 14 missed but not identifiable, 3 missed.  In
the three misses (two pure angle-jerk subjects fitted as ≥ 92 % angle acceleration, one pure
angle-acceleration subject whose range stopped at 97.8 %) Φ of the truth lay above the
profile's threshold by 0.1–3.3 mm, or the profile did not reach it: the trimming's bias
differs across the simplex (it turns angle jerk into angle acceleration), so the gap at α*
does not bound the one at the truth.

Now (``vertex_gaps``, in ``after_bootstrap``): the processing gap is also measured at every pure
searched cost (its noise-free recordings, each edge scanned by plain solves and then refitted),
the floor's processing part is the largest of those and the one at α*, and every mix solved
there whose Φ on the subject's trials is under the threshold joins the profile's verified mixes.
Same seeds and sizes, on main with the sensitivity fix (4779d6a) merged; both seeds at once,
``--processes 1`` each, nice 10, load 0.5–2.0: 380 s and 380 s.  Coverage at 0.9 over 24
subjects:

    cost                 reported          median width   percentile alone   median width
    angle acceleration   12/12 (100 %)     42.9 pp         2/12              9.5 pp
    energy               12/12 (100 %)     70.0 pp         5/12             10.0 pp
    angle jerk            5/6  (83 %)     100.0 pp         0/6              10.6 pp

Outcomes: 7 recovered, 16 missed but not identifiable, 1 missed.  The target is met for angle
acceleration and energy and missed for angle jerk by one subject (5/6, 83 % against 85 %).
Before the merge (the old path Jacobian; load 1.6–2.6, 520 s and 531 s): angle acceleration
11/12 (36.6 pp), energy 12/12 (54.1 pp), angle jerk 5/6 (100 pp), the same angle-jerk miss and
one pure angle-acceleration subject of the same body (3031 S03) whose interval stopped at
99.6 %.  Newly covered: 4049 S03, pure angle jerk fitted as 92 % angle acceleration (by its fit,
one of the misses before): its Φ was under the threshold, but the profile's steps from α* did
not reach pure angle jerk; the vertex anchor does.  The miss left, 3031 S03 (pure angle jerk
fitted as 97.7 % angle acceleration): Φ of the truth 4.6 mm above the optimum against a floor of
2.3 mm (noise 0.83 + the largest gap, 1.5 mm at the energy vertex; 1.0 mm at the angle-jerk
one).  That excess is not the trimming: on noise-free recordings of pure angle jerk for that
subject the truth fits 1.0 mm better than α*, whether one recording at each condition's mean
start and duration or one per trial at its own; it sits in P1 and P4 (Φ of the truth 7.8 mm
above α*'s in each, spread over most trials, while in P2 it is 1.8 mm below), and fresh trials
of the same body drawn with synth's noise give 0.2–0.9 mm (a few draws; 24 give 0.1–3.6 mm,
below).  So something in that subject's recorded trials, which neither the bootstrap (resamples
around α*) nor a noise-free simulation reproduces: its end heights on the bar
(``bench/redraw.py``).  The files, the readers and the onset detection are exact (TRC round trip
under 1e-6 mm; the same trials drawn without marker noise give the same excess, 4.6 mm; onsets
and durations as on the noise-free trials, which the 5 % rule trims to 0.88 of the planned
duration).  The synth's end shifts along the bar (N(0, 15 mm) per trial) average +5.2, −1.6 and
−8.6 mm in P1, P2, P4 (se 4.7 mm), where angle acceleration's optimum ends +5.5, −4.5 and −4.8 mm
from angle jerk's: 1.9 se along angle acceleration's end heights.  The same draws with each
condition's end shifts de-meaned: excess 1.5 mm under a floor of 1.8 mm, the angle-jerk interval
0–100 % (covered).  Not a bug, but not only luck either: over 24 fresh draws of that body's
trials the truth lies above the threshold in 9 and its angle-jerk interval covers in 15 (62 %),
fitted angle acceleration median 88 %; the floor adds the angle-jerk vertex's processing gap
(≈ 1.0 mm) to a noise floor (median 0.4 mm) that the draws' excess (median 1.8 mm) exceeds,
since noise along the trimming's own direction adds to it (see ``bench/redraw.py``).

Per subject the vertex gaps took 9–15 s and the profile 2–12 s (one process; 11–26 s and 2–19 s
before the merge).  The gap at the angle-jerk vertex is 0.8–1.2 mm, at the angle-acceleration
vertex 0.5–2.5 mm, at the geodesic vertex 0, at the energy vertex 0.05–7.3 mm (its recordings
often do not match the measured start and duration); an interior mix can have the larger gap (α*
of the default mix: 2.8–12.6 mm).  The wider energy and angle-acceleration intervals are the
price of the larger floor.  Angle jerk's 100 pp widths say what the data say: from these
recordings it cannot be told from angle acceleration.  (An intermediate run, before the planned
duration of a simulated recording was bounded, measured 14.6 mm at one energy vertex and so
covered 3031 S03: an artefact, not counted.)  JSON: /work/notes/calib2-<seed>.json (merged),
calib2-<seed>-premerge.json.

Now (``reachlab.ioc.excess``, sixth session): two changes, both from first principles rather
than fitted to the misses.  (1) Each mix is judged with its own noise term: the excess of a
true α splits into its processing gap, a first-order part (the Φ difference between α and the
noise-free optimum moves with the noise: the end heights a draw of trials happens to share)
and the fit's local gain from the noise (the old floor); the bootstrap measures the last two
together for each α as the quantile of S_b(α) = [Φ_b(α) − min Φ_b] − [Φ(α) − Φ*], by
re-scoring paths already solved (no OCP solve).  At α* it is the old floor.  (2) Every
quantile of the floor is the ⌈(B + 1)·level⌉-th of the B values (``rank_quantile``: at B = 10
and level 0.9 the largest), which a fresh draw stays under with probability ≥ 0.9; the
interpolated quantile used before gives ≈ 0.83 at B = 10 (tests/ioc/test_excess.py measures
both).  Same sizes as above (4 mixes × 3 subjects, 3 postures × 10 trials, 4 searched costs,
B = 10), two seeds at once, one process each, nice 10, 413–444 s a seed.  On seeds the method
was never developed or looked at, **5051 and 6067**:

    cost                 reported          median width   percentile alone   median width
    angle acceleration   11/12 (92 %)      42.1 pp         0/12              9.4 pp
    energy               12/12 (100 %)     66.1 pp         6/12             11.2 pp
    angle jerk            6/6  (100 %)     97.4 pp         0/6              14.9 pp

outcomes 4 recovered, 19 missed but not identifiable, 1 missed.  The one interval that misses
(5051 S03 of the default mix: angle acceleration 39.5 % against [0, 38.75 %]) misses by 0.7 pp.
Angle jerk has the fewest subjects, so two more fresh seeds with only the pure angle-jerk and
angle-acceleration mixes (``--mixes angle_jerk,angle_acceleration``, **7079 and 8089**; one
after the other beside a ``bench/redraw.py`` run, 348 s and 225 s): angle jerk 6/6 (median width
100 pp), angle acceleration 6/6 (75.8 pp).  Over the four fresh seeds: **angle jerk 12/12, angle
acceleration 17/18 (94 %), energy 12/12**.
On 3031 and 4049 again (the seeds reported last time, and the subject whose miss led to this
change; so not an independent test): angle acceleration 12/12 (44.7 pp), energy 12/12
(56.3 pp), angle jerk 5/6 (100 pp): 3031 S03 is still missed (its draw is the most unlucky of
25 of that body, ``bench/redraw.py``), and no interval lost its coverage.  JSON:
bench/results/calibration_<seed>_s6.json.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from reachlab.costs import COST_NAMES
from reachlab.study import OUTCOMES, run_study_dir
from reachlab.synth import write_study

SEARCHED = ("angle_jerk", "angle_acceleration", "geodesic", "energy")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--subjects", type=int, default=3)
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument("--bootstrap", type=int, default=10)
    ap.add_argument("--level", type=float, default=0.9)
    ap.add_argument("--postures", default="P1,P2,P4")
    ap.add_argument("--mixes", default="default,energy,angle_jerk,angle_acceleration")
    ap.add_argument("--costs", default=",".join(SEARCHED))
    ap.add_argument("--processes", type=int, default=2)
    ap.add_argument("--no-profile", action="store_true")
    ap.add_argument(
        "--seed", type=int, default=3031, help="synth seed (develop and report on others)"
    )
    ap.add_argument("--out", help="also write the JSON here, updated after every mix")
    args = ap.parse_args()
    postures = tuple(args.postures.split(","))
    costs = args.costs.split(",")
    t_start = time.perf_counter()
    per_mix: dict = {}
    pooled: list[dict] = []
    with tempfile.TemporaryDirectory() as tmp:
        for mix in args.mixes.split(","):
            folder = Path(tmp) / mix
            t0 = time.perf_counter()
            write_study(
                folder, n_subjects=args.subjects, trials=args.trials, postures=postures,
                model=None if mix == "default" else mix, seed=args.seed,
            )  # fmt: skip
            synth_s = time.perf_counter() - t0
            study = run_study_dir(
                folder, processes=args.processes, ioc_method="fast", models=["hybrid"],
                ioc_options={"costs": costs},
                uncertainty={"bootstrap": args.bootstrap, "level": args.level,
                             "profile": not args.no_profile},
            )  # fmt: skip
            rec = study["recovery"]
            subjects = {}
            for name, r in rec["per_subject"].items():
                ioc = study["per_subject"][name]["ioc"]
                unc, ident = ioc.get("uncertainty", {}), ioc.get("identifiability", {})
                subjects[name] = {
                    "outcome": r["outcome"],
                    "max_abs_difference_pp": r["max_abs_difference_pp"],
                    "true": {
                        n: round(v, 4) for n, v in r["true_contributions"].items() if v > 1e-3
                    },
                    "fitted": {
                        n: round(v, 4) for n, v in study["contributions"][name].items() if v > 1e-3
                    },
                    "intervals": {
                        n: [round(iv["low"], 4), round(iv["high"], 4)]
                        for n, iv in unc.get("contributions", {}).items()
                        if iv["high"] > 1e-3 or r["true_contributions"][n] > 1e-3
                    },
                    "percentile_intervals": {
                        n: [
                            round(iv.get("percentile_low", iv["low"]), 4),
                            round(iv.get("percentile_high", iv["high"]), 4),
                        ]
                        for n, iv in unc.get("contributions", {}).items()
                        if iv["high"] > 1e-3 or r["true_contributions"][n] > 1e-3
                    },
                    "processing_bias": {
                        n: round(v, 4)
                        for n, v in unc.get("processing_bias", {}).get("contributions", {}).items()
                        if abs(v) > 1e-3
                    },
                    "processing_phi_gap": unc.get("processing_bias", {}).get("phi_gap"),
                    "ranges": {
                        n: [round(ident[n]["min"], 4), round(ident[n]["max"], 4)]
                        for n in COST_NAMES
                        if isinstance(ident.get(n), dict) and ident[n].get("searched")
                    },
                    "phi_floor": unc.get("phi_floor"),
                    # the profile's floor: noise + processing (the largest gap at α* and at
                    # the pure searched costs)
                    "phi_floor_processing": ident.get("phi_floor_processing"),
                    "phi_floor_processing_vertices": {
                        n: round(v, 6)
                        for n, v in ident.get("phi_floor_processing_vertices", {}).items()
                    },
                    "vertex_gaps_wall_s": unc.get("processing_bias", {})
                    .get("vertices", {})
                    .get("wall_time_s"),
                    "phi_true": r.get("phi_true"),
                    "phi_fitted": r.get("phi_fitted"),
                    "phi_threshold": ident.get("phi_threshold"),
                    # the truth's own (its noise term: reachlab.ioc.excess), what
                    # true_within_phi_floor compares with
                    "generating_phi_threshold": ident.get("generating_phi_threshold"),
                    "true_within_phi_floor": r.get("true_within_phi_floor"),
                    "resample_contributions": [
                        [round(v, 4) for v in x["mean_contributions"]]
                        for x in unc.get("resamples", [])
                        if "mean_contributions" in x
                    ],
                    "bootstrap_wall_s": unc.get("wall_time_s"),
                    "profile_wall_s": ident.get("wall_time_s"),
                    "ioc_wall_s": ioc.get("wall_time_s"),
                }
                # the plain bootstrap percentile interval, for comparison with the reported one
                r["percentile_covers"] = {
                    n: bool(
                        iv.get("percentile_low", iv["low"])
                        <= r["true_contributions"][n]
                        <= iv.get("percentile_high", iv["high"])
                    )
                    for n, iv in unc.get("contributions", {}).items()
                }
                pooled.append(r)
            per_mix[mix] = {
                "synthesis_s": synth_s,
                "study_wall_s": time.perf_counter() - t0 - synth_s,
                "outcomes": rec.get("outcomes"),
                "coverage": rec.get("coverage"),
                "subjects": subjects,
            }
            print(f"{mix}: done in {time.perf_counter() - t0:.0f} s", file=sys.stderr)
            if args.out:  # a long run keeps what it has measured
                partial = summary(args, pooled, per_mix, costs, postures, t_start)
                Path(args.out).write_text(json.dumps(partial, indent=1) + "\n")
    out = summary(args, pooled, per_mix, costs, postures, t_start)
    json.dump(out, sys.stdout, indent=1)
    sys.stdout.write("\n")


def summary(args, pooled, per_mix, costs, postures, t_start) -> dict:
    """Coverage, widths and outcomes over every subject so far."""
    coverage = {}
    for n in COST_NAMES:
        rel = [r for r in pooled if r["true_contributions"][n] >= 0.05 and "interval_covers" in r]
        if rel:
            hits = sum(r["interval_covers"][n] for r in rel)
            widths = sorted(r["interval_width_pp"][n] for r in rel)
            coverage[n] = {
                "percentile_covered": sum(r["percentile_covers"][n] for r in rel),
                "covered": hits,
                "subjects": len(rel),
                "share": hits / len(rel),
                "median_width_pp": widths[len(widths) // 2],
                "meets_85pct": hits / len(rel) >= 0.85,
            }
    outcomes = [r["outcome"] for r in pooled]
    return {
        "benchmark": "calibration",
        "load_average_1min": os.getloadavg()[0],
        "cpu_count": os.cpu_count(),
        "sizes": {
            "mixes": args.mixes.split(","),
            "subjects_per_mix": args.subjects,
            "trials": args.trials,
            "postures": list(postures),
            "bootstrap": args.bootstrap,
            "level": args.level,
            "searched_costs": costs,
            "profile": not args.no_profile,
            "seed": args.seed,
        },
        "coverage_true_share_ge_5pct": coverage,
        "outcomes": {k: outcomes.count(k) for k in OUTCOMES},
        "per_mix": per_mix,
        "wall_s": time.perf_counter() - t_start,
        "target": "coverage >= 0.85 at level 0.9 for every cost with true share >= 5 %",
    }


if __name__ == "__main__":
    main()
