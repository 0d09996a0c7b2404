"""Upload latency with and without the reader processes (backend.sandbox): prints JSON.

One PostgreSQL database, two uvicorn servers started here (``REACHLAB_READER_PROCESSES=2``, the
default, and ``0``: every reader in the API process, as before the sandbox), uploads
alternated between them so the machine's load drifts equally on both: the 2.2 MB pyomeca C3D
(markers and analogs), an 11 kB synthetic C3D reach, and a UE-ADL Vicon CSV with its static
trial (parsed in the readers too since every format is).  Median and p90 per file and server,
and the ratio.
Usage: .venv/bin/python bench/upload.py [--n 15]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "bench")]

from service import UE_ADL, Proc, bench_database, pct, start_api  # noqa: E402

DATA = ROOT.parent / "shared" / "data"
BIN = Path(sys.executable).parent


def _files(tmp: Path) -> dict[str, dict]:
    from reachlab.io import write_c3d
    from tests.mocap.mocap_synth import reach_markers, synthetic_reach

    labels, pos = reach_markers(synthetic_reach())
    small = write_c3d(tmp / "reach.c3d", labels, pos, 100.0).read_bytes()
    adl = UE_ADL / "ADL001"
    return {
        "pyomeca_c3d": {"file": ("markers_analogs.c3d", (DATA / "formats" /
                        "pyomeca_markers_analogs.c3d").read_bytes())},
        "synthetic_c3d": {"file": ("reach.c3d", small)},
        "ue_adl_csv": {"file": ("ADL001FR1.csv", (adl / "ADL001FR1.csv").read_bytes()),
                       "static": ("ADL001_static.csv", (adl / "ADL001_static.csv").read_bytes())},
    }  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=15, help="uploads of each file on each server")
    args = ap.parse_args()
    servers: dict[str, tuple[Proc, str]] = {}
    machine = {"cpus": os.cpu_count(), "loadavg_1m": os.getloadavg()[0]}
    result: dict = {"benchmark": "upload", "unit": "ms", "n": args.n, "machine": machine}
    with bench_database("reachlab-bench-upload-") as (base, work):
        try:
            for label, processes in (("sandbox", "2"), ("in_process", "0")):
                env = {**base, "REACHLAB_READER_PROCESSES": processes}
                servers[label] = start_api(env, work / f"{label}.log")
            measure(args.n, work, servers, result)
        finally:
            for proc, _ in servers.values():
                proc.stop()
    print(json.dumps(result, indent=2))


def measure(n: int, work: Path, servers: dict[str, tuple[Proc, str]], result: dict) -> None:
    files = _files(work)
    times: dict[str, dict[str, list[float]]] = {f: {s: [] for s in servers} for f in files}
    clients = {s: httpx.Client(base_url=url, timeout=120) for s, (_, url) in servers.items()}
    subjects = {
        s: c.post("/subjects", json={"name": "bench", "mass": 70, "height": 1.75}).json()["id"]
        for s, c in clients.items()
    }
    for i in range(n + 1):  # the first round warms up (discarded)
        for fname, parts in files.items():
            for s in servers if i % 2 else reversed(servers):
                t0 = time.perf_counter()
                # the same files again and again: duplicates on purpose (else a 409)
                form = {"subject_id": str(subjects[s]), "allow_duplicate": "true"}
                r = clients[s].post("/trials", data=form, files=parts)
                if i:
                    times[fname][s].append(time.perf_counter() - t0)
                if r.status_code != 201:
                    raise SystemExit(f"bench: {fname} on {s}: {r.status_code} {r.text[:300]}")
    for fname, per in times.items():
        row = {
            s: {"median_ms": round(1e3 * statistics.median(v), 1),
                "p90_ms": round(1e3 * pct(v, 0.9), 1)}
            for s, v in per.items()
        }  # fmt: skip
        row["median_ratio_sandbox_to_in_process"] = round(
            row["sandbox"]["median_ms"] / row["in_process"]["median_ms"], 3
        )
        row["bytes"] = len(files[fname]["file"][1])
        result[fname] = row
    result["machine"]["loadavg_1m_end"] = os.getloadavg()[0]


if __name__ == "__main__":
    main()
