"""What a made-up API key costs the server: prints one JSON object.

A server with keys on (REACHLAB_API_TOKEN and one key in the table, PostgreSQL) gets
``--requests`` GETs of /subjects, each with a different made-up key, from ``--clients``
keep-alive connections at once, while /health is probed every 50 ms.  Reported: the server's
CPU time per answer (uvicorn and its readers, from /proc), the answers' status counts, and
/health's latency during the flood.  Two phases: the failure limit out of reach (every answer
a 401: the cost of checking a bad key), then at its default (one address: 30 failures, then
429s).  ``--baseline CHECKOUT`` runs the same against another checkout's code (e.g. the commit
before the change, unpacked with ``git archive``) on the same database.

Usage: .venv/bin/python bench/auth.py [--requests 2000] [--clients 50] [--baseline DIR]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import secrets
import sys
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "bench")]

from service import _http_get, bench_database, group_cpu_s, pct, start_api  # noqa: E402

TOKEN = secrets.token_urlsafe(32)


async def _flood(port: int, n: int, clients: int) -> tuple[Counter, list[float]]:
    statuses: Counter[str] = Counter()
    health: list[float] = []
    left = [n]
    done = asyncio.Event()

    async def one() -> None:
        reader, writer = await asyncio.open_connection("127.0.0.1", port)
        try:
            while left[0] > 0:
                left[0] -= 1
                key = "rlk_" + secrets.token_urlsafe(32)
                head, _ = await _http_get(
                    reader, writer, "/subjects", f"Authorization: Bearer {key}\r\n"
                )
                statuses[head.split(b" ", 2)[1].decode()] += 1
        finally:
            writer.close()

    async def probe() -> None:
        reader, writer = await asyncio.open_connection("127.0.0.1", port)
        try:
            while not done.is_set():
                t0 = time.perf_counter()
                await _http_get(reader, writer, "/health")
                health.append(time.perf_counter() - t0)
                await asyncio.sleep(0.05)
        finally:
            writer.close()

    prober = asyncio.create_task(probe())
    await asyncio.gather(*(one() for _ in range(clients)))
    done.set()
    await prober
    return statuses, health


def phase(env: dict, work: Path, root: Path, name: str, n: int, clients: int, **settings) -> dict:
    env = {**env, **{f"REACHLAB_{k.upper()}": str(v) for k, v in settings.items()}}
    api, url = start_api(env, work / f"api-{name}.log", root=root)
    try:
        port = int(url.rsplit(":", 1)[1])
        asyncio.run(_flood(port, 50, 5))  # warm-up: imports, pool, caches
        cpu0, t0 = group_cpu_s(api.p.pid), time.perf_counter()
        statuses, health = asyncio.run(_flood(port, n, clients))
        cpu, wall = group_cpu_s(api.p.pid) - cpu0, time.perf_counter() - t0
    finally:
        api.stop()
    return {
        "requests": n,
        "statuses": dict(statuses),
        "server_cpu_ms_per_request": round(1e3 * cpu / n, 3),
        "requests_per_s": round(n / wall, 1),
        "health_ms": {"p50": round(1e3 * pct(health, 0.5), 1),
                      "p99": round(1e3 * pct(health, 0.99), 1), "probes": len(health)},
    }  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--requests", type=int, default=2000)
    ap.add_argument("--clients", type=int, default=50)
    ap.add_argument("--baseline", type=Path, metavar="CHECKOUT")
    args = ap.parse_args()
    result: dict = {"machine": {"cpus": os.cpu_count(), "loadavg_1m": os.getloadavg()[0]}}
    with bench_database("reachlab-bench-auth-") as (env, work):
        from tests.processes import create_key

        env["REACHLAB_API_TOKEN"] = TOKEN
        create_key(env["REACHLAB_DATABASE_URL"], "read", "bench")
        n, c = args.requests, args.clients
        result["this"] = {
            "401_only": phase(env, work, ROOT, "this", n, c, auth_failure_limit=10**9),
            "limit_default": phase(env, work, ROOT, "this-limit", n, c),
        }
        if args.baseline:
            result["baseline"] = {
                "checkout": str(args.baseline.resolve()),
                "401_only": phase(env, work, args.baseline.resolve(), "baseline", n, c),
            }
    result["machine"]["loadavg_1m_end"] = os.getloadavg()[0]
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
