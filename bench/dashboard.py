"""Dashboard benchmark: time to first meaningful paint per view, before and after; prints JSON.

Content: a fresh PostgreSQL database with a small synthetic study (backend.demo: subjects with
their generating mix and TRC trials, uploaded through the readers) on which real jobs run (a
model comparison of every model, an IOC, a study over the synthetic subjects), then the crowd of
bench/service.py (24 more subjects of 20 trials each, 60 finished jobs, inserted directly).

Two API servers read that one database: "before" (main at ``--before``, 8f1e37d by default,
unpacked with ``git archive``) and "after" (a copy of this work tree taken at the start).
Each view is opened in headless chromium, alternately on either server, ``--repeats`` times:
cold (a new browser context, empty cache) and warm (a reload in the same context).  A view's
paint time is from navigation start to the first animation frame at which its content is in
the page: the table rows of a list, the figures of a trial or a job that stand in the first
screen (1400 x 900), drawn by Plotly or as their still preview (frontend/preview.js);
``interactive`` is when Plotly has drawn those figures.  ``done`` is when the view said it had
drawn itself (``#main[data-rendered]``) and every figure of the page is drawn.
Also reported per view: requests and bytes over the wire, the slowest resources.

Usage: .venv/bin/python bench/dashboard.py [--repeats 5] [--before 8f1e37d] [--nodes N]
       [--only VIEW,...] [--keep-db NAME]   (reuse a database an earlier run kept; no jobs)
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import secrets
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx
import psycopg

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
_spec = importlib.util.spec_from_file_location("bench_service", ROOT / "bench" / "service.py")
service = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(service)  # type: ignore[union-attr]

CHROMIUM = "/usr/bin/chromium"
VIEWPORT = {"width": 1400, "height": 900}
REDIS_DB = 11  # this benchmark's own Redis database (service.py uses 12, the tests 13-15)

# In the page before any of its scripts: each animation frame, is the view's content there?
# __paint: the first frame with the view's content; __interactive: with Plotly's figures (the
# same frame for a list, and where no still preview came first).
PROBE = """
(check) => {
  window.__paint = null;
  window.__interactive = null;
  const test = (sel) => { try { return !!check(sel); } catch (e) { return false; } };
  const tick = () => {
    const now = performance.now();
    if (window.__paint === null && test('.main-svg, .plot-preview')) window.__paint = now;
    if (test('.main-svg')) window.__interactive = now;
    else requestAnimationFrame(tick);
  };
  requestAnimationFrame(tick);
}
"""
# A list: rows with a link (not "Loading…", not the empty row).
LIST = "() => document.querySelectorAll('#main table.data tbody tr a').length > 0"
# Figures: at least one drawn, and every figure card in the first screen drawn (``sel``: by
# Plotly, or also as the still preview of frontend/preview.js).
FIGURES = """(sel) => {
  const plots = [...document.querySelectorAll('#main .plot')];
  const inView = plots.filter((p) => p.getBoundingClientRect().top < innerHeight);
  return inView.length > 0 && inView.every((p) => p.querySelector(sel));
}"""
DONE = """(h) => document.getElementById('main').dataset.rendered === h
  && [...document.querySelectorAll('#main .plot')].every((p) => p.querySelector('.main-svg'))
  && !document.querySelector('#job-result:not([data-ready])')"""
# The study report (GET /jobs/{id}/report.html, a page of its own): its first figure drawn by
# Plotly, or as its still preview; done when every figure is.
REPORT = """(sel) => { const f = document.querySelector('.figure');
  return !!f && !!f.querySelector(sel); }"""
REPORT_DONE = """() => [...document.querySelectorAll('.figure')].every((f) =>
  f.querySelector('.main-svg'))"""


def start_api_in(tree: Path, env: dict, log: Path) -> tuple[service.Proc, str]:
    port = service.free_port()
    url = f"http://127.0.0.1:{port}"
    args = [str(BIN / "uvicorn"), "backend.main:app", "--host", "127.0.0.1", "--port", str(port),
            "--log-level", "warning", "--no-access-log"]  # fmt: skip
    with open(log, "ab") as out:
        popen = subprocess.Popen(
            args, cwd=tree, env={**env, "PYTHONPATH": str(tree)}, stdout=out,
            stderr=subprocess.STDOUT, start_new_session=True,
        )  # fmt: skip
    proc = service.Proc.__new__(service.Proc)
    proc.p, proc.log = popen, log

    def up() -> bool:
        try:
            return httpx.get(url + "/health", timeout=2).status_code == 200
        except httpx.HTTPError:
            return False

    service.wait_until(up, 120, f"the API of {tree}")
    return proc, url


def make_content(env: dict, work: Path, nodes: int | None) -> dict:
    """The synthetic study, the jobs (run to the end on a Celery worker), then the crowd."""
    demo_env = {**env, "PYTHONPATH": str(ROOT), "REACHLAB_DEMO_SUBJECTS": "3",
                "REACHLAB_DEMO_TRIALS": "3"}  # fmt: skip
    done = subprocess.run([sys.executable, "-m", "backend.demo"], cwd=ROOT, env=demo_env,
                          capture_output=True, text=True)  # fmt: skip
    if done.returncode:
        raise SystemExit(done.stderr)
    api, url = start_api_in(ROOT, env, work / "api-seed.log")
    worker = service.Proc(
        [str(BIN / "celery"), "-A", "worker.celery_app", "worker", "--loglevel", "INFO",
         "--concurrency", "2", "--hostname", "bench-dash@%h", "--without-gossip",
         "--without-mingle"],
        {**env, "PYTHONPATH": str(ROOT)}, work / "worker.log",
    )  # fmt: skip
    try:
        with httpx.Client(base_url=url, timeout=60) as client:
            subjects = client.get("/subjects").json()["items"]
            source = "reachlab synth"
            synth = [s for s in subjects if (s["attributes"] or {}).get("source") == source]
            first = synth[0]["id"]
            extra = {"nodes": nodes} if nodes else {}
            specs = {
                "compare": {"kind": "compare", "subject_id": first, "params": extra},
                "ioc": {"kind": "ioc", "subject_id": first, "params": {"method": "fast", **extra}},
                "study": {"kind": "study", "params": {"subject_ids": [s["id"] for s in synth]}},
                "simulate": {"kind": "simulate", "subject_id": first, "params": extra},
            }
            jobs = {}
            for name, body in specs.items():
                r = client.post("/jobs", json=body)
                r.raise_for_status()
                jobs[name] = r.json()["id"]
            t0 = time.monotonic()

            def finished() -> bool:
                states = [client.get(f"/jobs/{i}").json()["status"] for i in jobs.values()]
                return all(s not in ("queued", "running") for s in states)

            service.wait_until(finished, 3600, "the jobs")
            statuses = {n: client.get(f"/jobs/{i}").json()["status"] for n, i in jobs.items()}
            trial = client.get("/trials", params={"subject_id": first, "limit": 1}).json()
            trial_id = trial["items"][0]["id"]
    finally:
        worker.stop()
        api.stop()
    seeded = service.seed_crowd(env["REACHLAB_DATABASE_URL"].replace("+psycopg", ""),
                                first, trial_id, jobs["compare"])  # fmt: skip
    return {
        "jobs": jobs,
        "job_status": statuses,
        "jobs_wall_s": round(time.monotonic() - t0, 1),
        "trial_id": trial_id,
        "content": {k: v for k, v in seeded.items() if not k.endswith("_ids")},
    }


def views(content: dict) -> dict[str, tuple[str, str]]:
    jobs = content["jobs"]
    return {
        "subjects": ("#/subjects", LIST),
        "trials": ("#/trials", LIST),
        "jobs": ("#/jobs", LIST),
        "trial": (f"#/trials/{content['trial_id']}", FIGURES),
        "job_compare": (f"#/jobs/{jobs['compare']}", FIGURES),
        "job_ioc": (f"#/jobs/{jobs['ioc']}", FIGURES),
        "job_study": (f"#/jobs/{jobs['study']}", FIGURES),
        "job_simulate": (f"#/jobs/{jobs['simulate']}", FIGURES),
        "study": (f"#/study?job={jobs['study']}", FIGURES),
        "report": (f"jobs/{jobs['study']}/report.html", REPORT),
    }


def measure(browser, url: str, hash_: str, cond: str) -> dict:
    """One cold open of the view and one warm reload: paint and done times (ms)."""
    ctx = browser.new_context(viewport=VIEWPORT, base_url=url)
    page = ctx.new_page()
    page.set_default_timeout(120_000)
    page.add_init_script(f"({PROBE})({cond})")  # code, not a string: no eval under a CSP
    out = {}
    try:
        for phase in ("cold", "warm"):
            if phase == "cold":
                page.goto(f"/{hash_}")
            else:
                page.reload()
            page.wait_for_function("() => window.__interactive !== null", polling=50)
            done = REPORT_DONE if cond == REPORT else DONE
            page.wait_for_function(done, arg=hash_, polling=50)
            timing = page.evaluate(
                """() => {
                const res = performance.getEntriesByType('resource');
                const nav = performance.getEntriesByType('navigation')[0];
                return {
                  paint: window.__paint,
                  interactive: window.__interactive,
                  done: performance.now(),
                  requests: res.length + 1,
                  kB: (nav.transferSize + res.reduce((a, r) => a + r.transferSize, 0)) / 1024,
                  slowest: res.sort((a, b) => b.duration - a.duration).slice(0, 3).map((r) =>
                    [new URL(r.name).pathname + new URL(r.name).search, Math.round(r.duration),
                     Math.round(r.transferSize / 1024)]),
                };
              }"""
            )
            out[phase] = timing
    finally:
        ctx.close()
    return out


def summarise(runs: list[dict]) -> dict:
    def med(phase: str, key: str) -> float:
        return round(statistics.median(r[phase][key] for r in runs), 1)

    return {
        "paint_ms": med("cold", "paint"),
        "interactive_ms": med("cold", "interactive"),
        "done_ms": med("cold", "done"),
        "warm_paint_ms": med("warm", "paint"),
        "warm_done_ms": med("warm", "done"),
        "requests": runs[-1]["cold"]["requests"],
        "cold_kB": round(runs[-1]["cold"]["kB"], 1),
        "warm_kB": round(runs[-1]["warm"]["kB"], 1),
        "slowest_cold": runs[-1]["cold"]["slowest"],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--before", default="8f1e37d", help="the commit measured as 'before'")
    ap.add_argument("--nodes", type=int, default=None, help="collocation nodes of the jobs")
    ap.add_argument("--keep-db", default=None, help="reuse (or keep) this database")
    ap.add_argument("--only", default=None, help="comma-separated view names")
    args = ap.parse_args()
    from playwright.sync_api import sync_playwright

    name = args.keep_db or f"reachlab_dash_{secrets.token_hex(3)}"
    with psycopg.connect(service.PG_ADMIN, autocommit=True) as conn:
        exists = conn.execute("SELECT 1 FROM pg_database WHERE datname = %s", (name,)).fetchone()
        if not exists:
            conn.execute(f'CREATE DATABASE "{name}"')
    work = Path(tempfile.mkdtemp(prefix="reachlab-dash-"))
    env = {k: v for k, v in os.environ.items() if not k.startswith("REACHLAB_")}
    env.update({
        "REACHLAB_DATABASE_URL": f"postgresql+psycopg://postgres@127.0.0.1:5432/{name}",
        "REACHLAB_BROKER_URL": f"redis://127.0.0.1:6379/{REDIS_DB}",
        "REACHLAB_QUEUE": f"bench-{name}",
        "REACHLAB_DATA_DIR": str(work / "var"),
    })  # fmt: skip
    before = work / "before"
    before.mkdir()
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", args.before],
                             capture_output=True, check=True)  # fmt: skip
    subprocess.run(["tar", "-x", "-C", str(before)], input=archive.stdout, check=True)
    commit = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
                            capture_output=True, text=True).stdout.strip()  # fmt: skip
    # "after": this work tree as it is now (its tracked and new files), copied, so that edits
    # made while the benchmark runs do not change what it measures
    after = work / "after"
    listed = ["git", "-C", str(ROOT), "ls-files", "-co", "--exclude-standard"]
    files = subprocess.run(listed, capture_output=True, text=True, check=True).stdout.split("\n")
    for rel in filter(None, files):
        if (ROOT / rel).is_file():
            (after / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / rel, after / rel)
    # the npm packages (Plotly's partial bundle) are not in git: the after tree uses this one's,
    # and so does the before tree when it pins the same packages (else it would be measured
    # with the full 4.8 MB bundle, the fallback, and seem slower than its code is)
    if (ROOT / "node_modules").is_dir():
        (after / "node_modules").symlink_to(ROOT / "node_modules")
        lock = "package-lock.json"
        if (before / lock).is_file() and (before / lock).read_bytes() == (ROOT / lock).read_bytes():
            (before / "node_modules").symlink_to(ROOT / "node_modules")
    result: dict = {"machine": {"cpus": os.cpu_count(), "loadavg_1m": os.getloadavg()[0]}}
    procs = []
    try:
        manifest = Path(work.parent / f"{name}.json")
        if exists and manifest.is_file():
            content = json.loads(manifest.read_text())
        else:
            subprocess.run([str(BIN / "alembic"), "upgrade", "head"], cwd=ROOT,
                           env={**env, "PYTHONPATH": str(ROOT)}, check=True,
                           capture_output=True)  # fmt: skip
            content = make_content(env, work, args.nodes)
            if args.keep_db:
                manifest.write_text(json.dumps(content))
        result["content"] = content
        servers = {}
        for label, tree in (("before", before), ("after", after)):
            proc, url = start_api_in(tree, env, work / f"api-{label}.log")
            procs.append(proc)
            servers[label] = url
        result["trees"] = {"before": args.before, "after": f"{commit} (+ work tree)"}
        chosen = views(content)
        if args.only:
            chosen = {k: v for k, v in chosen.items() if k in args.only.split(",")}
        runs: dict[str, dict[str, list]] = {v: {"before": [], "after": []} for v in chosen}
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, headless=True,
                                        args=["--no-sandbox", "--disable-gpu"])  # fmt: skip
            warm_up = views(content)["job_ioc"]
            for url in servers.values():  # a first, discarded open of each server
                measure(browser, url, *warm_up)
            for _ in range(args.repeats):
                for view, (hash_, cond) in chosen.items():
                    for label, url in servers.items():
                        runs[view][label].append(measure(browser, url, hash_, cond))
            browser.close()
        table = {}
        for view in chosen:
            b, a = summarise(runs[view]["before"]), summarise(runs[view]["after"])
            table[view] = {
                "before": b,
                "after": a,
                "paint_ratio": round(b["paint_ms"] / a["paint_ms"], 1),
            }
        result["views"] = table
        result["repeats"] = args.repeats
        result["machine"]["loadavg_1m_end"] = os.getloadavg()[0]
    finally:
        for p in procs:
            p.stop()
        if not args.keep_db:
            with psycopg.connect(service.PG_ADMIN, autocommit=True) as conn:
                conn.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')
            shutil.rmtree(work, ignore_errors=True)
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
