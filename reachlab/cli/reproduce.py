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
        "command again and compare every number of the two results (timings left out).  With "
        "--remote, RESULT.json is a service job's result (`reachlab remote fetch`'s "
        "result.json): its trials are checked on the service and the same job runs there again.",
    )
    p.add_argument("result", help="a result written by --json, with its provenance block")
    p.add_argument(
        "--remote", nargs="?", const="", default=None, metavar="URL",
        help="re-run a service job's result on the service (default URL: $REACHLAB_URL; "
        "key: $REACHLAB_API_KEY)",
    )  # fmt: skip
    p.add_argument(
        "--tolerance", type=float, default=1e-6,
        help="largest absolute difference still counted as reproduced (1e-6)",
    )  # fmt: skip
    p.add_argument("--json", action="store_true", help="print the comparison as JSON")
    p.set_defaults(func=run)


def _read(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(path, f"not a readable JSON result ({exc})") from exc


def _job_provenance(doc: Any) -> dict[str, Any] | None:
    """The block of a service job's result (GET /jobs/{id}/result): the first part's that names
    its job (an ioc's only part, a study's aggregate)."""
    items = doc.get("items") if isinstance(doc, dict) else None
    for item in items if isinstance(items, list) else []:
        payload = item.get("payload") if isinstance(item, dict) else None
        prov = payload.get("provenance") if isinstance(payload, dict) else None
        if isinstance(prov, dict) and isinstance(prov.get("job"), dict):
            return prov
    return None


def _recorded(path: Path) -> tuple[dict[str, Any], dict[str, Any]]:
    doc = _read(path)
    prov = doc.get("provenance") if isinstance(doc, dict) else None
    if not isinstance(prov, dict) or not prov.get("command"):
        hint = (
            "it is a service job's result: give --remote [URL]"
            if _job_provenance(doc)
            else "results of `reachlab ioc --json` and `reachlab study --json` carry one"
        )
        raise InputError(path, f"no provenance block with the command that made it ({hint})")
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


def _parts(doc: dict[str, Any]) -> dict[str, Any]:
    return {str(i.get("part")): i.get("payload") for i in doc.get("items") or []}


def _rerun_on_service(path: Path, url: str | None) -> tuple[Any, Any, dict, dict]:
    """(recorded, re-run, software then, software now) of a service job run again there."""
    from reachlab.cli.remote import _client  # the HTTP client, only when this runs

    client = _client()
    doc = _read(path)
    prov = _job_provenance(doc)
    if prov is None:
        raise InputError(path, "not a service job's result with a provenance block naming its job")
    remote = client.Remote(url or None)
    bad = []
    for entry in prov.get("inputs") or []:
        tid = entry.get("trial_id")
        try:
            trial = remote.json("GET", f"/trials/{tid}")
        except client.RemoteError as exc:
            if exc.status != 404:
                raise
            bad.append(f"trial {tid} ({entry.get('file')}): not on the service any more")
            continue
        if trial.get("sha256") != entry.get("sha256"):
            bad.append(f"trial {tid} ({entry.get('file')}): its file differs (sha256)")
    if bad:
        raise ParameterError("cannot reproduce, the inputs differ: " + "; ".join(bad))
    job, params = prov["job"], dict(prov.get("options") or {})
    # what the service added to the job's parameters: its choice of target, when it chose it
    if params.pop("target_reason", "asked for") != "asked for":
        params.pop("target", None)
    submitted = remote.submit(str(job["kind"]), params, job.get("subject_id"))
    sys.stderr.write(f"re-running job {job['id']} on {remote.url} as job {submitted['id']}\n")
    done = remote.wait(int(submitted["id"]))
    if done["status"] != "succeeded":
        raise ParameterError(
            f"the re-run (job {done['id']}) ended {done['status']}: {done.get('error') or ''}"
        )
    again = remote.json("GET", f"/jobs/{done['id']}/result")
    now = (_job_provenance(again) or {}).get("software") or {}
    return _parts(doc), _parts(again), prov.get("software") or {}, now


def _rerun_here(path: Path) -> tuple[Any, Any, dict, dict]:
    from reachlab.provenance import software

    doc, prov = _recorded(path)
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
    return doc, json.loads(done.stdout), prov.get("software") or {}, software()


def run(args: argparse.Namespace) -> int:
    from reachlab.provenance import largest_difference

    if not args.tolerance >= 0:
        raise ParameterError(f"--tolerance must be 0 or more, got {args.tolerance}")
    path = Path(args.result)
    if args.remote is not None:
        doc, again, then, now = _rerun_on_service(path, args.remote)
    else:
        doc, again, then, now = _rerun_here(path)
    worst, where, other = largest_difference(doc, again)
    changed = {k: [then.get(k), now.get(k)] for k in now if then.get(k) != now.get(k)}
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
