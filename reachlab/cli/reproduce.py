"""``reachlab reproduce RESULT.json``: re-run what a result's provenance block records and report
the largest difference between the two results."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

from reachlab.cli import write_json
from reachlab.errors import InputError, ParameterError


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "reproduce",
        help="re-run a result from its provenance and report the largest difference",
        description="Read RESULT.json (the --json output of `reachlab ioc` or `reachlab study`), "
        "check that every input file still has the sha256 the result recorded, run the same "
        "command again and compare every number of the two results (timings left out).",
    )
    p.add_argument("result", help="a result written by --json, with its provenance block")
    p.add_argument(
        "--tolerance", type=float, default=1e-6,
        help="largest absolute difference still counted as reproduced (1e-6)",
    )  # fmt: skip
    p.add_argument("--json", action="store_true", help="print the comparison as JSON")
    p.set_defaults(func=run)


def _recorded(path: Path) -> tuple[dict[str, Any], dict[str, Any]]:
    try:
        doc = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(path, f"not a readable JSON result ({exc})") from exc
    prov = doc.get("provenance") if isinstance(doc, dict) else None
    if not isinstance(prov, dict) or not prov.get("command"):
        raise InputError(
            path,
            "no provenance block with the command that made it (results of "
            "`reachlab ioc --json` and `reachlab study --json` carry one)",
        )
    return doc, prov


def _check_inputs(prov: dict[str, Any], cwd: Path) -> None:
    """Every recorded input, unchanged: refused before anything runs, naming each file."""
    from reachlab.provenance import sha256_file

    bad = []
    for entry in prov.get("inputs") or []:
        f = Path(entry["file"])
        f = f if f.is_absolute() else cwd / f
        if not f.is_file():
            bad.append(f"{entry['file']}: missing")
        elif sha256_file(f) != entry["sha256"]:
            bad.append(f"{entry['file']}: changed since the result (sha256 differs)")
    if bad:
        raise ParameterError("cannot reproduce, the inputs differ: " + "; ".join(bad))


def run(args: argparse.Namespace) -> int:
    from reachlab.provenance import largest_difference, software

    if not args.tolerance >= 0:
        raise ParameterError(f"--tolerance must be 0 or more, got {args.tolerance}")
    doc, prov = _recorded(Path(args.result))
    cwd = Path(prov.get("cwd") or ".")
    _check_inputs(prov, cwd)
    command = [a for a in prov["command"] if a != "--json"] + ["--json"]
    sys.stderr.write(f"re-running: reachlab {' '.join(command)}\n")
    done = subprocess.run(  # a fresh process: nothing of this one's state leaks into the run
        [sys.executable, "-m", "reachlab", *command],
        cwd=cwd, stdout=subprocess.PIPE, stderr=sys.stderr, text=True, check=False,
    )  # fmt: skip
    if done.returncode not in (0, 1):
        raise ParameterError(f"the re-run failed (exit {done.returncode}): see its message above")
    again = json.loads(done.stdout)
    worst, where, other = largest_difference(doc, again)
    then, now = prov.get("software") or {}, software()
    changed = {k: [then.get(k), now[k]] for k in now if then.get(k) != now[k]}
    ok = worst <= args.tolerance and not other
    report = {
        "reproduced": ok,
        "largest_difference": worst,
        "at": where or None,
        "tolerance": args.tolerance,
        "other_differences": other[:50],
        "software_changed": changed,
    }
    if args.json:
        write_json(report)
    else:
        verdict = "reproduced" if ok else "NOT reproduced"
        at = f" at {where}" if where else ""
        print(f"largest difference {worst:.3g}{at} (tolerance {args.tolerance:g}): {verdict}")
        for o in other[:10]:
            print(f"differs: {o}")
        for k, (a, b) in changed.items():
            print(f"software: {k} {a} then, {b} now")
    return 0 if ok else 1
