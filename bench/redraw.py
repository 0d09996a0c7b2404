"""Is one synthetic subject's miss its trials' luck?  Its study draw, counterfactuals and redraws.

For one subject of ``reachlab synth`` (seed, mix, subject as in ``bench/calibration.py``), the
trials are drawn again exactly as ``write_study`` drew them (the same generator stream, the
files' own marker noise; the TRC round trip loses under 1e-6 mm, so no files are written), then
fitted as ``reachlab study`` does (fast IOC, bootstrap B, processing bias, vertex gaps,
profile).  Reported per draw: Φ1 of the generating mix above the optimum ("excess") against the
profile's floor (noise + processing), whether the reported interval of each cost
with a true share ≥ 5 % covers it, and the trials' mean end shift along the bar per condition
(the synth's N(0, endpoint_sd) draws, mm), with its projection ``z`` on a direction (``--ends``,
mm per condition; by default none): how many standard errors of the condition means the draw
moved the ends that way.  Draws: ``study`` (as written), ``study-ends-demeaned`` (the same draws
with each condition's end shifts de-meaned), then ``--redraws`` fresh draws of the same body
and nominal movements (trial noise seeds 11, 12, ...).

    .venv/bin/python bench/redraw.py [--seed 3031] [--mix angle_jerk] [--subject S03]
        [--redraws 12] [--first 11] [--ends 5.5,-4.5,-4.8] [--out FILE]

3031 S03, pure angle jerk (P1, P2, P4 × 10 trials, 4 searched costs, B = 10; nice 10, two
runs at once at load 2.6–3.0, ~45 s a draw): the study's draw is fitted as 97.7 % angle
acceleration with Φ1 5.11 mm, the truth 9.69 mm (excess 4.59 mm; P1 11.1, P2 4.1, P4 13.9 mm).
Its end shifts are +5.2, −1.6, −8.6 mm (P1, P2, P4; se of a mean 4.7 mm) where angle
acceleration's optimum ends +5.5, −4.5, −4.8 mm from angle jerk's: z = 1.9 along that
direction.  With those shifts de-meaned (all else equal) the excess is 1.49 mm, under its floor
1.79 mm, and the angle-jerk interval [0, 100 %] covers.  Noise-free recordings of the same
trials give the same excess (4.6 mm), so neither the marker noise, the files nor the onset
detection make it.  24 fresh draws: excess 0.12–3.59 mm (median 1.84), z −1.7…+1.5, corr(z,
excess) 0.54; the truth above the threshold (noise + processing floor, median 1.83 mm) in 9 of
24, the reported angle-jerk interval covering in 15 of 24 (62 %); fitted angle acceleration
median 88 %.  So the study's draw is the most unlucky of 25, but the angle-jerk shortfall of
this body is systematic: the processing gap at the angle-jerk vertex (≈ 1.0 mm) and the
bootstrap's noise floor (median 0.4 mm) are added, while the truth's excess is their combination
along the same direction (the end-height draws that look like angle acceleration add to the
trimming's pull towards it): with Φ locally quadratic the gaps combine as (√a + √b)², which
would put 23 of 25 draws (and the study's, 4.59 mm against 4.55 mm, not) under the floor (a
post-hoc count on Φ alone, not a coverage run).  The study row reproduces
``bench/calibration.py``'s Φ1 (5.106 and 9.692 mm); its floor there was 2.33 mm, here 1.90: the
energy vertex's gap, 1.50 mm from the TRC files (twice the same), 1.07 mm from these in-memory
markers, moves with the files' sub-micrometre rounding.  JSON: /work/notes/s03/ (fresh-*.json,
redraw-check.json).

Then (sixth session) each mix is judged with its own noise term and the floors are rank
quantiles (``reachlab.ioc.excess``; the same sizes, the same 24 fresh draws, seeds 11–34; nice
10, beside other runs, 24–80 s a draw): the reported angle-jerk interval covers the truth in
**22 of 24 (92 %; 62 % before)**, the truth above its own threshold in 2 (9 before).  Median
floor for the truth 3.37 mm (noise term 2.03 mm, against 1.10 mm at α*; processing 1.0–6.0 mm),
median excess 1.92 mm.  The study's own draw is still missed: excess 4.59 mm against 2.39 mm
(its truth's noise term, 1.32 mm, is no larger than α*'s: the resamples do not reach a shift of
1.9 standard errors).  JSON: bench/results/redraw_3031_S03_s6.json.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from reachlab.analysis import analyse_landmarks
from reachlab.arm import POSTURES, Subject, fingertip
from reachlab.compare import measured_condition
from reachlab.costs import COST_NAMES, weights_vector
from reachlab.ioc import run_ioc
from reachlab.ioc.uncertainty import assess
from reachlab.ocp import OcpSolution, get_solver
from reachlab.study import (
    _true_contributions,
    _uncertainty_check,
    generating_threshold,
    ioc_conditions,
)
from reachlab.synth import RATE_HZ, draw_subjects, markers_from_angles, trial_angles

SEARCHED = ["angle_jerk", "angle_acceleration", "geodesic", "energy"]


class Recorder:
    """A generator that records (or, given ``replay``, returns instead) its ``normal`` draws:
    ``trial_angles`` draws duration, end shift and start offset, in that order."""

    def __init__(self, rng: np.random.Generator, replay: list[Any] | None = None) -> None:
        self.rng, self.replay, self.drawn = rng, replay, []

    def normal(self, loc: float = 0.0, scale: float = 1.0, size: Any = None) -> Any:
        value = self.replay.pop(0) if self.replay is not None else self.rng.normal(loc, scale, size)
        self.drawn.append(value)
        return value


def analysed_trial(
    subject: Subject,
    nominal: OcpSolution,
    draws: list[Any] | None,
    rng: np.random.Generator,
    endpoint_sd: float,
    end_offset: float = 0.0,
) -> tuple[dict, list[Any], float]:
    """One trial as synth draws it (``draws`` replayed, the end shift moved by ``end_offset``),
    its markers with ``rng``'s noise, analysed; and the draws and the end shift (m)."""
    if draws is not None:
        draws = [draws[0], draws[1] - end_offset, draws[2]]
    rec = Recorder(rng, draws)
    _, theta = trial_angles(nominal, subject, rec, endpoint_sd=endpoint_sd)
    pos = markers_from_angles(subject, theta, rng, up="z") / 1e3
    a, _ = analyse_landmarks(
        {"shoulder": pos[:, 0], "elbow": pos[:, 1], "finger": pos[:, 3]}, RATE_HZ,
        subject=subject, up="z",
    )  # fmt: skip
    end = float(fingertip(subject, *theta[-1])[1] - nominal.hand[-1, 1])
    return a.to_dict(), rec.drawn, end


def fitted(subject: Subject, trials: dict[str, list[dict]], weights: dict, boot: int) -> dict:
    """The study's fit and assessment of these trials, against the generating ``weights`` (the
    truth's Φ and the outcome by reachlab.study's own private helpers: judged as ``aggregate``
    judges a subject)."""
    measured = [measured_condition(name, ts) for name, ts in trials.items()]
    conds = ioc_conditions(measured)
    fit = run_ioc(subject, conds, method="fast", costs=SEARCHED)
    ioc = fit.to_dict()
    ioc.update(assess(subject, conds, fit, bootstrap=boot, level=0.9, profile=True,
                      ioc_options={"costs": SEARCHED}))  # fmt: skip
    gen = _true_contributions(subject, measured, weights, "bar", "phi1")
    truth = {n: float(np.mean([c[n] for c in gen["contributions"].values()])) for n in COST_NAMES}
    per = ioc["contributions"]
    share = {n: float(np.mean([per[c].get(n, 0.0) for c in per])) for n in COST_NAMES}
    ident = ioc["identifiability"]
    # the truth's own threshold (its noise term: reachlab.ioc.excess), as the study judges it
    own = generating_threshold(ioc, conds, gen)
    threshold = ident["phi_threshold"] if own is None else own
    if own is not None:
        ident["generating_phi_threshold"] = own
    gap = max(abs(share[n] - truth[n]) for n in COST_NAMES)
    check = _uncertainty_check(ioc, truth, gen["phi"], gap <= 0.05)
    return {
        "phi_fit_mm": 1e3 * fit.phi,
        "phi_true_mm": 1e3 * gen["phi"],
        "excess_mm": 1e3 * (gen["phi"] - fit.phi),
        "floor_mm": 1e3 * (threshold - fit.phi),
        "floor_noise_mm": 1e3 * ident["phi_floor_noise"],
        "floor_noise_truth_mm": 1e3 * (threshold - fit.phi - ident["phi_floor_processing"]),
        "floor_processing_mm": 1e3 * ident["phi_floor_processing"],
        "fitted": {n: round(v, 4) for n, v in share.items() if v > 1e-3},
        "covers": {n: c for n, c in check.get("interval_covers", {}).items() if truth[n] >= 0.05},
        "outcome": check["outcome"],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=3031)
    ap.add_argument("--mix", default="angle_jerk")
    ap.add_argument("--subjects", type=int, default=3, help="the study's size (the stream)")
    ap.add_argument("--subject", default="S03")
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument("--postures", default="P1,P2,P4")
    ap.add_argument("--bootstrap", type=int, default=10)
    ap.add_argument("--redraws", type=int, default=12)
    ap.add_argument("--first", type=int, default=11, help="the first redraw's noise seed")
    ap.add_argument("--ends", help="mm per posture: the direction z is measured along")
    ap.add_argument("--out")
    args = ap.parse_args()
    postures = args.postures.split(",")
    solver = get_solver(target="bar")
    # write_study's stream: every subject before this one draws its trials first
    rng = np.random.default_rng(args.seed + 1)
    study: dict[str, list] = {p: [] for p in postures}
    body = None
    for synth in draw_subjects(args.subjects, seed=args.seed, model=args.mix):
        subject = Subject.from_anthropometry(synth.mass, synth.height)
        w = weights_vector(weights=synth.weights)
        for p in postures:
            nominal = solver.solve(w, subject, POSTURES[p].theta, POSTURES[p].duration)
            for _ in range(args.trials):
                if synth.name == args.subject:
                    state = rng.bit_generator.state  # the marker noise follows the draws
                    _, drawn, _ = analysed_trial(subject, nominal, None, rng, synth.endpoint_sd)
                    study[p].append((nominal, drawn, state))
                else:
                    _, theta = trial_angles(nominal, subject, rng, endpoint_sd=synth.endpoint_sd)
                    markers_from_angles(subject, theta, rng)
        if synth.name == args.subject:
            body = (synth, subject)
            break
    if body is None:
        raise SystemExit(f"no subject {args.subject} among {args.subjects}")
    synth, subject = body
    se = 1e3 * synth.endpoint_sd / np.sqrt(args.trials)
    direction = None if not args.ends else np.array([float(v) for v in args.ends.split(",")])

    def run(label: str, make: Any) -> dict:
        t0 = time.perf_counter()
        trials: dict[str, list[dict]] = {p: [] for p in postures}
        ends: dict[str, list[float]] = {p: [] for p in postures}
        for p in postures:
            for k in range(args.trials):
                tr, end = make(p, k)
                trials[p].append(tr)
                ends[p].append(1e3 * end)
        row = {"draw": label, "end_shift_mm": {p: float(np.mean(v)) for p, v in ends.items()}}
        if direction is not None:
            s = np.array(list(row["end_shift_mm"].values()))
            row["z"] = float(s @ direction / np.linalg.norm(direction) / se)
        row |= fitted(subject, trials, synth.weights, args.bootstrap)
        row["wall_s"] = time.perf_counter() - t0
        print(json.dumps(row), file=sys.stderr, flush=True)
        return row

    def replayed(demean: bool) -> Any:
        means = {p: float(np.mean([d[1] for _, d, _ in study[p]])) for p in postures}

        def make(p: str, k: int) -> tuple[dict, float]:
            nominal, drawn, state = study[p][k]
            g = np.random.default_rng()
            g.bit_generator.state = state
            g.normal(), g.normal(), g.normal(size=2)  # the trial's draws: its noise follows
            tr, _, end = analysed_trial(subject, nominal, list(drawn), g, synth.endpoint_sd,
                                        means[p] if demean else 0.0)  # fmt: skip
            return tr, end

        return make

    def fresh_draw(g: np.random.Generator) -> Any:
        def make(p: str, k: int) -> tuple[dict, float]:
            tr, _, end = analysed_trial(subject, study[p][k][0], None, g, synth.endpoint_sd)
            return tr, end

        return make

    rows = [run("study", replayed(False)), run("study-ends-demeaned", replayed(True))]
    for j in range(args.redraws):
        g = np.random.default_rng(args.first + j)
        rows.append(run(f"redraw-{args.first + j}", fresh_draw(g)))
        if args.out:
            Path(args.out).write_text(json.dumps(rows, indent=1) + "\n")
    fresh = rows[2:]
    out = {
        "benchmark": "redraw",
        "sizes": vars(args),
        "draws": rows,
        "redraws": {
            "n": len(fresh),
            "truth_above_floor": sum(r["excess_mm"] > r["floor_mm"] for r in fresh),
            "covered": {
                n: sum(r["covers"].get(n, False) for r in fresh)
                for n in (fresh[0]["covers"] if fresh else {})
            },
        },
    }
    if args.out:
        Path(args.out).write_text(json.dumps(out, indent=1) + "\n")
    json.dump(out, sys.stdout, indent=1)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
