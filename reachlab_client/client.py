"""A client of the reachlab service for batch use (``reachlab remote ...``), on httpx.

The service's URL comes from ``REACHLAB_URL`` (default ``http://127.0.0.1:8000``), its API key
from ``REACHLAB_API_KEY``, sent as ``Authorization: Bearer <key>`` when set.  A refusal is a
``RemoteError`` carrying the service's problem+json body.
"""

from __future__ import annotations

import json
import mimetypes
import os
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import httpx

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
        headers = {"Authorization": f"Bearer {self.key}"} if self.key else {}
        self._http = httpx.Client(base_url=self.url, headers=headers, timeout=timeout)

    def close(self) -> None:
        self._http.close()

    def __enter__(self) -> Remote:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()

    # --- HTTP ---------------------------------------------------------------------------

    def request(self, method: str, path: str, **kwargs: Any) -> httpx.Response:
        """``httpx.Client.request`` on the service; a 4xx/5xx or no answer is a RemoteError."""
        try:
            resp = self._http.request(method, path, **kwargs)
        except httpx.HTTPError as exc:
            raise RemoteError(f"cannot reach the reachlab service at {self.url} ({exc})") from None
        if resp.is_error:
            problem = _problem(resp)
            detail = problem.get("detail") or resp.reason_phrase
            raise RemoteError(f"{method} {path}: {resp.status_code} {detail}", resp.status_code,
                              problem)  # fmt: skip
        return resp

    def json(self, method: str, path: str, payload: Any = None, **query: Any) -> Any:
        params = {k: v for k, v in query.items() if v is not None} or None
        resp = self.request(method, path, json=payload, params=params)
        return resp.json() if resp.content else None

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
        files = {name: (p.name, p.read_bytes(), _content_type(p))
                 for name, p in (("file", path), ("static", static)) if p is not None}  # fmt: skip
        try:
            resp = self.request("POST", "/trials", data=fields, files=files)
        except RemoteError as exc:
            existing = exc.problem.get("existing_trial_id")
            if exc.status == 409 and existing is not None:
                # Uploading a folder again is a no-op for the files already there: the
                # service keeps one trial per file and subject, and says which.
                return self.json("GET", f"/trials/{existing}") | {"already_uploaded": True}
            raise
        return resp.json()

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
                resp = self.request("GET", f"/jobs/{job_id}/{name.removesuffix('.json')}")
            except RemoteError as exc:
                if exc.status == 409:  # not for this kind, or not ready: nothing to write
                    continue
                raise
            written.append(_write(out / name.replace("/", "-"), resp.content))
        return written


def _write(path: Path, data: bytes) -> Path:
    tmp = path.with_name(path.name + ".part")  # no half-written file under the real name
    tmp.write_bytes(data)
    tmp.replace(path)
    return path


def _problem(resp: httpx.Response) -> dict[str, Any]:
    try:
        body = resp.json()
    except ValueError:
        return {}
    return body if isinstance(body, dict) else {}


def _content_type(path: Path) -> str:
    return mimetypes.guess_type(path.name)[0] or "application/octet-stream"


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
