"""``reachlab ioc --trials FILE...``: recover the cost mix of a subject's recorded reaches."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

from reachlab.arm import Subject
from reachlab.cli import write_json
from reachlab.cli.analyze import add_axis_arm_arguments
from reachlab.costs import COST_NAMES
from reachlab.errors import ParameterError
from reachlab.modes import Target


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "ioc",
        help="inverse optimal control: fit the cost weights to recorded reaches",
        description="Group the recordings into conditions by start posture (clusters of alike "
        "starts, named P1..P5 within 15° of one, else S1, S2, ...; or --condition), then find "
        "the weights of the eight costs whose optimal movements "
        "best reproduce them (bi-level as in the paper, or the fast sensitivity method).",
    )
    p.add_argument("--trials", nargs="+", required=True, metavar="FILE", help="recordings")
    p.add_argument("--static", help="static calibration trial (landmarks carried by clusters)")
    p.add_argument("--markers", help="marker map, e.g. shoulder=RSHO,elbow=...,finger=RFTP")
    p.add_argument("--height", type=float, required=True, help="subject height, m")
    p.add_argument("--mass", type=float, required=True, help="subject mass, kg")
    p.add_argument("--metric", choices=["phi1", "phi2"], default="phi1")
    p.add_argument(
        "--method", choices=["bilevel", "fast"], default="fast",
        help="fast (default: the exact path sensitivities, a trust region) or bilevel (the "
        "paper's derivative-free search, capped at its evaluation budget)",
    )  # fmt: skip
    p.add_argument(
        "--costs", default=",".join(COST_NAMES), help="costs to search, comma-separated (all 8)"
    )
    p.add_argument("--fixed", default="auto", help="cost fixed at x = 1 (auto: angle accel.)")
    p.add_argument("--rescaling", choices=["paper", "sensitivity"], default="paper")
    p.add_argument("--starts", type=int, default=1, help="r-start + random starts (1)")
    p.add_argument("--processes", type=int, default=1, help="worker processes (1)")
    p.add_argument("--max-evaluations", type=int, help="outer evaluations per start")
    p.add_argument("--nodes", type=int, help="collocation intervals of the inner OCP")
    p.add_argument(
        "--condition",
        action="append",
        default=[],
        metavar="FILE=LABEL,...",
        help="explicit condition of each file (instead of the nearest start posture)",
    )
    p.add_argument(
        "--target",
        choices=["bar", "point"],
        default="bar",
        help="the bar (paper) or each condition's mean measured end point",
    )
    p.add_argument("--bar-distance", type=float, help="bar distance from the shoulder, m")
    p.add_argument(
        "--no-parsimony",
        action="store_true",
        help="report the best mix even where the trials cannot tell it from the best pure cost",
    )
    p.add_argument(
        "--anthropometric",
        action="store_true",
        help="segment lengths from the height (default: measured, when the trials give them)",
    )
    add_axis_arm_arguments(p)
    add_uncertainty_arguments(p)
    p.add_argument("--json", action="store_true", help="print the full result as JSON")
    p.set_defaults(func=run)


def add_uncertainty_arguments(p: argparse.ArgumentParser) -> None:
    """--bootstrap / --level / --profile / --cross-validate (reachlab.ioc.uncertainty)."""
    g = p.add_argument_group("how sure are we (reachlab.ioc.uncertainty)")
    g.add_argument(
        "--bootstrap", type=int, default=0, metavar="B",
        help="B bootstrap resamples of the trials within each condition (fast method, "
        "warm-started at the optimum; parallel over --processes)",
    )  # fmt: skip
    g.add_argument("--level", type=float, default=0.9, help="interval level (0.9)")
    g.add_argument(
        "--profile", action="store_true",
        help="range of each contribution over the mixes within the bootstrap Φ floor of the "
        "optimum (runs 20 resamples when --bootstrap is not given)",
    )  # fmt: skip
    g.add_argument(
        "--cross-validate", action="store_true",
        help="leave each posture out, fit the rest, compare Φ1 on it with the single-cost models",
    )  # fmt: skip
    g.add_argument(
        "--bias", type=int, default=0, metavar="N",
        help="N recordings simulated at the fit (its plans, fresh marker noise) and fitted from "
        "scratch: the fit's bias, and the intervals corrected for it",
    )  # fmt: skip
    g.add_argument("--seed", type=int, default=0, help="seed of the bootstrap resamples (0)")


def uncertainty_options(args: argparse.Namespace) -> dict[str, Any]:
    """The ``uncertainty.assess.assess`` options the arguments ask for ({} for none)."""
    if args.bootstrap < 0 or (args.bootstrap == 1):
        raise ParameterError(f"--bootstrap needs at least 2 resamples, got {args.bootstrap}")
    if args.bias < 0 or args.bias == 1:
        raise ParameterError(f"--bias needs at least 2 simulations, got {args.bias}")
    if not 0 < args.level < 1:
        raise ParameterError(f"--level must be between 0 and 1, got {args.level}")
    if not (args.bootstrap or args.profile or args.cross_validate or args.bias):
        return {}
    return {
        "bootstrap": args.bootstrap, "level": args.level, "profile": args.profile,
        "cross_validate": args.cross_validate, "bias": args.bias, "seed": args.seed,
    }  # fmt: skip


def parse_mapping(items: list[str], files: list[str]) -> dict[str, str]:
    """FILE=LABEL pairs (comma-separated, repeatable) keyed by the given file argument."""
    out: dict[str, str] = {}
    for item in items:
        for pair in filter(None, (s.strip() for s in item.split(","))):
            if "=" not in pair:
                raise ParameterError(f"--condition expects FILE=LABEL, got {pair!r}")
            name, label = (s.strip() for s in pair.rsplit("=", 1))
            matches = [f for f in files if f == name or Path(f).name == name]
            if not matches:
                raise ParameterError(f"--condition names {name!r}, which is not among --trials")
            if not label:
                raise ParameterError(f"--condition gives {name!r} an empty label")
            for f in matches:
                out[f] = label
    return out


def _progress(msg: dict[str, Any]) -> None:
    sys.stderr.write(f"[{100 * msg['fraction']:5.1f} %] {msg['message']}\n")
    sys.stderr.flush()


def run(args: argparse.Namespace) -> int:
    from reachlab.analysis import load_trial
    from reachlab.ioc import conditions_from_trials, group_by_posture, run_ioc

    costs = [c.strip() for c in args.costs.split(",") if c.strip()]
    assessing = uncertainty_options(args)  # checked before any trial is read
    if assessing.get("profile") and args.metric != "phi1":
        raise ParameterError("--profile is defined on Φ1: use --metric phi1")
    mapping = parse_mapping(args.condition, args.trials)
    prelim = Subject.from_anthropometry(args.mass, args.height)
    trials = [
        load_trial(
            f,
            static=args.static,
            marker_map=args.markers,
            subject=prelim,
            bar_distance=args.bar_distance,
            up=args.up,
            arm=args.arm,
        )
        for f in args.trials
    ]
    subject = prelim
    if not args.anthropometric:
        ua = [t.segment_lengths.get("upper_arm") for t in trials]
        fh = [t.segment_lengths.get("forearm_hand") for t in trials]
        if all(v is not None for v in ua + fh):
            subject = Subject.from_anthropometry(
                args.mass, args.height, upper_arm_length=float(np.median(ua)),
                forearm_hand_length=float(np.median(fh)),
            )  # fmt: skip
    # a file without --condition takes its start-posture group (the service's rule too)
    unlabelled = [i for i, f in enumerate(args.trials) if not mapping.get(f)]
    found = group_by_posture([trials[i].theta0 for i in unlabelled])
    groups = dict(zip(unlabelled, found, strict=True))
    labels = [mapping.get(f) or groups[i] for i, f in enumerate(args.trials)]
    point = Target.of(args.target) is Target.POINT
    conditions = conditions_from_trials(trials, labels, point_to_point=point)
    for c in conditions:
        files = [f for f, lab in zip(args.trials, labels, strict=True) if lab == c.name]
        sys.stderr.write(
            f"condition {c.name}: {len(files)} trial(s), start "
            f"({np.degrees(c.theta0[0]):.0f}°, {np.degrees(c.theta0[1]):.0f}°), "
            f"T = {c.duration:.2f} s\n"
        )
    if assessing.get("cross_validate") and len(conditions) < 2:
        # refused before the fit, not after it
        raise ParameterError(
            f"--cross-validate leaves one posture out at a time: the trials form "
            f"{len(conditions)} condition ({conditions[0].name}); give trials from at least two "
            "start postures, or leave --cross-validate out"
        )
    result = run_ioc(
        subject,
        conditions,
        metric=args.metric,
        method=args.method,
        costs=costs,
        fixed=args.fixed,
        starts=args.starts,
        processes=args.processes,
        target=args.target,
        rescaling=args.rescaling,
        max_evaluations=args.max_evaluations,
        nodes=args.nodes,
        progress=_progress,
        parsimony=not args.no_parsimony,
    )
    out = result.to_dict()
    if assessing:
        from reachlab.ioc.uncertainty.assess import assess

        options = {"nodes": args.nodes, "max_evaluations": args.max_evaluations}
        out.update(
            assess(subject, conditions, result, **assessing, processes=args.processes,
                   ioc_options=options, progress=_progress)
        )  # fmt: skip
    out["subject"] = {"mass": subject.mass, "height": subject.height, "l1": subject.l1,
                      "l2": subject.l2}  # fmt: skip
    out["conditions"] = {
        c.name: {
            "files": [f for f, lab in zip(args.trials, labels, strict=True) if lab == c.name],
            "theta0_deg": np.degrees(c.theta0).tolist(),
            "duration": c.duration,
            "end_point": None if c.end_point is None else list(c.end_point),
        }
        for c in conditions
    }
    out["provenance"] = _provenance(args, labels, costs)
    code = 1 if result.status == "failed" else 0  # no weights at all: the command failed
    if args.json:
        write_json(out)
        return code
    print(f"{result.method} IOC ({result.metric}): {result.status}, Φ = {result.phi:.5g}")
    if not result.converged:
        print(f"not converged: {result.status_detail}")
    print(
        f"{result.outer_iterations} outer evaluations, {result.n_solves} OCP solves, "
        f"{result.wall_time_s:.1f} s"
    )
    print("weights (normalised):")
    for name, w in out["weights_normalised"].items():
        share = out["mean_contributions"][name]
        print(f"  {name:20s} {w:10.4g}   mean contribution {100 * (share or 0):5.1f} %")
    print("per condition: E_Cart, E_Curv (cm)")
    for name in result.e_cart:
        print(f"  {name}: {100 * result.e_cart[name]:.2f}, {100 * result.e_curv[name]:.2f}")
    print(f"Table 3 error: {100 * result.table3_error:.2f} cm")
    for note in result.notes:
        print(f"note: {note}")
    _print_assessment(out)
    return code


def identifiability_words(ident: dict[str, Any]) -> list[str]:
    """What the identifiability ranges say, in words (``not_identifiable``): the costs whose
    contribution these recordings cannot pin down, and the costs each one trades with."""
    out = []
    for r in ident.get("not_identifiable") or []:
        with_ = f": it trades with {r['trades_with']}" if r["trades_with"] else ""
        out.append(
            f"{r['cost']} is not identifiable from these conditions (anywhere in "
            f"{100 * r['min']:.0f}–{100 * r['max']:.0f} %){with_}"
        )
    return out


def _provenance(args: argparse.Namespace, labels: list[str], costs: list[str]) -> dict[str, Any]:
    from reachlab.provenance import provenance

    return provenance(
        command=getattr(args, "argv", None),
        files=[*args.trials, *([args.static] if args.static else [])],
        seeds={"bootstrap": args.seed, "starts": args.starts},
        analysis={
            "onset_rule": "paper", "up": args.up, "arm": args.arm, "marker_map": args.markers,
            "static": args.static, "bar_distance": args.bar_distance,
            "segment_lengths": "anthropometric" if args.anthropometric else "measured",
        },
        grouping={
            "rule": "--condition labels, else start-posture groups (reachlab.ioc.group_by_posture)",
            "conditions": dict(zip(args.trials, labels, strict=True)),
        },
        options={
            "method": args.method, "metric": args.metric, "costs": costs, "fixed": args.fixed,
            "rescaling": args.rescaling, "target": args.target, "nodes": args.nodes,
            "max_evaluations": args.max_evaluations, "bootstrap": args.bootstrap,
            "level": args.level, "profile": args.profile, "cross_validate": args.cross_validate,
            "bias": args.bias, "parsimony": not args.no_parsimony,
        },
    )  # fmt: skip


def _print_assessment(out: dict[str, Any]) -> None:
    unc, ident, cv = out.get("uncertainty"), out.get("identifiability"), out.get("cross_validation")
    if unc and "contributions" in unc:
        print(
            f"confidence intervals, level {100 * unc['level']:.0f} % (bootstrap of the trials, "
            f"{unc['used']}/{unc['bootstrap']} resamples, {unc['status']}) of the mean "
            "contribution:"
        )
        for name, iv in unc["contributions"].items():
            if iv["high"] > 1e-4:
                print(f"  {name:20s} {100 * iv['median']:5.1f} % "
                      f"[{100 * iv['low']:5.1f}, {100 * iv['high']:5.1f}]")  # fmt: skip
        for note in unc.get("notes", []):
            print(f"  note: {note}")
    elif unc:
        print(f"bootstrap: {unc['status']} ({unc['used']} usable resamples)")
    if ident and "phi_floor" in ident:
        print("identifiability ranges (not confidence intervals): the contributions over the "
              f"mixes these recordings cannot reject (Φ ≤ Φ* + {ident['phi_floor']:.3g} at the "
              "optimum)")  # fmt: skip
        if ident.get("noise_per_mix"):
            # away from the optimum each mix carries its own, larger noise term
            largest = ident.get("phi_threshold_max", ident["phi_threshold"]) - ident["phi_optimum"]
            print(f"  (each mix is judged with its own noise term: the largest floor of an "
                  f"accepted mix {largest:.3g})")  # fmt: skip
        for name in COST_NAMES:
            r = ident[name]
            if r.get("searched"):
                trade = r.get("min_trades_with")
                extra = f"   (traded with {trade})" if trade else ""
                print(f"  {name:20s} {100 * r['min']:5.1f} – {100 * r['max']:5.1f} %{extra}")
        for line in identifiability_words(ident):
            print(f"  {line}")
    bias = out.get("bias")
    if bias and "corrected" in bias:
        print(f"bias of the fit ({bias['used']}/{bias['simulations']} simulated recordings at the "
              "fit, fitted from scratch; corrected = fit − bias):")  # fmt: skip
        rows = bias.get("intervals", {})
        for name in COST_NAMES:
            fit, b, c = bias["fitted"][name], bias["estimate"][name], bias["corrected"][name]
            if max(fit, c) < 1e-3:
                continue
            iv = rows.get(name)
            extra = "" if iv is None else f"  [{100 * iv['low']:5.1f}, {100 * iv['high']:5.1f}]"
            print(f"  {name:20s} fit {100 * fit:5.1f} %  bias {100 * b:+5.1f}  "
                  f"corrected {100 * c:5.1f} %{extra}")  # fmt: skip
        for note in bias.get("notes", []):
            print(f"  note: {note}")
    elif bias:
        print(f"bias check: {bias['status']} ({'; '.join(bias.get('notes', []))})")
    if cv:
        print("cross-validation (left-out posture: Φ1 of the fit vs the best single cost, cm)")
        for name, f in cv.items():
            best = f["best_single_cost"]
            phi = "n/a" if f["phi"] is None else f"{100 * f['phi']:.2f}"
            ref = "n/a" if best is None else f"{100 * f['single_cost_phi'][best]:.2f} ({best})"
            print(f"  {name}: {phi} vs {ref}")
