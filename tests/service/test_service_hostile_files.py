"""Hostile C3D uploads against a running API (uvicorn on PostgreSQL, its reader processes).

A corpus of C3D files with their parameter section damaged (seeded: one byte set, a few bits
flipped, a parameter's dimension count or a dimension rewritten) is uploaded.  ezc3d crashes
(SIGSEGV) on some and tries to allocate ~12 GB on others: the API must answer each with a 4xx
problem+json (or a 201 when the damage still parses into a valid trial), stay up with a bounded
RSS, and leave no temporary file behind.
"""

from __future__ import annotations

import collections
import contextlib
import random
import struct
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx
import pytest

from tests.mocap.mocap_synth import reach_markers, synthetic_reach
from tests.service.conftest import Server, db_rows, wait_for

pytestmark = pytest.mark.service

FIXTURE = "formats/pyomeca_markers_analogs.c3d"
SEED = 20261216
N_SMALL = 240  # mutations of an 11 kB synthetic reach (parsed and analysed in ~10 ms)
N_FIXTURE = 16  # mutations of the 2.2 MB pyomeca fixture (markers and analogs, ~250 ms)
READER_MEMORY_MB = 768
READER_TIME_LIMIT = 3.0  # s; an undamaged file of this size parses in ~10-300 ms
RSS_GROWTH_MB = 150  # bound on the API process's peak RSS above its RSS after one good upload


def _parameters(data: bytes) -> list[dict]:
    """The parameter records of a (well-formed) C3D: where each one's dimension bytes are."""
    at = (data[0] - 1) * 512 + 4
    out = []
    while at + 4 < len(data):
        name_len, group = struct.unpack("bb", data[at : at + 2])
        if name_len == 0:
            break
        offset_at = at + 2 + abs(name_len)
        (step,) = struct.unpack("<h", data[offset_at : offset_at + 2])
        if group > 0:
            name = data[at + 2 : offset_at].decode("latin-1")
            n_dims = data[offset_at + 3]
            out.append({"name": name, "type_at": offset_at + 2, "dims_at": offset_at + 3,
                        "n_dims": n_dims, "end": offset_at + 4 + n_dims})  # fmt: skip
        if step == 0:
            break
        at = offset_at + step
    return out


def _mutate(data: bytes, rng: random.Random) -> bytes:
    params = _parameters(data)
    start, end = (data[0] - 1) * 512, max(p["end"] for p in params) + 64
    out = bytearray(data)
    kind = rng.randrange(3)
    if kind == 0:  # one byte of the parameter section set to anything
        out[rng.randrange(start, end)] = rng.randrange(256)
    elif kind == 1:  # a few flipped bits
        for _ in range(rng.randint(2, 6)):
            out[rng.randrange(start, end)] ^= 1 << rng.randrange(8)
    else:  # a parameter's type, dimension count or one of its dimensions rewritten
        p = rng.choice(params)
        out[rng.randrange(p["type_at"], p["end"])] = rng.randrange(256)
    return bytes(out)


def _set(data: bytes, name: str, field: str, value: int, k: int = 0) -> bytes:
    p = next(p for p in _parameters(data) if p["name"] == name)
    out = bytearray(data)
    out[p["dims_at"] + (k + 1 if field == "dim" else 0)] = value
    return bytes(out)


def _small_c3d(tmp: Path) -> bytes:
    from reachlab.io import write_c3d

    labels, pos = reach_markers(synthetic_reach())
    return write_c3d(tmp / "reach.c3d", labels, pos, 100.0).read_bytes()


def corpus(shared: Path, tmp: Path) -> tuple[bytes, dict[str, bytes], set[str]]:
    """The clean small file, the cases by name, and the names that must be refused as a reader
    crash or its memory limit (the ones the issue reported)."""
    small, fixture = _small_c3d(tmp), (shared / FIXTURE).read_bytes()
    cases = {
        "fixture-origin-dims-f4.c3d": _set(fixture, "ORIGIN", "n_dims", 0xF4),  # SIGSEGV
        "small-corners-dim-cb.c3d": _set(small, "CORNERS", "dim", 0xCB),  # ~12 GB
        "small-origin-dims-f4.c3d": _set(small, "ORIGIN", "n_dims", 0xF4),
    }
    must_fail = set(cases)
    rng = random.Random(SEED)
    for i in range(N_SMALL):
        cases[f"small-{i}.c3d"] = _mutate(small, rng)
    for i in range(N_FIXTURE):
        cases[f"fixture-{i}.c3d"] = _mutate(fixture, rng)
    return small, cases, must_fail


def _status(pid: int) -> dict[str, int]:
    """VmRSS / VmHWM (peak RSS) of a process, in kB."""
    out = {}
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        key, _, value = line.partition(":")
        if key in ("VmRSS", "VmHWM"):
            out[key] = int(value.split()[0])
    return out


def _cpu_ticks(pid: int) -> int:
    """utime + stime of a process, in clock ticks (/proc/PID/stat fields 14 and 15)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(") ", 1)[1].split()
    return int(fields[11]) + int(fields[12])


def _address_limit(pid: int) -> int | None:
    for line in Path(f"/proc/{pid}/limits").read_text().splitlines():
        if line.startswith("Max address space"):
            value = line.split()[3]
            return None if value == "unlimited" else int(value)
    return None


@pytest.fixture(scope="module")
def hostile_server(service_env: dict, logs: Path, work_dir: Path):
    tmpdir = work_dir / "hostile-tmp"  # the API's TMPDIR: every temp file it makes lands here
    tmpdir.mkdir()
    env = {
        **service_env,
        "TMPDIR": str(tmpdir),
        "REACHLAB_READER_PROCESSES": "2",
        "REACHLAB_READER_MEMORY_MB": str(READER_MEMORY_MB),
        "REACHLAB_READER_TIME_LIMIT": str(READER_TIME_LIMIT),
    }
    server = Server(env, logs / "hostile-api.log").start()
    try:
        yield server, tmpdir
    finally:
        server.stop()


def test_mutated_c3d_uploads_never_take_the_api_down(
    hostile_server, shared_data: Path, tmp_path: Path, pg_url: str
) -> None:
    server, tmpdir = hostile_server
    clean, cases, must_fail = corpus(shared_data, tmp_path)
    client = httpx.Client(base_url=server.url, timeout=60)
    subject = client.post("/subjects", json={"name": "hostile", "mass": 70, "height": 1.75})
    subject_id = subject.json()["id"]
    before = db_rows(pg_url, "SELECT count(*) FROM trials")[0][0]

    def upload(name: str, content: bytes) -> httpx.Response:
        return client.post(
            "/trials",
            data={"subject_id": str(subject_id)},
            files={"file": (name, content, "application/octet-stream")},
        )

    assert upload("clean.c3d", clean).status_code == 201  # the reference: the file is good
    rss0 = _status(server.pid)["VmRSS"]
    t0 = time.perf_counter()
    with ThreadPoolExecutor(2) as pool:  # two at a time: both reader processes busy
        answers = dict(zip(cases, pool.map(upload, cases, cases.values()), strict=True))
    elapsed = time.perf_counter() - t0

    outcomes: collections.Counter[str] = collections.Counter()
    for name, r in answers.items():
        if r.status_code == 201:
            outcomes["201 trial"] += 1
            continue
        assert 400 <= r.status_code < 500, (name, r.status_code, r.text[:300])
        assert r.headers["content-type"].startswith("application/problem+json"), name
        detail = r.json()["detail"]
        assert name in detail, (name, detail)
        for key in ("crashed", "memory limit", "time limit", "corrupt C3D"):
            if key in detail:
                outcomes[key] += 1
                break
        else:
            outcomes["other 4xx"] += 1
        if name in must_fail:
            assert r.status_code == 422 and "could not be read" in detail, (name, detail)
    print(f"\n{len(cases)} mutated C3D uploads in {elapsed:.1f} s: {dict(outcomes)}")

    # up, the same process, answering
    assert server.alive(), server.log_text()[-3000:]
    assert client.get("/health").status_code == 200
    assert "Internal Server Error" not in server.log_text()
    # the damage really reached the native reader's failure modes, and each was contained
    assert outcomes["crashed"] >= 2 and outcomes["memory limit"] >= 1, outcomes
    # bounded memory: the API's peak RSS, and each reader process's address-space limit
    peak = _status(server.pid)["VmHWM"]
    growth_mb = (peak - rss0) / 1024
    print(f"API RSS {rss0 / 1024:.0f} MB after one upload, peak {peak / 1024:.0f} MB")
    assert growth_mb < RSS_GROWTH_MB, f"the API's peak RSS grew by {growth_mb:.0f} MB"
    readers = server.children()
    assert len(readers) == 2, readers
    for pid in readers:
        # A reader replaced after a crash sets its limit first thing, before it says "ready"
        # and is given a file: one found still starting gets that moment.
        wait_for(
            lambda pid=pid: _address_limit(pid) == READER_MEMORY_MB * 1024 * 1024,
            10,
            f"reader {pid}'s address-space limit",
        )
    # no temporary file left behind, and a row only for the files that parsed
    assert sorted(p.name for p in tmpdir.iterdir()) == []
    rows = db_rows(pg_url, "SELECT count(*) FROM trials")[0][0]
    assert rows - before == 1 + outcomes["201 trial"]


HANG_CPU_SECONDS = 5  # the readers' CPU limit in the hang test (the default is 2)


@pytest.fixture(scope="module")
def hang_server(service_env: dict, logs: Path):
    """Two readers under their CPU limit only (the wall clock's is far off)."""
    env = {
        **service_env,
        "REACHLAB_READER_PROCESSES": "2",
        "REACHLAB_READER_TIME_LIMIT": "600",
        "REACHLAB_READER_CPU_SECONDS": str(HANG_CPU_SECONDS),
        "REACHLAB_READER_WAIT": "0.5",
    }
    server = Server(env, logs / "hang-api.log").start()
    try:
        yield server
    finally:
        server.stop()


def test_a_c3d_that_spins_the_reader_costs_its_cpu_limit_and_a_busy_pool_is_a_503(
    hang_server, shared_data: Path, tmp_path: Path
) -> None:
    """The two name-length recipes (tests/c3d_damage.py) spin ezc3d for ever: each is a 422
    at the readers' CPU limit, and while both readers spin, another upload is a 503 with
    Retry-After at once, not a wait behind them."""
    import threading

    from tests.c3d_damage import HANG_RECIPES, with_name_length

    clean = _small_c3d(tmp_path)
    sources = {"fixture": (shared_data / FIXTURE).read_bytes(), "written": clean}
    hangs = {f"hang-{k}.c3d": with_name_length(sources[k], *v) for k, v in HANG_RECIPES.items()}
    client = httpx.Client(base_url=hang_server.url, timeout=300)
    sid = client.post("/subjects", json={"name": "hang", "mass": 70, "height": 1.75}).json()["id"]

    def upload(name: str, content: bytes, c: httpx.Client = client) -> httpx.Response:
        return c.post(
            "/trials",
            data={"subject_id": str(sid), "allow_duplicate": "true"},
            files={"file": (name, content, "application/octet-stream")},
        )

    answers: dict[str, httpx.Response] = {}

    def hang(name: str) -> None:
        with httpx.Client(base_url=hang_server.url, timeout=300) as own:
            answers[name] = upload(name, hangs[name], own)

    readers = hang_server.children()
    spun = {pid: _cpu_ticks(pid) for pid in readers}
    spinning = [threading.Thread(target=hang, args=(name,)) for name in hangs]
    for thread in spinning:
        thread.start()
    # both readers at work on the spinning files (their CPU time grows), then another upload
    wait_for(lambda: all(_cpu_ticks(pid) - spun[pid] >= 50 for pid in readers), 120, "both to spin")
    r = upload("clean.c3d", clean)
    while_spinning = all(t.is_alive() for t in spinning)
    for thread in spinning:
        thread.join(timeout=300)
    assert r.status_code == 503, r.text
    assert while_spinning, "the 503 came only after a spinning file was answered"
    assert r.headers["retry-after"] and r.headers["content-type"].startswith(
        "application/problem+json"
    )
    assert "reader processes are busy" in r.json()["detail"]
    for name, answer in answers.items():
        assert answer.status_code == 422, (name, answer.text)
        detail = answer.json()["detail"]
        assert name in detail and "ran past its CPU time limit of" in detail, detail
        limit = float(detail.rsplit(" of ", 1)[1].removesuffix(" s"))  # 5 s + 0.5 s per MB
        assert limit == pytest.approx(HANG_CPU_SECONDS + 0.5 * len(hangs[name]) / 1e6, abs=0.01)
    assert upload("clean.c3d", clean).status_code == 201  # fresh readers serve the next file
    assert len(hang_server.children()) == 2


def test_a_reader_spinning_when_its_api_is_killed_stops_at_its_cpu_limit(
    service_env: dict, logs: Path, tmp_path: Path
) -> None:
    """kill -9 of the API process while its reader spins on a hang recipe: the idle reader
    leaves at once (EOF), the spinning one at its CPU limit, the kernel's (the API that
    enforced the old wall-clock limit is gone)."""
    import os
    import signal
    import threading

    from tests.c3d_damage import HANG_RECIPES, with_name_length

    env = {
        **service_env,
        "REACHLAB_READER_PROCESSES": "2",
        "REACHLAB_READER_TIME_LIMIT": "600",
        "REACHLAB_READER_CPU_SECONDS": "3",
    }
    server = Server(env, logs / "killed-api.log").start()
    readers = server.children()
    try:
        spin = with_name_length(_small_c3d(tmp_path), *HANG_RECIPES["written"])
        spun = {pid: _cpu_ticks(pid) for pid in readers}
        client = httpx.Client(base_url=server.url, timeout=600)
        sid = client.post("/subjects", json={"name": "k", "mass": 70, "height": 1.7}).json()["id"]

        def upload() -> None:
            with contextlib.suppress(httpx.HTTPError):  # its API is killed: no answer
                client.post("/trials", data={"subject_id": str(sid)},
                            files={"file": ("spin.c3d", spin)})  # fmt: skip

        sender = threading.Thread(target=upload, daemon=True)
        sender.start()
        wait_for(lambda: any(_cpu_ticks(p) - spun[p] >= 50 for p in readers), 120, "a spin")
        os.kill(server.pid, signal.SIGKILL)  # the API process alone, not its group

        def gone(pid: int) -> bool:
            try:
                state = Path(f"/proc/{pid}/stat").read_text().rsplit(") ", 1)[1][0]
            except OSError:
                return True
            return state == "Z"

        # 3 s of CPU at most: at load 10 a few times that in wall-clock time
        wait_for(lambda: all(gone(p) for p in readers), 120, "the readers to stop")
        sender.join(timeout=60)
        client.close()
    finally:
        server.stop()
        for pid in readers:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
