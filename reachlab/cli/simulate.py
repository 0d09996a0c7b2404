"""``reachlab simulate``: predict one movement with a cost model from a posture of Table 2."""

from __future__ import annotations

import argparse
import math

from reachlab import arm
from reachlab.cli import write_json
from reachlab.costs import COST_NAMES, MODELS
from reachlab.errors import ParameterError
from reachlab.modes import Target


def parse_weights(text: str | None) -> dict[str, float] | None:
    """``name=value,name=value`` -> dict (names from COST_NAMES)."""
    if text is None:
        return None
    out: dict[str, float] = {}
    for item in text.split(","):
        item = item.strip()
        if not item:
            continue
        name, sep, value = item.partition("=")
        name = name.strip().lower()
        if not sep:
            raise ParameterError(f"--weights: expected name=value, got {item!r}")
        if name not in COST_NAMES:
            raise ParameterError(
                f"--weights: unknown cost {name!r}; expected one of {', '.join(COST_NAMES)}"
            )
        try:
            out[name] = float(value)
        except ValueError:
            raise ParameterError(f"--weights: {name} value {value!r} is not a number") from None
    if not out:
        raise ParameterError("--weights is empty")
    return out


def parse_target(text: str) -> Target | tuple[float, float]:
    if text.strip().lower() == Target.BAR:
        return Target.BAR
    parts = text.split(",")
    try:
        x, y = (float(v) for v in parts)
    except ValueError:
        raise ParameterError(f"--target must be 'bar' or X,Y in metres, not {text!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ParameterError(f"--target {text!r} is not finite")
    return (x, y)


def add_subject_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--mass", type=float, default=70.0, help="body mass, kg (default 70)")
    parser.add_argument("--height", type=float, default=1.76, help="height, m (default 1.76)")
    parser.add_argument("--plane", choices=("vertical", "horizontal"), default="vertical")
    parser.add_argument("--nodes", type=int, default=None, help="collocation intervals")
    parser.add_argument(
        "--energy",
        choices=("smooth", "exact"),
        default="smooth",
        help="absolute work: the paper's tanh(10z)z (default) or exact |z|",
    )


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "simulate", help="predict one reaching movement", description=__doc__.splitlines()[0]
    )
    p.add_argument("--model", default="hybrid", help=f"one of: {', '.join(MODELS)}")
    p.add_argument("--posture", default="P1", help="P1..P5")
    p.add_argument("--duration", type=float, default=None, help="s (default: Table 2)")
    p.add_argument("--weights", default=None, help="name=value,... (overrides the model's)")
    p.add_argument("--target", default="bar", help="'bar' or X,Y (m, shoulder frame)")
    p.add_argument("--multistart", type=int, default=0, help="extra starts (non-convex costs)")
    add_subject_arguments(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from reachlab.ocp import simulate

    if args.model.strip().lower() not in MODELS:
        raise ParameterError(f"unknown model {args.model!r}; expected one of {', '.join(MODELS)}")
    subject = arm.Subject.from_anthropometry(args.mass, args.height, plane=args.plane)
    sol = simulate(
        args.model.strip().lower(),
        args.posture,
        subject=subject,
        duration=args.duration,
        weights=parse_weights(args.weights),
        target=parse_target(args.target),
        nodes=args.nodes,
        energy=args.energy,
        multistart=args.multistart,
    )
    if args.json:
        write_json(sol.to_dict())
    else:
        f, c = sol.features, sol.certificate
        print(f"model {sol.model}  posture {sol.posture}  converged {sol.converged} ({sol.status})")
        print(f"  {sol.iterations} IPOPT iterations, {sol.solve_time_s:.3f} s, cost {sol.cost:.6g}")
        print(f"  end point x = {f.end_x:.4f} m, y = {f.end_y:.4f} m;  RP {f.rp:.3f}")
        print(f"  MV {f.mv_deg:.1f} deg, sIPC {f.sipc:.3f}, joint r2 {f.joint_coupling_r2:.3f}")
        print(f"  TPV {f.tpv:.3f}, Vpeak/Vmean {f.vpeak_vmean:.3f}, CD {f.cd:.3f} m")
        parts = [f"{n} {v:.1%}" for n, v in zip(COST_NAMES, sol.contributions, strict=True) if v]
        print("  contributions: " + ", ".join(parts))
        print(
            f"  certificate: violation {c.get('constraint_violation', float('nan')):.1e}, "
            f"H variation {c.get('hamiltonian_interior_relative_variation', float('nan')):.1e}"
        )
    return 0 if sol.converged else 1
