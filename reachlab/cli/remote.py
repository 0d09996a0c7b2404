"""`reachlab remote upload|run|fetch`: batch use of a reachlab service (``reachlab_client``,
imported only here and only when the command runs: the library needs no HTTP package).

URL from ``REACHLAB_URL`` (or ``--url``), API key from ``REACHLAB_API_KEY``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from reachlab.cli import write_json
from reachlab.errors import ParameterError


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("remote", help="upload to, run on and fetch from a reachlab service")
    p.add_argument("--url", default=None, help="the service (default: $REACHLAB_URL)")
    sub = p.add_subparsers(dest="remote_command", required=True, parser_class=type(p))

    up = sub.add_parser(
        "upload",
        help="create/find a subject and upload a folder's trials",
        description="Every recording of FOLDER is read here first, as the service reads it; "
        "only when all can be read is anything sent (one line per file). UE-ADL folders: the "
        "static trial goes with each reach, the database's processed *angles.csv are skipped, "
        "FRn/FLn reaches are labelled FR/FL and read as the right/left arm, and the subject "
        "(named after the folder) is created from subjects.csv.",
    )
    up.add_argument("folder", type=Path)
    up.add_argument(
        "--subject", default=None,
        help="subject name, created when new (default: the folder's name, with --subjects-csv)",
    )  # fmt: skip
    up.add_argument("--mass", type=float, default=None, help="kg, for a new subject")
    up.add_argument("--height", type=float, default=None, help="m, for a new subject")
    up.add_argument("--condition", default=None, help="condition label of every trial")
    up.add_argument("--static", type=Path, default=None, help="the static calibration trial")
    up.add_argument(
        "--task", choices=("bar", "point"), default=None,
        help="what the subject reached for: a vertical bar, or point targets (UE-ADL: point)",
    )  # fmt: skip
    up.add_argument(
        "--subjects-csv", type=Path, default=None,
        help="UE-ADL subjects.csv creating the subject (default: FOLDER/../subjects.csv if any)",
    )  # fmt: skip
    up.set_defaults(func=upload)

    run_p = sub.add_parser("run", help="submit a job (simulate, ioc, compare, study)")
    run_p.add_argument("kind", choices=("simulate", "ioc", "compare", "study"))
    run_p.add_argument("--subject", default=None, help="the job's subject (name)")
    run_p.add_argument(
        "--subjects", default=None, help="a study's subjects: names, comma-separated"
    )
    run_p.add_argument("--params", default="{}", help="the kind's params as a JSON object")
    run_p.add_argument("--wait", action="store_true", help="wait, with a progress bar on stderr")
    run_p.set_defaults(func=run)

    fe = sub.add_parser("fetch", help="download a job's results into a folder")
    fe.add_argument("job", type=int)
    fe.add_argument("--out", type=Path, required=True)
    fe.set_defaults(func=fetch)


def _client() -> Any:
    """The ``reachlab_client`` package, or a ParameterError saying how to install what it needs."""
    try:
        import reachlab_client
    except ImportError as exc:
        raise ParameterError(
            f"`reachlab remote` needs the HTTP client ({exc.name} is not installed): "
            "pip install 'reachlab[client]'"
        ) from None
    return reachlab_client


def _remote(args: argparse.Namespace) -> Any:
    return _client().Remote(args.url)


def upload(args: argparse.Namespace) -> int:
    client = _client()
    folder_plan, subjects_csv_record = client.folder_plan, client.subjects_csv_record
    validate_plan = client.validate_plan
    plan = folder_plan(args.folder, args.static)
    table = args.subjects_csv
    if table is None and (args.folder / ".." / "subjects.csv").is_file():
        table = args.folder.resolve().parent / "subjects.csv"
    name = args.subject or (args.folder.resolve().name if table else None)
    if not name:
        raise ParameterError("--subject names the subject (or give a --subjects-csv)")
    record = subjects_csv_record(table, name) if table else None
    mass = args.mass if args.mass is not None else (record or {}).get("mass")
    height = args.height if args.height is not None else (record or {}).get("height")
    for path, why in plan.skipped:
        print(f"{path.name}: skipped ({why})", file=sys.stderr)
    problems = validate_plan(plan, mass, height)  # every file, before anything is sent
    if problems:
        for line in problems:
            print(line, file=sys.stderr)
        raise ParameterError(
            f"{len(problems)} of {len(plan.trials)} file(s) in {args.folder} cannot be read: "
            "nothing was uploaded"
        )
    remote = _remote(args)
    attributes = (record or {}).get("attributes")
    lengths = {k: v for k, v in (record or {}).items() if k.endswith("_length")}
    subject = remote.ensure_subject(name, mass, height, attributes, **lengths)
    files = []
    for path in plan.trials:
        condition = args.condition or plan.conditions.get(path)
        arm = plan.arms.get(path)
        task = args.task or plan.task
        trial = remote.upload_trial(subject["id"], path, condition, plan.static, arm, task)
        status = "already there" if trial.get("already_uploaded") else "uploaded"
        static = plan.static.name if plan.static else None
        files.append({"file": path.name, "trial_id": trial["id"], "status": status,
                      "condition": condition, "static": static, "task": task})  # fmt: skip
        done = "already there as" if status == "already there" else "uploaded ->"
        with_static = f" (static {plan.static.name})" if plan.static else ""
        print(f"{path.name}: {done} trial {trial['id']}{with_static}", file=sys.stderr)
    write_json({
        "subject_id": subject["id"],
        "trial_ids": [f["trial_id"] for f in files],
        "files": files,
        "skipped": [{"file": p.name, "why": why} for p, why in plan.skipped],
    })  # fmt: skip
    return 0


def run(args: argparse.Namespace) -> int:
    client = _client()
    names_to_ids, progress_bar = client.names_to_ids, client.progress_bar
    try:
        params = json.loads(args.params)
    except ValueError as exc:
        raise ParameterError(f"--params is not JSON: {exc}") from None
    if not isinstance(params, dict):
        raise ParameterError("--params must be a JSON object")
    remote = _remote(args)
    if args.subjects:
        params["subject_ids"] = names_to_ids(remote, args.subjects.split(","))
    subject_id = names_to_ids(remote, [args.subject])[0] if args.subject else None
    job = remote.submit(args.kind, params, subject_id)
    print(
        f"job {job['id']} ({job['kind']}) queued at {remote.url}/jobs/{job['id']}", file=sys.stderr
    )
    if args.wait:
        tty = sys.stderr.isatty()

        def show(j: dict) -> None:
            # A terminal gets one bar redrawn in place; a log file one line per change.
            line = progress_bar(j)
            if tty:
                sys.stderr.write("\r\x1b[2K" + line)
            elif line != getattr(show, "last", None):
                sys.stderr.write(line + "\n")
            show.last = line  # type: ignore[attr-defined]
            sys.stderr.flush()

        job = remote.wait(job["id"], show)
        if tty:
            sys.stderr.write("\n")
        if job["status"] != "succeeded":
            print(f"job {job['id']} {job['status']}: {job.get('error') or ''}", file=sys.stderr)
    write_json(job)
    return 0 if not args.wait or job["status"] == "succeeded" else 1


def fetch(args: argparse.Namespace) -> int:
    remote = _remote(args)
    for path in remote.fetch(args.job, args.out):
        print(f"wrote {path}", file=sys.stderr)
    return 0
