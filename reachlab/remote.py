"""A client of the reachlab service for batch use (``reachlab remote ...``).

Standard library only (urllib): the science library imports no web code, and a researcher's
machine needs nothing beyond ``pip install reachlab``.  The service's URL comes from
``REACHLAB_URL`` (default ``http://127.0.0.1:8000``), its API key from ``REACHLAB_API_KEY``,
sent as ``Authorization: Bearer <key>`` when set.
"""

from __future__ import annotations

import json
import mimetypes
import os
import re
import secrets
import time
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from reachlab.errors import ReachlabError

DEFAULT_URL = "http://127.0.0.1:8000"
TRIAL_SUFFIXES = (".c3d", ".csv", ".trc", ".txt")
TERMINAL = ("succeeded", "failed", "cancelled")


class RemoteError(ReachlabError):
    """The service refused a request (its problem+json detail) or could not be reached."""

    def __init__(
        self, message: str, status: int | None = None, problem: dict[str, Any] | None = None
    ) -> None:
        super().__init__(message)
        self.status = status
        self.problem = problem or {}  # the problem+json body, when the service sent one


class Remote:
    def __init__(self, url: str | None = None, key: str | None = None, timeout: float = 120):
        self.url = (url or os.environ.get("REACHLAB_URL") or DEFAULT_URL).rstrip("/")
        self.key = key if key is not None else os.environ.get("REACHLAB_API_KEY") or None
        self.timeout = timeout

    # --- HTTP ---------------------------------------------------------------------------

    def request(
        self,
        method: str,
        path: str,
        *,
        body: bytes | None = None,
        content_type: str | None = None,
        query: dict[str, Any] | None = None,
    ) -> tuple[bytes, dict[str, str]]:
        url = self.url + path + ("?" + urllib.parse.urlencode(query) if query else "")
        req = urllib.request.Request(url, data=body, method=method)
        if content_type:
            req.add_header("Content-Type", content_type)
        if self.key:
            req.add_header("Authorization", f"Bearer {self.key}")
        try:
            with urllib.request.urlopen(req, timeout=self.timeout) as resp:
                return resp.read(), {k.lower(): v for k, v in resp.headers.items()}
        except urllib.error.HTTPError as exc:
            text, problem = _problem(exc)
            raise RemoteError(f"{method} {path}: {text}", exc.code, problem) from None
        except (urllib.error.URLError, OSError) as exc:
            reason = getattr(exc, "reason", exc)
            raise RemoteError(
                f"cannot reach the reachlab service at {self.url} ({reason})"
            ) from None

    def json(self, method: str, path: str, payload: Any = None, **query: Any) -> Any:
        body = None if payload is None else json.dumps(payload).encode()
        data, _ = self.request(
            method, path, body=body, content_type="application/json" if body else None,
            query={k: v for k, v in query.items() if v is not None} or None,
        )  # fmt: skip
        return json.loads(data) if data else None

    # --- subjects and trials ------------------------------------------------------------

    def subjects(self) -> list[dict[str, Any]]:
        out: list[dict[str, Any]] = []
        while True:
            page = self.json("GET", "/subjects", limit=1000, offset=len(out))
            out.extend(page["items"])
            if not page["items"] or len(out) >= page["total"]:
                return out

    def subject_id(self, name: str) -> int:
        for s in self.subjects():
            if s["name"] == name:
                return int(s["id"])
        raise RemoteError(f"no subject named {name!r} on {self.url}", 404)

    def ensure_subject(
        self, name: str, mass: float | None, height: float | None, attributes: dict | None = None,
        **lengths: float,
    ) -> dict:  # fmt: skip
        for s in self.subjects():
            if s["name"] == name:
                return s
        if mass is None or height is None:
            raise RemoteError(f"subject {name!r} is new on {self.url}: give --mass and --height")
        body: dict[str, Any] = {"name": name, "mass": mass, "height": height, **lengths}
        if attributes:
            body["attributes"] = attributes
        return self.json("POST", "/subjects", body)

    def upload_trial(
        self, subject_id: int, path: Path, condition: str | None, static: Path | None,
        arm: str | None = None, task: str | None = None,
    ) -> dict:  # fmt: skip
        fields = {"subject_id": str(subject_id)}
        if task:
            fields["task"] = task
        if condition:
            fields["condition"] = condition
        if arm:
            fields["arm"] = arm
        files = {"file": path, **({"static": static} if static else {})}
        body, ctype = _multipart(fields, files)
        try:
            data, _ = self.request("POST", "/trials", body=body, content_type=ctype)
        except RemoteError as exc:
            existing = exc.problem.get("existing_trial_id")
            if exc.status == 409 and existing is not None:
                # Uploading a folder again is a no-op for the files already there: the
                # service keeps one trial per file and subject, and says which.
                return self.json("GET", f"/trials/{existing}") | {"already_uploaded": True}
            raise
        return json.loads(data)

    # --- jobs ---------------------------------------------------------------------------

    def submit(self, kind: str, params: dict[str, Any], subject_id: int | None = None) -> dict:
        body: dict[str, Any] = {"kind": kind, "params": params}
        if subject_id is not None:
            body["subject_id"] = subject_id
        return self.json("POST", "/jobs", body)

    def job(self, job_id: int) -> dict:
        return self.json("GET", f"/jobs/{job_id}")

    def wait(
        self, job_id: int, on_progress: Callable[[dict], None] | None = None, every: float = 1.0
    ) -> dict:
        while True:
            job = self.job(job_id)
            if on_progress is not None:
                on_progress(job)
            if job["status"] in TERMINAL:
                return job
            time.sleep(every)

    def fetch(self, job_id: int, out: Path) -> list[Path]:
        """Everything a job produced, into ``out``: job.json, result.json, result.csv, the tidy
        tables its kind has (CSV and Parquet), a study's report.html and its CSV tables."""
        out.mkdir(parents=True, exist_ok=True)
        job = self.job(job_id)
        wanted = ["result.json", "result.csv"]
        wanted += [
            f"tidy/{t}.{ext}" for t in ("features", "contributions") for ext in ("csv", "parquet")
        ]
        if job["kind"] == "study":
            wanted += ["report.html"] + [
                f"report/{t}.csv" for t in ("table2", "table3", "contributions", "delta_paths")
            ]
        written = [_write(out / "job.json", json.dumps(job, indent=2).encode())]
        for name in wanted:
            try:
                data, _ = self.request("GET", f"/jobs/{job_id}/{name.removesuffix('.json')}")
            except RemoteError as exc:
                if exc.status == 409:  # not for this kind, or not ready: nothing to write
                    continue
                raise
            written.append(_write(out / name.replace("/", "-"), data))
        return written


def _write(path: Path, data: bytes) -> Path:
    tmp = path.with_name(path.name + ".part")  # no half-written file under the real name
    tmp.write_bytes(data)
    tmp.replace(path)
    return path


def _problem(exc: urllib.error.HTTPError) -> tuple[str, dict[str, Any]]:
    try:
        body = json.loads(exc.read() or b"{}")
    except ValueError:
        body = {}
    body = body if isinstance(body, dict) else {}
    return f"{exc.code} {body.get('detail') or exc.reason}", body


def _multipart(fields: dict[str, str], files: dict[str, Path]) -> tuple[bytes, str]:
    boundary = "reachlab-" + secrets.token_hex(12)
    parts: list[bytes] = []
    for name, value in fields.items():
        head = f'--{boundary}\r\nContent-Disposition: form-data; name="{name}"\r\n\r\n'
        parts.append(head.encode() + value.encode() + b"\r\n")
    for name, path in files.items():
        ctype = mimetypes.guess_type(path.name)[0] or "application/octet-stream"
        head = (
            f'--{boundary}\r\nContent-Disposition: form-data; name="{name}"; '
            f'filename="{path.name}"\r\nContent-Type: {ctype}\r\n\r\n'
        )
        parts.append(head.encode() + path.read_bytes() + b"\r\n")
    parts.append(f"--{boundary}--\r\n".encode())
    return b"".join(parts), f"multipart/form-data; boundary={boundary}"


# The layouts a folder upload knows (shared/data/README.md): UE-ADL's participant folders, each
# reach ADLxxxFRn.csv (right arm) or ADLxxxFLn.csv (left arm) beside ADLxxx_static.csv, with the
# database's processed output ADLxxxFRnangles.csv (not a recording) and a subjects.csv one
# folder up; synthetic studies (study.json, TRC/C3D); any folder of recordings.
PROCESSED = re.compile(r"angles$", re.IGNORECASE)
UE_ADL_REACH = re.compile(r"^(?P<participant>ADL\d+)(?P<code>F[RL])\d+$", re.IGNORECASE)


@dataclass
class FolderPlan:
    """What a folder upload sends: each trial with its condition and arm (from the layout,
    None: the service's rule), the static trial, and the files it leaves out, with why."""

    trials: list[Path]
    static: Path | None
    task: str | None = None  # "point" for UE-ADL (its reaches touch a target: no bar)
    conditions: dict[Path, str | None] = field(default_factory=dict)
    arms: dict[Path, str | None] = field(default_factory=dict)
    skipped: list[tuple[Path, str]] = field(default_factory=list)


def folder_plan(folder: Path, static: Path | None = None) -> FolderPlan:
    """The folder's recordings (module doc: the layouts), nothing read or sent yet."""
    if not folder.is_dir():
        raise RemoteError(f"{folder} is not a folder")
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in TRIAL_SUFFIXES)
    skipped = [(p, "processed output of the database, not a recording") for p in files
               if PROCESSED.search(p.stem)]  # fmt: skip
    statics = [p for p in files if "static" in p.stem.lower()]
    if static is None and len(statics) > 1:
        raise RemoteError(
            f"{folder} has {len(statics)} static trials ({', '.join(p.name for p in statics)}): "
            "name the one to use with --static"
        )
    static = static or (statics[0] if statics else None)
    left_out = {p for p, _ in skipped} | set(statics)
    trials = [p for p in files if p not in left_out and p != static]
    if not trials:
        raise RemoteError(f"{folder} has no trial files ({', '.join(TRIAL_SUFFIXES)})")
    plan = FolderPlan(trials, static, skipped=skipped)
    for p in trials:
        m = UE_ADL_REACH.match(p.stem)
        plan.conditions[p] = m["code"].upper() if m else None
        plan.arms[p] = ({"FR": "right", "FL": "left"}[m["code"].upper()]) if m else None
        if m:
            plan.task = "point"
    return plan


def validate_plan(plan: FolderPlan, mass: float | None, height: float | None) -> list[str]:
    """Each trial read here as the service will read it: the problems, one line a file (empty:
    every file can be sent)."""
    from reachlab.analysis import load_trial
    from reachlab.arm import Subject

    # the reading does not depend on the body size beyond the bar's place: a typical adult
    subject = Subject.from_anthropometry(mass or 70.0, height or 1.76)
    problems = []
    for path in plan.trials:
        try:
            load_trial(path, static=plan.static, subject=subject, arm=plan.arms.get(path))
        except ReachlabError as exc:
            text = str(exc)
            problems.append(text if path.name in text else f"{path.name}: {text}")
    return problems


def subjects_csv_record(csv_path: Path, name: str) -> dict[str, Any] | None:
    """The subject ``name`` of a UE-ADL ``subjects.csv``, as the service's subject body: mass,
    height, and the rest (age, sex, both sides' tape measures) in its attributes."""
    import csv

    with csv_path.open(newline="") as fh:
        for row in csv.DictReader(fh):
            if row.get("participant") != name:
                continue
            try:
                mass, height = float(row["mass_kg"]), float(row["height_m"])
            except (KeyError, ValueError) as exc:
                raise RemoteError(f"{csv_path}: {name} has no usable mass_kg/height_m") from exc
            tape = {
                side: {part: float(row[f"{side}_{part}_mm"]) for part in ("upper_arm", "lower_arm")
                       if row.get(f"{side}_{part}_mm")}
                for side in ("left", "right")
            }  # fmt: skip
            extra = {k: row[k] for k in ("age_years", "sex", "handedness_score", "start_hand")
                     if row.get(k)}  # fmt: skip
            out: dict[str, Any] = {
                "name": name, "mass": mass, "height": height,
                "attributes": {**extra, "tape_mm": tape, "source": csv_path.name},
            }  # fmt: skip
            # each side's upper arm as taped (a left-arm reach uses the left one); the tape's
            # lower arm stops at the wrist, so forearm+hand stays the anthropometric estimate
            for side, key in (("right", "upper_arm_length"), ("left", "left_upper_arm_length")):
                if "upper_arm" in tape[side]:
                    out[key] = tape[side]["upper_arm"] / 1000
            return out
    return None


def trial_files(folder: Path) -> tuple[list[Path], Path | None]:
    """The trial files of a folder and its static calibration trial (a name with "static")."""
    if not folder.is_dir():
        raise RemoteError(f"{folder} is not a folder")
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in TRIAL_SUFFIXES)
    statics = [p for p in files if "static" in p.stem.lower()]
    trials = [p for p in files if p not in statics]
    if not trials:
        raise RemoteError(f"{folder} has no trial files ({', '.join(TRIAL_SUFFIXES)})")
    return trials, statics[0] if statics else None


def progress_bar(job: dict, width: int = 30) -> str:
    """One line: ``[#######.....]  45%  3/7 parts  running: message``."""
    frac = float((job.get("progress") or {}).get("fraction") or 0.0)
    frac = min(max(frac, 0.0), 1.0)
    filled = round(frac * width)
    message = (job.get("progress") or {}).get("message") or ""
    return (
        f"[{'#' * filled}{'.' * (width - filled)}] {100 * frac:3.0f}%  "
        f"{job.get('parts_done', 0)}/{job.get('parts_total', 0)} parts  {job['status']}: {message}"
    )[:160]


def names_to_ids(remote: Remote, names: Iterable[str]) -> list[int]:
    by_name = {s["name"]: int(s["id"]) for s in remote.subjects()}
    missing = [n for n in names if n not in by_name]
    if missing:
        raise RemoteError(f"no subject(s) named {missing} on {remote.url}", 404)
    return [by_name[n] for n in names]
