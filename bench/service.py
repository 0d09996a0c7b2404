"""Service benchmark: prints one JSON object.

- upload latency (median, p99) of a UE-ADL trial (POST /trials, processed by reachlab);
- hostile files: C3D files that spin ezc3d for ever (``tests/c3d_damage.py``) uploaded while good
  uploads keep coming, one at a time and as many as there are readers (``bench_hostile``);
- GET /trials/{id} and GET /jobs/{id} from 50 concurrent clients, after a 5 s warm-up: 30 s at
  an offered 300 requests/s (latency p50/p99, errors), 15 s at 500/s (headroom), then 15 s as
  fast as the server answers (requests/s);
- a crowd phase: a database with realistic content (24 subjects, 480 trials, 60 finished
  jobs, inserted directly), then bursts of 50, 100 and 200 clients polling every route the
  dashboard polls (one request a second each, all at once: a burst every second), with
  ``/health`` probed during and after each burst; a client gives up after 5 s (its request is
  abandoned) and the figures say how the server answers right after the burst;
- throughput (jobs per minute) of 50 short simulate jobs with 1 and with 2 Celery workers.

Real parts: a fresh PostgreSQL database, Redis (its own database number and queue), uvicorn and
Celery worker processes started here and stopped at the end.  ``--quick`` shortens every phase.
Usage: .venv/bin/python bench/service.py [--quick] [--server-workers N] [--skip-jobs]
       [--only crowd|hostile]
"""

from __future__ import annotations

import argparse
import asyncio
import collections
import contextlib
import csv
import json
import os
import secrets
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from datetime import datetime
from pathlib import Path

import httpx
import psycopg

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
UE_ADL = ROOT.parent / "shared" / "data" / "ue_adl"
PG_ADMIN = "postgresql://postgres@127.0.0.1:5432/postgres"


def pct(values: list[float], q: float) -> float:
    if not values:
        return float("nan")
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(q * (len(ordered) - 1)))]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Proc:
    def __init__(self, args: list[str], env: dict, log: Path, cwd: Path = ROOT) -> None:
        with open(log, "ab") as out:
            self.p = subprocess.Popen(
                args, cwd=cwd, env=env, stdout=out, stderr=subprocess.STDOUT,
                start_new_session=True,
            )  # fmt: skip
        self.log = log

    def stop(self) -> None:
        if self.p.poll() is None:
            os.killpg(self.p.pid, signal.SIGTERM)
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.p.wait(timeout=20)
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.p.pid, signal.SIGKILL)
        self.p.wait(timeout=10)


def wait_until(pred, timeout: float, what: str) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return
        time.sleep(0.2)
    raise SystemExit(f"bench: timed out waiting for {what}")


@contextlib.contextmanager
def bench_database(prefix: str) -> Iterator[tuple[dict, Path]]:
    """A fresh PostgreSQL database at the head revision and a work folder: yields the service
    processes' environment for them (database, data folder, this checkout on PYTHONPATH, no
    other REACHLAB_ setting) and the folder; the database is dropped at the end."""
    name = f"reachlab_bench_{secrets.token_hex(3)}"
    with psycopg.connect(PG_ADMIN, autocommit=True) as conn:
        conn.execute(f'CREATE DATABASE "{name}"')
    work = Path(tempfile.mkdtemp(prefix=prefix))
    env = {k: v for k, v in os.environ.items() if not k.startswith("REACHLAB_")}
    env.update({
        "REACHLAB_DATABASE_URL": f"postgresql+psycopg://postgres@127.0.0.1:5432/{name}",
        "REACHLAB_DATA_DIR": str(work / "var"),
        "PYTHONPATH": str(ROOT),
    })  # fmt: skip
    try:
        done = subprocess.run([str(BIN / "alembic"), "upgrade", "head"], cwd=ROOT, env=env,
                              capture_output=True, text=True)  # fmt: skip
        if done.returncode:
            raise SystemExit(done.stderr)
        yield env, work
    finally:
        with psycopg.connect(PG_ADMIN, autocommit=True) as conn:
            conn.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')


def start_api(env: dict, log: Path, workers: int = 1, root: Path = ROOT) -> tuple[Proc, str]:
    """uvicorn on a free port with the code of checkout ``root``; returns once /health answers."""
    port = free_port()
    api = Proc(
        [str(BIN / "uvicorn"), "backend.main:app", "--host", "127.0.0.1", "--port", str(port),
         "--log-level", "warning", "--no-access-log", "--workers", str(workers)],
        {**env, "PYTHONPATH": str(root)}, log, cwd=root,
    )  # fmt: skip
    url = f"http://127.0.0.1:{port}"

    def up() -> bool:
        if api.p.poll() is not None:
            raise SystemExit(f"bench: the API died at start-up, see {log}")
        try:
            return httpx.get(url + "/health", timeout=2).status_code == 200
        except httpx.HTTPError:
            return False

    try:
        wait_until(up, 120, "the API")
    except BaseException:
        api.stop()
        raise
    return api, url


def start_worker(env: dict, logs: Path, name: str) -> Proc:
    log = logs / f"{name}.log"
    args = [str(BIN / "celery"), "-A", "worker.celery_app", "worker", "--loglevel", "INFO",
            "--concurrency", "1", "--hostname", f"{name}@%h"]  # fmt: skip
    w = Proc(args, env, log)
    wait_until(lambda: log.exists() and " ready." in log.read_text(errors="replace"), 120, name)
    return w


def subject_row() -> dict:
    with open(UE_ADL / "subjects.csv", newline="") as fh:
        row = next(r for r in csv.DictReader(fh) if r["participant"] == "ADL001")
    return {"name": "ADL001", "mass": float(row["mass_kg"]), "height": float(row["height_m"])}


def bench_uploads(client: httpx.Client, subject_id: int, n: int) -> tuple[dict, list[int]]:
    folder = UE_ADL / "ADL001"
    static = (folder / "ADL001_static.csv").read_bytes()
    files = [(p.name, p.read_bytes()) for p in sorted(folder.glob("ADL001FR[0-9].csv"))]
    times, ids = [], []
    for i in range(n + 1):
        name, content = files[i % len(files)]
        t0 = time.perf_counter()
        r = client.post(
            "/trials",
            # the five files again and again: duplicates on purpose (else a 409)
            data={"subject_id": str(subject_id), "condition": "FR", "allow_duplicate": "true"},
            files={"file": (name, content), "static": ("ADL001_static.csv", static)},
        )
        times.append(time.perf_counter() - t0)
        r.raise_for_status()
        ids.append(r.json()["id"])
    first, times = times[0], times[1:]  # the first upload imports the readers' libraries
    return {
        "n": n,
        "file_bytes": len(files[0][1]),
        "first_ms": round(1e3 * first, 1),
        "median_ms": round(1e3 * statistics.median(times), 1),
        "p99_ms": round(1e3 * pct(times, 0.99), 1),
    }, ids


def bench_hostile(url: str, subject_id: int) -> dict:
    """C3D files that spin ezc3d for ever (tests/c3d_damage.py: a parameter's name length set
    to 127, from the pyomeca fixture and from a C3D reachlab wrote) uploaded while a good
    upload (a UE-ADL reach and its static trial) is sent every 0.2 s.  Two rounds: one spinning
    file at a time (a reader stays free: the good uploads are served), then as many at once as
    there are readers (every reader busy: the good uploads are answered 503 + Retry-After at
    once).  Each spinning file ends at its readers' CPU limit as a 422."""
    import threading

    sys.path.insert(0, str(ROOT))
    from reachlab.io import write_c3d
    from tests.c3d_damage import HANG_RECIPES, with_name_length
    from tests.mocap.mocap_synth import reach_markers, synthetic_reach

    with tempfile.TemporaryDirectory() as tmp:
        written = write_c3d(Path(tmp) / "w.c3d", *reach_markers(synthetic_reach()), 100.0)
        sources = {"fixture": (UE_ADL.parent / "formats" / "pyomeca_markers_analogs.c3d"),
                   "written": written}  # fmt: skip
        hangs = {f"hang-{k}.c3d": with_name_length(sources[k].read_bytes(), *v)
                 for k, v in HANG_RECIPES.items()}  # fmt: skip
    reach, static = UE_ADL / "ADL001" / "ADL001FR1.csv", UE_ADL / "ADL001" / "ADL001_static.csv"
    good = {"file": (reach.name, reach.read_bytes()), "static": (static.name, static.read_bytes())}
    form = {"subject_id": str(subject_id), "allow_duplicate": "true"}

    def one_round(names: list[str]) -> dict:
        answers: dict[str, dict] = {}

        def spin(name: str) -> None:
            with httpx.Client(base_url=url, timeout=600) as c:
                t0 = time.perf_counter()
                r = c.post("/trials", data=form, files={"file": (name, hangs[name])})
                answers[name] = {"status": r.status_code, "s": round(time.perf_counter() - t0, 2),
                                 "detail": r.json().get("detail", "")[-80:]}  # fmt: skip

        threads = [threading.Thread(target=spin, args=(n,)) for n in names]
        for t in threads:
            t.start()
        good_answers: list[tuple[int, float]] = []
        with httpx.Client(base_url=url, timeout=600) as c:
            while any(t.is_alive() for t in threads):
                t0 = time.perf_counter()
                r = c.post("/trials", data=form, files=good)
                good_answers.append((r.status_code, time.perf_counter() - t0))
                time.sleep(0.2)
        for t in threads:
            t.join()
        codes = collections.Counter(str(code) for code, _ in good_answers)
        return {
            "spinning": answers,
            "good_uploads_meanwhile": dict(codes),
            "good_answer_max_s": round(max((s for _, s in good_answers), default=0.0), 2),
            "good_201_median_s": round(
                statistics.median([s for code, s in good_answers if code == 201] or [0.0]), 2
            ),
        }

    names = sorted(hangs)
    return {
        "one_at_a_time": [one_round([n]) for n in names],
        "all_readers_busy": one_round(names),
    }


async def _http_get(
    reader: asyncio.StreamReader, writer: asyncio.StreamWriter, path: str, headers: str = ""
) -> tuple[bytes, bytes]:
    """One GET on a keep-alive HTTP/1.1 connection: (head, body).  ``headers``: more header
    lines, each ending in CRLF."""
    writer.write(f"GET {path} HTTP/1.1\r\nHost: bench\r\n{headers}\r\n".encode())
    await writer.drain()
    head = await reader.readuntil(b"\r\n\r\n")
    length = 0
    for line in head.split(b"\r\n"):
        if line.lower().startswith(b"content-length:"):
            length = int(line.split(b":", 1)[1])
    return head, await reader.readexactly(length)


async def _client(
    port: int,
    paths: list[str],
    i: int,
    deadline: float,
    period: float,
    lat: dict[str, list[float]],
    errors: dict[str, int],
) -> None:
    """One keep-alive HTTP/1.1 connection sending GETs, every ``period`` s (0: back to back).

    A minimal client on asyncio streams: httpx's AsyncClient was itself the bottleneck with 50
    connections here (about 50 requests/s in all, even for a static file)."""
    reader, writer = await asyncio.open_connection("127.0.0.1", port)
    k = i
    next_at = time.perf_counter() + period * (i / 50.0)
    try:
        while True:
            if period:
                await asyncio.sleep(max(0.0, next_at - time.perf_counter()))
                next_at += period
            if time.perf_counter() >= deadline:
                break
            path = paths[k % len(paths)]
            k += 1
            kind = "trial" if path.startswith("/trials") else "job"
            t0 = time.perf_counter()
            head, _ = await _http_get(reader, writer, path)
            dt = time.perf_counter() - t0
            if head.startswith(b"HTTP/1.1 200"):
                lat[kind].append(dt)
            else:
                errors[kind] += 1
    except (OSError, asyncio.IncompleteReadError):
        errors["connection"] += 1
    finally:
        writer.close()


async def bench_reads(
    port: int, paths: list[str], clients: int, duration: float, rate: float | None
) -> dict:
    """``clients`` connections for ``duration`` s; ``rate`` req/s offered in all (paced
    clients), or None for as fast as the server answers (closed loop)."""
    lat: dict[str, list[float]] = {"trial": [], "job": []}
    errors = {"trial": 0, "job": 0, "connection": 0}
    period = clients / rate if rate else 0.0
    t0 = time.perf_counter()
    await asyncio.gather(*(
        _client(port, paths, i, t0 + duration, period, lat, errors) for i in range(clients)
    ))  # fmt: skip
    wall = time.perf_counter() - t0
    every = lat["trial"] + lat["job"]
    out = {
        "clients": clients,
        "offered_per_s": rate,
        "duration_s": round(wall, 1),
        "requests_per_s": round(len(every) / wall, 1),
        "p50_ms": round(1e3 * pct(every, 0.5), 1),
        "p99_ms": round(1e3 * pct(every, 0.99), 1),
        "errors": sum(errors.values()),
    }
    for kind in ("trial", "job"):
        out[kind] = {
            "requests": len(lat[kind]),
            "p50_ms": round(1e3 * pct(lat[kind], 0.5), 1),
            "p99_ms": round(1e3 * pct(lat[kind], 0.99), 1),
        }
    return out


# --- crowd phase -------------------------------------------------------------------------

CROWD_SUBJECTS, CROWD_TRIALS_EACH, CROWD_JOBS = 24, 20, 60
CLIENT_GIVES_UP = 5.0  # s: a client abandons a request it waited this long for


def _columns(conn: psycopg.Connection, table: str) -> list[str]:
    rows = conn.execute(
        "SELECT column_name FROM information_schema.columns WHERE table_name = %s "
        "AND column_name <> 'id' ORDER BY ordinal_position",
        (table,),
    ).fetchall()
    return [r[0] for r in rows]


def _copy_rows(
    conn: psycopg.Connection, table: str, source_id: int, series: str, values: dict[str, str]
) -> None:
    """INSERT copies of row ``source_id`` of ``table``, one per row of ``series`` (SQL over
    generate_series ``g`` and the source row ``t``); ``values`` overrides columns with SQL
    expressions.  Columns are read from the database, so other migrations' columns come along."""
    cols = _columns(conn, table)
    exprs = ", ".join(values.get(c, f"t.{c}") for c in cols)
    conn.execute(
        f"INSERT INTO {table} ({', '.join(cols)}) SELECT {exprs} FROM {table} t, {series} "
        f"WHERE t.id = {int(source_id)}"
    )


def seed_crowd(db_url: str, subject_id: int, trial_id: int, job_id: int) -> dict:
    """Realistic content, inserted directly (seconds, not the minutes of real uploads and
    solves): copies of a real uploaded trial (its ~40 kB analysis) and of a real job row."""
    s, k, j = CROWD_SUBJECTS, CROWD_TRIALS_EACH, CROWD_JOBS
    done = '{"fraction": 1.0, "message": "1/1 parts done (last: hybrid/P1)"}'
    with psycopg.connect(db_url, autocommit=False) as conn:
        subject = {"name": "'crowd-' || g", "mass": "60 + g % 30", "notes": "'seeded'"}
        _copy_rows(conn, "subjects", subject_id, f"generate_series(1, {s}) g", subject)
        rows = conn.execute("SELECT id FROM subjects WHERE name LIKE 'crowd-%' ORDER BY id")
        ids = [r[0] for r in rows.fetchall()]
        series = f"unnest(ARRAY{ids}) AS s(id), generate_series(0, {k - 1}) g"
        trial = {"subject_id": "s.id", "condition": "'P' || (1 + g % 5)"}
        _copy_rows(conn, "trials", trial_id, series, trial)
        job = {
            "status": "'succeeded'",
            "subject_id": f"(ARRAY{ids})[1 + g % {s}]",
            "progress": f"'{done}'::json",
            "parts_done": "t.parts_total",
            "attempts": "1",
            "worker": "'bench@crowd'",
            "started_at": "now()",
            "finished_at": "now()",
            "heartbeat_at": "now()",
        }
        _copy_rows(conn, "jobs", job_id, f"generate_series(1, {j}) g", job)
        counts = {
            table: conn.execute(f"SELECT count(*) FROM {table}").fetchone()[0]
            for table in ("subjects", "trials", "jobs")
        }
        finished = conn.execute("SELECT count(*) FROM jobs WHERE status = 'succeeded'").fetchone()
        rows = conn.execute("SELECT id FROM trials ORDER BY id DESC LIMIT 50")
        trial_ids = [r[0] for r in rows.fetchall()]
        conn.commit()
    return {**counts, "finished_jobs": finished[0], "subject_ids": ids, "trial_ids": trial_ids}


def dashboard_paths(seeded: dict, job_id: int) -> list[str]:
    """What the dashboard polls or loads on its pages (frontend/views): the jobs list (every
    2 s, and its 20 newest), a job (every 1 s), subjects, a subject's trials (and its count,
    limit=1), a trial."""
    paths = []
    for i, sid in enumerate(seeded["subject_ids"]):
        paths += [
            "/jobs", "/jobs?limit=20", f"/jobs/{job_id}", "/subjects",
            f"/trials?subject_id={sid}", f"/trials?subject_id={sid}&limit=1",
            f"/trials/{seeded['trial_ids'][i % len(seeded['trial_ids'])]}",
        ]  # fmt: skip
    return paths


async def _get(
    port: int, path: str, timeout: float, conn: list, etags: dict[str, str] | None = None
) -> tuple[int, float]:
    """One GET on the keep-alive connection held in ``conn`` (opened when empty); returns
    (status, seconds).  Status 0: connection error; -1: the client gave up (the connection is
    closed: the server sees the request abandoned).  With ``etags`` the client revalidates as
    a browser's HTTP cache does for the dashboard's fetch() calls: it sends the ETag it holds
    for the path as If-None-Match (a 304 is an answer) and keeps the ones it is given."""
    t0 = time.perf_counter()
    try:
        async with asyncio.timeout(timeout):
            if not conn:
                conn.extend(await asyncio.open_connection("127.0.0.1", port))
            held = etags.get(path) if etags is not None else None
            extra = f"If-None-Match: {held}\r\n" if held else ""
            head, _ = await _http_get(*conn, path, extra)
            status = int(head[9:12])
            if etags is not None and status == 200:
                for line in head.split(b"\r\n"):
                    if line.lower().startswith(b"etag:"):
                        etags[path] = line.split(b":", 1)[1].strip().decode()
            return status, time.perf_counter() - t0
    except (TimeoutError, OSError, asyncio.IncompleteReadError, ValueError) as exc:
        if conn:
            conn[1].close()
            conn.clear()
        return (-1 if isinstance(exc, TimeoutError) else 0), time.perf_counter() - t0


async def _crowd_client(
    port: int, paths: list[str], i: int, t0: float, deadline: float, out: list, conditional: bool
) -> None:
    conn: list = []
    etags: dict[str, str] | None = {} if conditional else None
    k = 0
    while True:
        at = t0 + k  # one request a second, every client at the same instants: a burst each
        if at >= deadline:
            break
        await asyncio.sleep(max(0.0, at - time.perf_counter()))
        status, dt = await _get(port, paths[(i + k) % len(paths)], CLIENT_GIVES_UP, conn, etags)
        out.append((status, dt, k))
        k += 1
    if conn:
        conn[1].close()


async def _probe_health(port: int, stop: dict, out: list) -> None:
    """GET /health every 0.25 s, each on a fresh connection and on its own (a slow answer
    does not delay the next probe), until ``stop["at"]``; a probe gives up after 10 s."""

    async def one() -> None:
        t = time.perf_counter()
        status, dt = await _get(port, "/health", 10.0, [])
        out.append((t, status, dt))

    probes = []
    while time.perf_counter() < stop["at"]:
        probes.append(asyncio.create_task(one()))
        await asyncio.sleep(0.25)
    await asyncio.gather(*probes)


async def _running_job(dsn: str, job_id: int, stop: asyncio.Event) -> int:
    """What a worker running a job writes: its progress and heartbeat, here once a second
    (the worker's heartbeat is every 5 s), so the jobs routes' answers change during the burst
    as they do while a job runs.  Returns the number of writes."""
    n = 0
    async with await psycopg.AsyncConnection.connect(dsn, autocommit=True) as conn:
        while not stop.is_set():
            n += 1
            progress = json.dumps({"fraction": 0.5, "message": f"bench tick {n}"})
            await conn.execute(
                "UPDATE jobs SET progress = %s, heartbeat_at = now() WHERE id = %s",
                (progress, job_id),
            )
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(stop.wait(), 1.0)
    return n


def group_cpu_s(pgid: int) -> float:
    """CPU seconds (user + system) used so far by the processes of group ``pgid`` (an API
    server started by ``Proc``: uvicorn, its worker processes, its reader processes)."""
    tick = os.sysconf("SC_CLK_TCK")
    total = 0
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[2]) == pgid:
            total += int(fields[11]) + int(fields[12])
    return total / tick


async def crowd_burst(
    port: int, paths: list[str], clients: int, duration: float, writer: tuple[str, int] | None,
    conditional: bool, pgid: int | None = None,
) -> dict:  # fmt: skip
    """``clients`` dashboards for ``duration`` s.  Besides the latencies: the server's CPU time
    per request (``pgid``: its process group) and this client's, which share the machine's
    cores with it; on a shared machine these say what the latencies would be on a quiet one."""
    after = 5.0  # s of /health probes once the burst's clients are gone
    cpu0, mine0 = (group_cpu_s(pgid) if pgid else 0.0), time.process_time()
    t0 = time.perf_counter() + 0.3
    end = t0 + duration
    results: list[tuple[int, float, int]] = []  # (status, seconds, second of the burst)
    health: list[tuple[float, int, float]] = []
    stop = {"at": float("inf")}
    probe = asyncio.create_task(_probe_health(port, stop, health))
    writes_stop = asyncio.Event()
    writes = asyncio.create_task(_running_job(*writer, writes_stop)) if writer else None
    await asyncio.gather(*(_crowd_client(port, paths, i, t0, end, results, conditional)
                           for i in range(clients)))  # fmt: skip
    done = time.perf_counter()
    cpu, mine = (group_cpu_s(pgid) if pgid else 0.0) - cpu0, time.process_time() - mine0
    writes_stop.set()
    stop["at"] = done + after
    # Right after the burst (its clients gone): how long does a fresh list request take?
    first_after = await _get(port, "/jobs?limit=20", 30.0, [])
    await probe
    ok = [dt for status, dt, _ in results if status in (200, 304)]
    # The first second is a cold start: nothing in memory yet (as after a restart).
    warm = [dt for status, dt, k in results if status in (200, 304) and k > 0]
    errors: dict[str, int] = {}
    for status, _, _ in results:
        if status not in (200, 304):
            key = {-1: "gave_up", 0: "connection"}.get(status, str(status))
            errors[key] = errors.get(key, 0) + 1

    def summary(rows: list[tuple[float, int, float]]) -> dict:
        lat = [dt for _, _, dt in rows]
        return {
            "probes": len(rows),
            "failed": sum(1 for _, status, _ in rows if status != 200),
            "p50_ms": round(1e3 * pct(lat, 0.5), 1),
            "max_ms": round(1e3 * max(lat), 1) if lat else None,
        }

    return {
        "clients": clients,
        "requests": len(results),
        "not_modified": sum(1 for status, _, _ in results if status == 304),
        "p50_ms": round(1e3 * pct(ok, 0.5), 1),
        "p99_ms": round(1e3 * pct(ok, 0.99), 1),
        "p99_ms_after_first_second": round(1e3 * pct(warm, 0.99), 1),
        "max_ms": round(1e3 * max(ok), 1) if ok else None,
        "errors": sum(errors.values()),
        "errors_by_kind": errors,
        "job_writes": await writes if writes else 0,
        "server_cpu_ms_per_request": round(1e3 * cpu / len(results), 2) if pgid else None,
        "client_cpu_ms_per_request": round(1e3 * mine / len(results), 2),
        "first_request_after_ms": round(1e3 * first_after[1], 1),
        "first_request_after_status": first_after[0],
        "health_during": summary([h for h in health if h[0] < done]),
        "health_after": summary([h for h in health if h[0] >= done]),
    }


def bench_crowd(
    servers: dict[str, tuple[int, int]], paths: list[str], duration: float,
    writer: tuple[str, int] | None, conditional: bool,
) -> dict:  # fmt: skip
    """Bursts of 50, 100 and 200 clients on each server in ``servers`` (label: (port, process
    group)), the servers' turns alternating so that the machine's drifting load falls on all
    alike."""
    out: dict[str, dict] = {label: {} for label in servers}
    order = list(servers)
    for clients in (50, 100, 200):
        for label in order:
            port, pgid = servers[label]
            burst = crowd_burst(port, paths, clients, duration, writer, conditional, pgid)
            out[label][f"clients_{clients}"] = asyncio.run(burst)
            time.sleep(2.0)
        order.reverse()
    if len(servers) == 1:
        return out[order[0]]
    first, *others = list(servers)
    for other in others:  # > 1: the first server is faster
        out[f"p99_ratio_{other}_to_{first}"] = {
            f"clients_{n}": round(out[other][f"clients_{n}"]["p99_ms"]
                                  / out[first][f"clients_{n}"]["p99_ms"], 2)
            for n in (50, 100, 200)
        }  # fmt: skip
    return out


def run_jobs(client: httpx.Client, n: int, params: dict) -> float:
    """Submit ``n`` jobs at once; wall time from the first creation to the last finish, read
    from the jobs table's own timestamps (the polling here does not enter the figure)."""
    ids = {client.post("/jobs", json={"kind": "simulate", "params": params}).json()["id"]
           for _ in range(n)}  # fmt: skip
    while True:
        rows = client.get("/jobs", params={"kind": "simulate", "limit": 1000}).json()["items"]
        mine = [j for j in rows if j["id"] in ids]
        bad = [j for j in mine if j["status"] in ("failed", "cancelled")]
        if bad:
            raise SystemExit(f"bench: job {bad[0]['id']} {bad[0]['status']}: {bad[0]['error']}")
        if len(mine) == n and all(j["status"] == "succeeded" for j in mine):
            break
        time.sleep(0.5)
    start = min(datetime.fromisoformat(j["created_at"]) for j in mine)
    end = max(datetime.fromisoformat(j["finished_at"]) for j in mine)
    return (end - start).total_seconds()


def bench_jobs(client: httpx.Client, env: dict, logs: Path, n: int, workers: int) -> dict:
    params = {"models": ["hybrid"], "conditions": ["P1"]}
    procs = [start_worker(env, logs, f"bench{workers}-{i}") for i in range(workers)]
    try:
        run_jobs(client, 4 * workers, params)  # every worker builds its NLP before the clock
        wall = run_jobs(client, n, params)
    finally:
        for p in procs:
            p.stop()
    return {"workers": workers, "jobs": n, "wall_s": round(wall, 2),
            "jobs_per_min": round(60 * n / wall, 1)}  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short phases (a smoke run)")
    ap.add_argument("--server-workers", type=int, default=2, help="uvicorn worker processes")
    ap.add_argument("--repeats", type=int, default=2, help="runs of each worker count")
    ap.add_argument("--skip-jobs", action="store_true", help="no job throughput phase")
    ap.add_argument("--only", choices=["crowd", "hostile"], help="one phase (after one upload)")
    ap.add_argument(
        "--baseline", type=Path, metavar="CHECKOUT",
        help="crowd phase: also a server with this checkout's code (e.g. a worktree of main) on "
        "the same database, the bursts alternating between the two; prints their p99 ratios",
    )  # fmt: skip
    ap.add_argument("--no-conditional", action="store_true",
                    help="crowd clients never send If-None-Match (no HTTP cache)")  # fmt: skip
    ap.add_argument("--no-job-writes", action="store_true",
                    help="crowd phase without the running job's progress writes")  # fmt: skip
    args = ap.parse_args()
    n_uploads, duration, n_jobs = (5, 5.0, 10) if args.quick else (30, 30.0, 50)
    if args.only:
        n_uploads, args.skip_jobs = 1, True
    if not UE_ADL.is_dir():
        raise SystemExit(f"bench: {UE_ADL} is absent")

    procs: list[Proc] = []
    result: dict = {"machine": {"cpus": os.cpu_count(), "loadavg_1m": os.getloadavg()[0]}}
    queue = f"bench-{secrets.token_hex(3)}"
    try:
        with bench_database("reachlab-bench-") as (env, work):
            env.update({"REACHLAB_BROKER_URL": "redis://127.0.0.1:6379/12",
                        "REACHLAB_QUEUE": queue})  # fmt: skip
            api, url = start_api(env, work / "api.log", args.server_workers)
            procs.append(api)
            port = int(url.rsplit(":", 1)[1])
            with httpx.Client(base_url=url, timeout=120) as client:
                run_phases(args, client, env, work, port, n_uploads, duration, n_jobs, procs,
                           result)  # fmt: skip
            result["machine"]["loadavg_1m_end"] = os.getloadavg()[0]
            for p in procs:
                p.stop()
    finally:
        for p in procs:
            p.stop()
        import redis

        r = redis.Redis(host="127.0.0.1", port=6379, db=12)
        r.delete(queue, f"{queue}.interactive", f"{queue}.batch")
        r.close()
    print(json.dumps(result, indent=2))


def run_phases(
    args: argparse.Namespace, client: httpx.Client, env: dict, work: Path, port: int,
    n_uploads: int, duration: float, n_jobs: int, procs: list[Proc], result: dict,
) -> None:  # fmt: skip
    subject = client.post("/subjects", json=subject_row()).json()
    result["upload"], trial_ids = bench_uploads(client, subject["id"], n_uploads)
    if args.only in (None, "hostile"):
        result["hostile"] = bench_hostile(str(client.base_url).rstrip("/"), subject["id"])
        if args.only:
            return
    job = client.post("/jobs", json={"kind": "simulate"}).json()  # a job row to read
    paths = [f"/trials/{trial_ids[0]}", f"/jobs/{job['id']}"]
    for p in paths:
        client.get(p).raise_for_status()
    if not args.only:
        result["reads"] = {
            "server_workers": args.server_workers,
            "trial_bytes": len(client.get(paths[0]).content),
            # Discarded from the figures below, reported: each API process opens its pool's
            # connections and fills SQLAlchemy's statement cache on its first requests.
            "warmup": asyncio.run(bench_reads(port, paths, 50, duration / 6, 300.0)),
            "at_300_per_s": asyncio.run(bench_reads(port, paths, 50, duration, 300.0)),
            "at_500_per_s": asyncio.run(bench_reads(port, paths, 50, duration / 2, 500.0)),
            "closed_loop": asyncio.run(bench_reads(port, paths, 50, duration / 2, None)),
        }
    dsn = env["REACHLAB_DATABASE_URL"].replace("+psycopg", "")
    seeded = seed_crowd(dsn, subject["id"], trial_ids[0], job["id"])
    servers = {"this": (port, procs[0].p.pid)}
    if args.baseline:
        base, base_url = start_api(env, work / "api-baseline.log", args.server_workers,
                                   root=args.baseline.resolve())  # fmt: skip
        procs.append(base)
        servers["baseline"] = (int(base_url.rsplit(":", 1)[1]), base.p.pid)
    conditional = not args.no_conditional
    result["crowd"] = {
        "server_workers": args.server_workers,
        "content": {k: v for k, v in seeded.items() if not k.endswith("_ids")},
        "client_gives_up_s": CLIENT_GIVES_UP,
        "conditional_requests": conditional,
        "job_writes_per_s": 0 if args.no_job_writes else 1,
        "baseline": str(args.baseline.resolve()) if args.baseline else None,
        **bench_crowd(servers, dashboard_paths(seeded, job["id"]), 4.0 if args.quick else 10.0,
                      None if args.no_job_writes else (dsn, job["id"]), conditional),
    }  # fmt: skip
    # Alternate 1, 2, 1, 2 workers: the machine's load drifts; medians of each.
    runs: dict[int, list[dict]] = {1: [], 2: []}
    for workers in () if args.skip_jobs else (1, 2) * args.repeats:
        runs[workers].append(bench_jobs(client, env, work, n_jobs, workers))
    if not args.skip_jobs:
        med = {w: round(statistics.median(r["jobs_per_min"] for r in runs[w]), 1) for w in runs}
        result["jobs"] = {
            "kind": "simulate hybrid P1 (one part each)",
            "jobs_per_run": n_jobs,
            "one_worker_jobs_per_min": med[1],
            "two_workers_jobs_per_min": med[2],
            "speedup": round(med[2] / med[1], 2),
            "runs": runs,
        }


if __name__ == "__main__":
    main()
