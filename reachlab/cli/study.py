"""`reachlab study DIR`: per-subject IOC and model comparison, then the study-level report."""

from __future__ import annotations

import argparse
import json
import sys

from reachlab.cli.analyze import add_axis_arm_arguments
from reachlab.modes import Target


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("study", help="run the IOC and model comparison of a whole study")
    p.add_argument("study_dir", help="a folder written by `reachlab synth` (with study.json)")
    p.add_argument("--method", choices=("bilevel", "fast"), default="fast")
    p.add_argument("--metric", choices=("phi1", "phi2"), default="phi1")
    p.add_argument(
        "--target", choices=("bar", "point"), default=None,
        help="bar, or each condition's measured end point (default: the study's task: point "
        "for the UE-ADL layout, else the bar)",
    )  # fmt: skip
    p.add_argument("--processes", type=int, default=1)
    p.add_argument("--subjects", default=None, help="comma-separated subset, e.g. S01,S02")
    p.add_argument("--report", default=None, help="folder for report.html and the CSV tables")
    add_axis_arm_arguments(p)  # override the manifest's (synth writes each file's convention)
    p.add_argument("--json", action="store_true", help="print the study result as JSON")
    from reachlab.cli.ioc import add_uncertainty_arguments

    add_uncertainty_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from reachlab.cli.ioc import uncertainty_options
    from reachlab.report import write_report
    from reachlab.study import run_study_dir

    assessing = uncertainty_options(args)
    args.target = study_target(args.study_dir, args.target)
    result = run_study_dir(
        args.study_dir,
        processes=args.processes,
        subjects=None if args.subjects is None else args.subjects.split(","),
        progress=lambda message: print(message, file=sys.stderr),
        ioc_method=args.method,
        metric=args.metric,
        target=args.target,
        up=args.up,
        arm=args.arm,
        **({"uncertainty": assessing} if assessing else {}),
    )
    result["provenance"] = _provenance(args, assessing)
    if args.report:
        for path in write_report(result, args.report):
            print(f"wrote {path}", file=sys.stderr)
    if args.json:
        print(json.dumps({k: v for k, v in result.items() if k != "per_subject"}))
    else:
        for subject, error in result["table3_error_cm"].items():
            contrib = result["contributions"][subject]
            top = sorted(contrib, key=contrib.get, reverse=True)[:3]
            mix = ", ".join(f"{n} {100 * contrib[n]:.0f}%" for n in top)
            err = "n/a" if error is None else f"{error:.1f} cm"
            print(f"{subject}: error {err}; {mix}")
    return 0


def study_target(study_dir: str, target: str | None) -> str:
    """--target, else the study's task (its manifest's "task": UE-ADL says point), else the bar;
    said on stderr when not asked for."""
    if target is not None:
        return target
    from reachlab.manifest import load_manifest

    task = load_manifest(study_dir).get("task")
    chosen = Target(task) if task in tuple(Target) else Target.BAR
    why = f"the study's task ({task})" if task else "the study does not say its task"
    print(f"target: {chosen} ({why}; --target overrides)", file=sys.stderr)
    return chosen


def _provenance(args: argparse.Namespace, assessing: dict) -> dict:
    """The study's block: its manifest and every trial file hashed, the options it ran with."""
    from pathlib import Path

    from reachlab.manifest import load_manifest
    from reachlab.provenance import provenance

    root = Path(args.study_dir)
    manifest = load_manifest(root)
    chosen = None if args.subjects is None else set(args.subjects.split(","))
    trials = [t for t in manifest["trials"] if chosen is None or t["subject"] in chosen]
    names = sorted({t["file"] for t in trials} | {t["static"] for t in trials if t.get("static")})
    manifest_file = next(
        (root / n for n in ("study.json", "subjects.csv") if (root / n).exists()), None
    )
    return provenance(
        command=getattr(args, "argv", None),
        files=[*(root / n for n in names), *([manifest_file] if manifest_file else [])],
        seeds={"bootstrap": args.seed},
        analysis={"onset_rule": "paper", "up": args.up or manifest.get("up"),
                  "arm": args.arm or manifest.get("arm")},
        grouping={"rule": "the manifest's condition of each trial",
                  "conditions": {t["file"]: t["condition"] for t in trials}},
        options={"ioc_method": args.method, "metric": args.metric, "target": args.target,
                 "subjects": args.subjects, "uncertainty": assessing},
    )  # fmt: skip
