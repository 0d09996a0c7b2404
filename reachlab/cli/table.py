"""``reachlab table``: every model from every posture, the paper's Figure 9 (RP, MV, sIPC, r²)."""

from __future__ import annotations

import argparse

from reachlab import arm
from reachlab.cli import write_json
from reachlab.cli.simulate import add_subject_arguments
from reachlab.costs import MODELS


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "table", help="all models x postures (Figure 9)", description=__doc__.splitlines()[0]
    )
    add_subject_arguments(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def compute(subject: arm.Subject, nodes: int | None = None, energy: str = "smooth") -> dict:
    from reachlab.ocp import simulate

    rows = []
    for model in MODELS:
        for posture in arm.POSTURES:
            sol = simulate(model, posture, subject=subject, nodes=nodes, energy=energy)
            f = sol.features
            rows.append(
                {
                    "model": model,
                    "posture": posture,
                    "converged": sol.converged,
                    "status": sol.status,
                    "rp": f.rp,
                    "mv_deg": f.mv_deg,
                    "sipc": f.sipc,
                    "joint_coupling_r2": f.joint_coupling_r2,
                    "end_y": f.end_y,
                    "solve_time_s": sol.solve_time_s,
                }
            )
    return {
        "subject": {"mass": subject.mass, "height": subject.height, "plane": subject.plane},
        "rows": rows,
    }


def run(args: argparse.Namespace) -> int:
    subject = arm.Subject.from_anthropometry(args.mass, args.height, plane=args.plane)
    table = compute(subject, args.nodes, args.energy)
    if args.json:
        write_json(table)
    else:
        print(f"{'model':<19}{'posture':<8}{'RP':>8}{'MV deg':>9}{'sIPC':>8}{'r2':>7}  converged")
        for r in table["rows"]:
            print(
                f"{r['model']:<19}{r['posture']:<8}{r['rp']:>8.3f}{r['mv_deg']:>9.1f}"
                f"{r['sipc']:>8.3f}{r['joint_coupling_r2']:>7.3f}  {r['converged']}"
            )
    return 0 if all(r["converged"] for r in table["rows"]) else 1
