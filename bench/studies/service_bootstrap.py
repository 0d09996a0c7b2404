"""The bootstrap as job parts against the library's own: prints one JSON object.

One synthetic subject (``reachlab synth``: P postures x T trials), the fast IOC over four costs,
then B bootstrap resamples two ways, in one run on this machine:

- ``library``: ``reachlab.ioc.uncertainty.bootstrap.bootstrap(..., processes=W)`` in this process;
- ``service``: an ioc job with ``bootstrap: B`` on a fresh PostgreSQL database, Redis (database
  12, the service benchmark's, with a queue of its own), uvicorn and W one-process Celery workers
  started here: from the fit part's end to the assessment's (the resample parts and the aggregate).

The figure is wall time, so the ratio service / library is the comparable number (both under the
same load); the intervals are checked equal.  Measured (bench/studies/results/, load 7-11 from
other work on the 2 cores): 3 postures x 10 trials, B = 10: service 18.8 s, library 27.1 s (0.69);
the issue's size, 5 x 20 trials, B = 50, 2 workers: service 107 s from the fit to the assessment
(126 s the whole job, target <= 600 s), library 167 s (0.64); intervals equal.  Usage:
    .venv/bin/python bench/studies/service_bootstrap.py [--postures 3] [--trials 10]
        [--bootstrap 10] [--workers 2]
"""

from __future__ import annotations

import argparse
import json
import os
import secrets
import sys
import tempfile
import time
from datetime import datetime
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

COSTS = ["angle_jerk", "angle_acceleration", "geodesic", "energy"]


def _t(stamp: str) -> float:
    return datetime.fromisoformat(stamp.replace("Z", "+00:00")).timestamp()


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--postures", type=int, default=3)
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument("--bootstrap", type=int, default=10)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()

    from reachlab.analysis import load_trial
    from reachlab.arm import POSTURES, Subject
    from reachlab.ioc import conditions_from_trials
    from reachlab.ioc.result import IocResult
    from reachlab.ioc.uncertainty.bootstrap import bootstrap
    from reachlab.synth import write_study
    from tests.service.conftest import Server, Worker, migrated_pg_database, poll_job
    from tests.tiny_subject import upload_tiny

    folder = Path(tempfile.mkdtemp(prefix="bench-bootstrap-"))
    postures = tuple(list(POSTURES)[: args.postures])
    manifest = write_study(folder, n_subjects=1, trials=args.trials, postures=postures)
    study = {
        "record": manifest["subjects"][0],
        "files": [(folder / t["file"], t["condition"]) for t in manifest["trials"]],
    }
    out: dict = {"postures": len(postures), "trials_per_posture": args.trials,
                 "bootstrap": args.bootstrap, "workers": args.workers, "costs": COSTS,
                 "load_1min_before": os.getloadavg()[0]}  # fmt: skip

    queue = f"bench-bootstrap-{secrets.token_hex(3)}"
    with migrated_pg_database() as url:
        env = {k: v for k, v in os.environ.items() if not k.startswith("REACHLAB_")}
        env.update({
            "REACHLAB_DATABASE_URL": url, "REACHLAB_BROKER_URL": "redis://127.0.0.1:6379/12",
            "REACHLAB_QUEUE": queue, "REACHLAB_DATA_DIR": str(folder / "var"),
            "PYTHONPATH": str(ROOT),
        })  # fmt: skip
        logs = folder / "logs"
        logs.mkdir()
        server = Server(env, logs / "api.log").start()
        workers = [Worker(env, logs / f"w{i}.log", f"bench{i}-{queue}").start()
                   for i in range(args.workers)]  # fmt: skip
        try:
            with server.client() as client:
                subject_id = upload_tiny(client, study, "bench")
                params = {"method": "fast", "costs": COSTS, "bootstrap": args.bootstrap}
                job = client.post("/jobs", json={"kind": "ioc", "subject_id": subject_id,
                                                 "params": params}).json()  # fmt: skip
                done = poll_job(client, job["id"], timeout=3600)
                items = client.get(f"/jobs/{job['id']}/result").json()["items"]
        finally:
            for w in workers:
                w.stop()
            server.stop()
    parts = {i["part"]: i for i in items}
    fit_end = _t(parts["ioc"]["created_at"])
    service_s = _t(parts["ioc/assessment"]["created_at"]) - fit_end
    out["service"] = {"status": done["status"], "fit_to_assessment_s": service_s,
                      "job_wall_s": _t(done["finished_at"]) - _t(done["created_at"]),
                      "workers_used": len({i["worker"] for i in items})}  # fmt: skip

    rec = study["record"]
    subject = Subject.from_anthropometry(rec["mass"], rec["height"])
    trials = [
        load_trial(p.read_bytes(), filename=p.name, subject=subject) for p, _ in study["files"]
    ]
    conds = conditions_from_trials(trials, [c for _, c in study["files"]])
    fit = IocResult.from_dict(parts["ioc"]["payload"])  # the service's fit: the same start
    t0 = time.perf_counter()
    lib = bootstrap(subject, conds, fit, args.bootstrap, processes=args.workers)
    out["library"] = {"bootstrap_s": time.perf_counter() - t0}
    unc = parts["ioc/assessment"]["payload"]["uncertainty"]
    out["intervals_equal"] = all(
        abs(unc["contributions"][c][k] - lib["contributions"][c][k]) <= 1e-9
        for c in lib["contributions"]
        for k in ("low", "median", "high")
    )
    out["ratio_service_over_library"] = service_s / out["library"]["bootstrap_s"]
    out["load_1min_after"] = os.getloadavg()[0]
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
