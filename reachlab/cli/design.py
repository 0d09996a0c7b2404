"""``reachlab design``: which recordings would tell rival cost mixes apart (``reachlab.design``)."""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path
from typing import Any

from reachlab.arm import Subject
from reachlab.cli import write_json
from reachlab.cli.simulate import parse_weights
from reachlab.costs import MODELS
from reachlab.errors import ParameterError


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "design",
        help="experimental design: the start postures and trials that identify a cost mix",
        description="Rank candidate conditions (start postures on a grid over the workspace, "
        "durations) by how narrow they would make the IOC's intervals on the rival mixes' "
        "contributions (the path sensitivities' Fisher information, A-optimal, worst over the "
        "rivals), and recommend N conditions with trials per condition for a budget.",
    )
    p.add_argument(
        "--rival", action="append", required=True, metavar="MIX",
        help="a hypothesised mix: a model name (e.g. hybrid, angle_jerk) or "
        "[LABEL:]cost=weight,... in SI units; repeat for rivals",
    )  # fmt: skip
    p.add_argument("--costs", help="costs the IOC will search (default: those the rivals use)")
    p.add_argument("--mass", type=float, default=70.0, help="body mass, kg (default 70)")
    p.add_argument("--height", type=float, default=1.76, help="height, m (default 1.76)")
    p.add_argument("--shoulder", default="-150,-120,-90,-60,-30,0,30", help="grid θ1, degrees")
    p.add_argument("--elbow", default="15,45,75,105,135", help="grid θ2, degrees")
    p.add_argument("--durations", default="0.72", help="candidate durations, s (0.72)")
    p.add_argument("--budget", type=int, default=15, help="trials to record (15)")
    p.add_argument("--conditions", type=int, default=5, help="conditions to recommend (5)")
    p.add_argument("--min-trials", type=int, default=3, help="least trials per condition (3)")
    p.add_argument("--level", type=float, default=0.9, help="interval level (0.9)")
    noise = p.add_mutually_exclusive_group()
    noise.add_argument(
        "--noise-mm", type=float, help="path noise per coordinate, mm (default 2, 2·f·T samples)"
    )
    noise.add_argument(
        "--recordings", nargs="+", metavar="FILE",
        help="pilot recordings: the noise is measured from their residuals about each start "
        "posture's mean path",
    )  # fmt: skip
    p.add_argument(
        "--floor-mm", type=float, default=0.0,
        help="model-error floor per sample that averaging trials does not remove, mm (0)",
    )  # fmt: skip
    p.add_argument("--nodes", type=int, help="collocation intervals of the OCP")
    p.add_argument("--figures", type=Path, metavar="DIR", help="write the Plotly JSON figures")
    p.add_argument("--json", action="store_true", help="print the full report as JSON")
    p.set_defaults(func=run)


def parse_rival(text: str) -> tuple[str, Any]:
    """``hybrid`` | ``angle_jerk=0.0015,energy=1`` | ``label:angle_jerk=0.0015,energy=1``."""
    text = text.strip()
    if "=" not in text:
        key = text.lower()
        if key not in MODELS:
            raise ParameterError(
                f"--rival {text!r}: not a model ({', '.join(MODELS)}) nor cost=weight,..."
            )
        return key, key
    label, sep, rest = text.partition(":")
    if not sep:
        label, rest = "", text
    weights = parse_weights(rest)
    if not label:
        label = "+".join(weights)
    return label.strip(), weights


def _floats(text: str, what: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise ParameterError(f"--{what}: expected comma-separated numbers, got {text!r}") from None
    if not values or not all(math.isfinite(v) for v in values):
        raise ParameterError(f"--{what}: expected finite numbers, got {text!r}")
    return values


def _measured_noise(files: list[str], subject: Subject) -> Any:
    from reachlab.analysis import load_trial
    from reachlab.design import Noise
    from reachlab.ioc import conditions_from_trials, group_by_posture

    trials = [load_trial(f, subject=subject) for f in files]
    labels = group_by_posture([t.theta0 for t in trials])
    return Noise.from_conditions(conditions_from_trials(trials, labels))


def run(args: argparse.Namespace) -> int:
    from reachlab.design import Noise, design, workspace_grid
    from reachlab.provenance import provenance

    rivals: dict[str, Any] = {}
    for text in args.rival:
        label, mix = parse_rival(text)
        if label in rivals:
            raise ParameterError(f"--rival {label!r} is given twice")
        rivals[label] = mix
    subject = Subject.from_anthropometry(args.mass, args.height)
    candidates = workspace_grid(
        subject, shoulder_deg=_floats(args.shoulder, "shoulder"),
        elbow_deg=_floats(args.elbow, "elbow"), durations=_floats(args.durations, "durations"),
    )  # fmt: skip
    if args.recordings:
        noise = _measured_noise(args.recordings, subject)
    elif args.noise_mm is not None:
        noise = Noise(sd_m=args.noise_mm / 1000.0, source=f"stated: {args.noise_mm:g} mm")
    else:
        noise = Noise()
    if args.floor_mm:
        noise = dataclasses.replace(noise, floor_m=args.floor_mm / 1000.0)
    costs = None if args.costs is None else [c.strip() for c in args.costs.split(",") if c.strip()]
    report = design(
        rivals, subject, candidates, budget=args.budget, n_conditions=args.conditions,
        min_trials=args.min_trials, noise=noise, costs=costs, level=args.level, nodes=args.nodes,
    )  # fmt: skip
    report["provenance"] = provenance(
        command=getattr(args, "argv", None), files=args.recordings or (),
        options={k: getattr(args, k) for k in (
            "rival", "costs", "mass", "height", "shoulder", "elbow", "durations", "budget",
            "conditions", "min_trials", "level", "noise_mm", "floor_mm", "nodes")},
    )  # fmt: skip
    if args.figures:
        args.figures.mkdir(parents=True, exist_ok=True)
        for name, fig in report["figures"].items():
            (args.figures / f"{name}.json").write_text(json.dumps(fig))
        sys.stderr.write(f"figures written to {args.figures}/\n")
    if args.json:
        write_json(report)
        return 0
    _print(report)
    return 0


def _print(report: dict[str, Any]) -> None:
    n = report["noise"]
    print(f"rivals: {', '.join(report['rivals'])}; searched: {', '.join(report['searched'])}")
    samples = "2·f·T" if n["samples"] is None else f"{n['samples']:.3g}"
    print(f"noise: {1000 * n['sd_m']:.2f} mm per coordinate, {samples} samples ({n['source']})")
    print(f"candidates ranked (predicted RMS {100 * report['level']:.0f} % interval width if all "
          f"{report['budget']} trials were recorded there):")  # fmt: skip
    for r in report["ranking"]:
        if not r["converged"]:
            print(f"  {r['name']:>14s}  an OCP did not converge")
            continue
        gaps = ", ".join(f"{v['sds_apart_per_trial']:.2g}" for v in r["gaps"].values())
        width = 100 * r["predicted_rms_width_if_all_here"]
        shown = f"{width:7.2f}" if width <= 100 else "  > 100"  # first order: not identifiable
        print(f"  {r['rank']:3d} {r['name']:>14s}  width {shown} pp   rivals {gaps} sd "
              "apart per trial")  # fmt: skip
    for key in ("recommended", "compared"):
        d = report.get(key)
        if not d:
            continue
        label = "recommended design" if key == "recommended" else "the paper's five postures"
        conds = ", ".join(f"{c['name']} × {c['trials']}" for c in d["conditions"])
        print(f"{label}: {conds}")
        for rival, widths in d["predicted"].items():
            if widths is None:
                continue
            parts = ", ".join(
                f"{c} {100 * v['share']:.0f} ± {50 * v['predicted_width']:.1f}"
                for c, v in widths.items()
            )
            print(f"  if {rival} is true: contributions (%, ± half-width) {parts}")
