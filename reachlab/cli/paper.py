"""``reachlab paper``: the paper's model comparison (Figs. 9-10) on a population like the paper's,
with the claims table (each claim of the paper, reachlab's value, agrees, the measured cause)."""

from __future__ import annotations

import argparse
import sys

from reachlab.cli import write_json
from reachlab.costs import MODELS
from reachlab.errors import ParameterError


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "paper",
        help="the paper's Figs. 9-10 and claims on a simulated population",
        description=__doc__.splitlines()[0],
    )
    p.add_argument("--subjects", type=int, default=None, help="participants (default 20)")
    p.add_argument("--seed", type=int, default=0, help="seed of the population (default 0)")
    p.add_argument(
        "--models", default=None, help=f"comma-separated, default all: {', '.join(MODELS)}"
    )
    p.add_argument("--nodes", type=int, default=None, help="collocation intervals")
    p.add_argument("--full", action="store_true", help="with --json: also per-participant values")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from reachlab.paper import run_paper

    models = None
    if args.models is not None:
        models = [m.strip() for m in args.models.split(",") if m.strip()]
        if not models:
            raise ParameterError("--models is empty")
    progress = None if args.json else (lambda msg: sys.stderr.write(msg + "\n"))
    result = run_paper(args.subjects, args.seed, models=models, nodes=args.nodes, progress=progress)
    if args.json:
        if not args.full:
            result = {k: v for k, v in result.items() if k != "features"}
        write_json(result)
    else:
        _print(result)
    return 0 if not result["not_converged"] else 1


def _print(result: dict) -> None:
    print(
        f"{result['n_participants']} participants (seed {result['seed']}), "
        f"{result['seconds']:.0f} s, {len(result['not_converged'])} solves not converged"
    )
    print(
        "\nFigure 9B, MV against the paper's experimental means "
        f"{list(result['figure9']['experimental']['mv_deg'].values())}°"
    )
    print(f"{'model':<20}{'d':>8}{'r':>7}{'RMS °':>8}  MV P1-P5 (deg)   sIPC P1-P5")
    for model, v in result["figure9"]["models"].items():
        mv, sipc = v["mv"], v["sipc"]["per_posture"].values()
        r = "—" if mv["r"] is None else f"{mv['r']:.2f}"
        print(
            f"{model:<20}{mv['d']:>8.0f}{r:>7}{mv['rms_error_deg']:>8.1f}  "
            + " ".join(f"{x:6.1f}" for x in mv["per_posture"].values())
            + "  "
            + " ".join(f"{x:6.3f}" for x in sipc)
        )
    print("\nClaims")
    for c in result["claims"]:
        mark = "yes" if c["agrees"] else "NO "
        print(
            f"[{mark}] {c['claim']}  ({c['where']})\n      paper: {c['paper']}\n"
            f"      reachlab: {c['reachlab']}"
        )
        if c["cause"]:
            print(f"      cause: {c['cause']}")
    print("\nNot checkable on a simulated population")
    for c in result["not_checkable"]:
        print(f"[ — ] {c['claim']}  ({c['where']}): {c['why']}")
