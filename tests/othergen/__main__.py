"""``python -m tests.othergen``: the second generator of issue 21 from the command line."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from .model import COSTS, POSTURES
from .recordings import FORMATS


def _pairs(text: str) -> dict[str, float]:
    """``angle_acceleration=0.1,energy=1`` -> {name: value}."""
    out: dict[str, float] = {}
    for part in text.split(","):
        name, sep, value = part.partition("=")
        name = name.strip()
        if not sep or name not in COSTS:
            raise argparse.ArgumentTypeError(
                f"{part.strip()!r} is not cost=value with a cost among {', '.join(COSTS)}"
            )
        try:
            out[name] = float(value)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{value!r} is not a number") from None
        if out[name] < 0:
            raise argparse.ArgumentTypeError(f"{name}: weights are ≥ 0")
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m tests.othergen",
        description="Reaching movements with known cost mixes, planned by an OCP written apart "
        "from reachlab's, recorded as motion-capture files.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--mass", type=float, default=70.0, help="body mass, kg (70)")
    common.add_argument("--height", type=float, default=1.76, help="height, m (1.76)")
    mix = common.add_mutually_exclusive_group(required=True)
    mix.add_argument("--mix", type=_pairs, help="SI weights, e.g. angle_acceleration=0.1,energy=1")
    mix.add_argument(
        "--contributions",
        type=_pairs,
        help="target mean contributions, e.g. angle_jerk=0.5,energy=0.5 (weights are solved for)",
    )

    p_set = sub.add_parser("set", parents=[common], help="write one subject's set and truth.json")
    p_set.add_argument("out", type=Path, help="folder to write (replaced whole)")
    p_set.add_argument("--format", dest="fmt", choices=list(FORMATS), default="trc")
    p_set.add_argument("--trials", type=int, default=5, help="trials per posture (5)")
    p_set.add_argument("--postures", default=",".join(POSTURES), help="P1,...,P5")
    p_set.add_argument("--noise-mm", type=float, default=2.0, help="white marker noise sd, mm")
    p_set.add_argument("--rate", type=float, help="Hz (default: drawn from 100-200 per set)")
    p_set.add_argument("--seed", type=int, default=0)

    p_plan = sub.add_parser("plan", parents=[common], help="one movement; prints JSON")
    p_plan.add_argument("--posture", choices=list(POSTURES), default="P2")
    p_plan.add_argument("--duration", type=float, help="s (default: Table 2)")
    p_plan.add_argument("--trajectory", action="store_true", help="include the nodes")

    sub.add_parser("weights", parents=[common], help="SI weights for target contributions")
    args = parser.parse_args(argv)

    from . import sets  # CasADi is loaded only once the arguments are good

    subject = (args.mass, args.height)
    weights = args.mix
    if args.contributions is not None:
        total = sum(args.contributions.values())
        target = {k: v / total for k, v in args.contributions.items()}
        weights = sets.weights_for_contributions(target, subject=subject)
    if args.command == "weights":
        print(json.dumps({"weights": weights}, indent=1))
        return 0
    if args.command == "set":
        postures = tuple(p.strip() for p in args.postures.split(",") if p.strip())
        bad = [p for p in postures if p not in POSTURES]
        if bad or args.trials < 1:
            parser.error(f"postures among {', '.join(POSTURES)} and --trials ≥ 1 (got {bad})")
        folder = sets.make_set(
            args.out,
            weights,
            subject=subject,
            postures=postures,
            trials=args.trials,
            fmt=args.fmt,
            noise_mm=args.noise_mm,
            rate_hz=args.rate,
            seed=args.seed,
        )
        truth = json.loads((folder / "truth.json").read_text())
        print(f"wrote {len(truth['trials'])} trials and truth.json to {folder}")
        print(
            "mean contributions: "
            + ", ".join(
                f"{k} {100 * v:.1f} %" for k, v in truth["mean_contributions"].items() if v > 5e-4
            )
        )
        return 0
    theta0, duration = sets.nominal(args.posture)
    result = sets.plan(weights, theta0, args.duration or duration, subject)
    out = {k: v for k, v in result.to_dict().items() if k not in ("x", "u")}
    out["end_point_m"] = result.end_point().tolist()
    out["theta0_deg"] = np.degrees(result.theta0).tolist()
    if args.trajectory:
        out["x"], out["u"] = result.x.tolist(), result.u.tolist()
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
