"""Malformed files through the upload route: each a 4xx problem+json naming the problem, and
not a single row written (checked in PostgreSQL directly, not through the API)."""

from __future__ import annotations

import random
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from tests.service.conftest import UPLOAD_LIMIT, db_rows, problem_ok

pytestmark = pytest.mark.service

C3D = "formats/pyomeca_markers_analogs.c3d"
VICON = "ue_adl/ADL001/ADL001FR1.csv"
STATIC = "ue_adl/ADL001/ADL001_static.csv"


def _vicon(shared: Path) -> list[str]:
    return (shared / VICON).read_text(encoding="utf-8-sig").splitlines()


def _text(lines: list[str]) -> bytes:
    return ("\n".join(lines) + "\n").encode()


def _plain_csv(shared: Path, tmp: Path, mutate: Callable[[list[str], list[list[str]]], None]):
    from reachlab.io import read_markers

    data = read_markers(shared / VICON)
    n = min(data.positions.shape[0], 120)
    header = ["time"] + [f"{lab}_{c}" for lab in data.labels for c in "xyz"]
    rows = [
        [f"{i / data.rate:.4f}", *(f"{v * 1000:.3f}" for v in data.positions[i].ravel())]
        for i in range(n)
    ]
    mutate(header, rows)
    return (",".join(header) + "\n" + "\n".join(",".join(r) for r in rows) + "\n").encode()


def _drop_column(header: list[str], rows: list[list[str]]) -> None:
    j = header.index("RFTP_z")
    del header[j]
    for r in rows:
        del r[j]


def _duplicate_column(header: list[str], rows: list[list[str]]) -> None:
    header.append(header[1])
    for r in rows:
        r.append(r[1])


def _all_nan_trc(shared: Path, tmp: Path) -> bytes:
    from reachlab.io import read_markers, write_trc

    data = read_markers(shared / VICON)
    path = write_trc(tmp / "nan.trc", data.labels, np.full_like(data.positions, np.nan), data.rate)
    return path.read_bytes()


def _line(lines: list[str], i: int, col: int, value: str) -> list[str]:
    cells = lines[i].split(",")
    cells[col] = value
    lines[i] = ",".join(cells)
    return lines


# name -> (filename, bytes builder (shared, tmp) -> bytes); every case of the mocap issue.
CASES: dict[str, tuple[str, Callable[[Path, Path], bytes]]] = {
    "truncated c3d": ("cut.c3d", lambda s, t: (s / C3D).read_bytes()[:100_000]),
    "corrupt c3d": (
        "noise.c3d",
        lambda s, t: (
            (s / C3D).read_bytes()[:512]
            + bytes(random.Random(1).randrange(256) for _ in range(4096))
        ),
    ),
    "c3d header only": ("head.c3d", lambda s, t: (s / C3D).read_bytes()[:600]),
    "text named .c3d": ("text.c3d", lambda s, t: b"not a C3D file\n" * 40),
    "csv missing column": ("missing.csv", lambda s, t: _plain_csv(s, t, _drop_column)),
    "csv duplicated column": ("dup.csv", lambda s, t: _plain_csv(s, t, _duplicate_column)),
    "vicon duplicated marker": (
        "dupmarker.csv",
        lambda s, t: _text(
            [*_vicon(s)[:2], _vicon(s)[2].replace("ADL001:RUAR2", "ADL001:RUAR1"), *_vicon(s)[3:]]
        ),
    ),
    "vicon non-numeric cell": ("cell.csv", lambda s, t: _text(_line(_vicon(s), 20, 7, "12.5mm"))),
    "single frame": ("one.csv", lambda s, t: _text(_vicon(s)[:6])),
    "header only": ("header.csv", lambda s, t: _text(_vicon(s)[:5])),
    "all-NaN markers": ("nan.trc", _all_nan_trc),
    "wrong units": (
        "furlong.csv",
        lambda s, t: _text([*_vicon(s)[:4], _vicon(s)[4].replace("mm", "furlong"), *_vicon(s)[5:]]),
    ),
    "missing units": ("nounits.csv", lambda s, t: _text(_vicon(s)[:4] + _vicon(s)[5:])),
    "mixed units": (
        "mixed.csv",
        lambda s, t: _text([*_vicon(s)[:4], _vicon(s)[4].replace("mm", "m", 3), *_vicon(s)[5:]]),
    ),
    "rate zero": ("rate0.csv", lambda s, t: _text([_vicon(s)[0], "0", *_vicon(s)[2:]])),
    "unknown format": ("data.xyz", lambda s, t: b"some; other; format\n1; 2; 3\n"),
    "empty file": ("empty.csv", lambda s, t: b""),
    "blank file": ("blank.trc", lambda s, t: b"\n\n   \n"),
}


def _count(url: str) -> int:
    return db_rows(url, "SELECT count(*) FROM trials")[0][0]


@pytest.fixture
def api(make_client, pg_url):
    client = make_client(pg_url)
    subject = client.post("/subjects", json={"name": "bad", "mass": 70, "height": 1.7}).json()
    return client, subject["id"], pg_url


@pytest.mark.parametrize("case", list(CASES))
def test_malformed_file_is_a_422_and_writes_nothing(api, shared_data, tmp_path, case) -> None:
    client, subject_id, url = api
    filename, build = CASES[case]
    content = build(shared_data, tmp_path)
    before = _count(url)
    r = client.post(
        "/trials",
        data={"subject_id": str(subject_id), "condition": "x"},
        files={"file": (filename, content, "application/octet-stream")},
    )
    problem = problem_ok(r, 422)
    assert filename in problem["detail"], problem  # reachlab's message names the file
    assert "Traceback" not in problem["detail"]
    assert _count(url) == before


def test_bad_static_marker_map_and_size(api, shared_data) -> None:
    client, subject_id, url = api
    movement = (shared_data / VICON).read_bytes()
    static = (shared_data / STATIC).read_bytes()
    before = _count(url)

    def post(**extra):
        files = {"file": ("ADL001FR1.csv", movement, "text/csv"), **extra.pop("files", {})}
        return client.post("/trials", data={"subject_id": str(subject_id), **extra}, files=files)

    body = problem_ok(post(files={"static": ("static.csv", static[:300], "text/csv")}), 422)
    assert "static.csv" in body["detail"]
    problem_ok(post(marker_map="{not json"), 422)
    problem_ok(post(marker_map='["elbow"]'), 422)
    body = problem_ok(post(marker_map='{"elbow": "NOPE", "shoulder": "RSHO1"}'), 422)
    assert "NOPE" in body["detail"] or "marker" in body["detail"].lower()
    problem_ok(post(subject_id="999999"), 422)
    problem_ok(post(bar_distance="-1"), 422)
    huge = b"0" * (UPLOAD_LIMIT + 1)
    problem_ok(
        client.post(
            "/trials", data={"subject_id": str(subject_id)}, files={"file": ("huge.c3d", huge)}
        ),
        413,
    )
    assert _count(url) == before
    # ...and the same file with its good static is accepted: the refusals were about the input.
    ok = post(files={"static": ("static.csv", static, "text/csv")})
    assert ok.status_code == 201, ok.text
    assert _count(url) == before + 1
