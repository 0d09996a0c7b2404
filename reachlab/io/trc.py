"""TRC marker files (OpenSim / Motion Analysis), tab-separated or comma-separated.

Header: ``PathFileType`` line, a key line and a value line (DataRate, NumFrames, NumMarkers,
Units, ...), the marker-name line (``Frame#, Time, M1, , , M2 ...``), the component line
(``X1 Y1 Z1 ...``), sometimes a blank line, then the frames.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np

from reachlab.errors import InputError
from reachlab.io._common import (
    MarkerData,
    check_labels,
    check_rate,
    finish,
    parse_numeric_rows,
    split_header,
    unit_scale,
)


def looks_like(text_head: str) -> bool:
    return text_head.lstrip("\ufeff").lstrip().lower().startswith("pathfiletype")


def read(text: str, source: str, *, units: str | None = None, max_gap: int = 10) -> MarkerData:
    lines = text.lstrip("\ufeff").splitlines()
    if len(lines) < 5 or not looks_like(lines[0]):
        raise InputError(source, "not a TRC file (needs the PathFileType header and 5 lines)")
    delim = "\t" if "\t" in lines[0] else ","
    keys = [k.strip() for k in split_header(lines[1], delim, source, 2)]
    values = [v.strip() for v in split_header(lines[2], delim, source, 3)]
    header = {k.lower(): v for k, v in zip(keys, values, strict=False) if k}
    if "datarate" not in header and "camerarate" not in header:
        raise InputError(source, "the header has no DataRate", line=2)
    rate = check_rate(header.get("datarate") or header.get("camerarate"), source, line=3)
    unit_name = units or header.get("units")
    if not unit_name:
        raise InputError(source, "the header declares no Units (give the units explicitly)", line=2)
    scale = unit_scale(unit_name, source, line=3)

    names = split_header(lines[3], delim, source, 4)
    if len(names) < 3 or not names[0].strip().lower().startswith("frame"):
        raise InputError(source, "expected the marker-name line 'Frame#, Time, ...'", line=4)
    raw_labels = [n for n in names[2:] if n.strip()]
    if not raw_labels:
        raise InputError(source, "no marker names in the header", line=4)
    positions_in_line = [j for j, n in enumerate(names) if j >= 2 and n.strip()]
    if any(b - a != 3 for a, b in itertools.pairwise(positions_in_line)):
        raise InputError(source, "marker names are not spaced by X, Y, Z column triples", line=4)
    labels = check_labels(raw_labels, source)
    ncols = 2 + 3 * len(labels)
    notes: list[str] = []
    declared = _count(header, "NumMarkers", source)
    if declared is not None and declared != len(labels):
        raise InputError(
            source, f"NumMarkers says {declared} but {len(labels)} marker names follow", line=3
        )

    body = lines[5:]
    first = 6
    while body and not body[0].strip(delim + " \r"):
        body, first = body[1:], first + 1
    end = next((k for k, ln in enumerate(body) if not ln.strip(delim + " \r")), len(body))
    runs_to_the_end = end == len(body)
    body = body[:end]
    if not body:
        raise InputError(source, "the file has no data rows")
    _check_complete(text, body, delim, ncols, first, runs_to_the_end, header, source)
    arr = parse_numeric_rows(body, delim, ncols, first, source)
    _check_time(arr[:, 1], first, source)
    raw = arr[:, 2:].reshape(len(arr), len(labels), 3)
    return finish(labels, raw, scale, rate, source, "trc", unit_name, max_gap=max_gap, notes=notes)


def _check_complete(
    text: str,
    body: list[str],
    delim: str,
    ncols: int,
    first: int,
    runs_to_the_end: bool,
    header: dict[str, str],
    source: str,
) -> None:
    """A cut file is refused, not analysed short: its last row ends mid-row (fewer cells and no
    line end; exporters drop trailing empty cells but still end the line), or the rows disagree
    with the header's NumFrames."""
    last = body[-1].rstrip("\r")
    if runs_to_the_end and not text.endswith(("\n", "\r")) and last.count(delim) + 1 < ncols:
        raise InputError(
            source,
            f"the file ends mid-row ({last.count(delim) + 1} of {ncols} cells and no line end): "
            "it was cut short",
            line=first + len(body) - 1,
        )
    frames = _count(header, "NumFrames", source)
    if frames is not None and frames != len(body):
        raise InputError(
            source,
            f"the header's NumFrames says {frames} but {len(body)} rows of frames follow "
            f"(lines {first}-{first + len(body) - 1}): a cut file? (trimmed on purpose: set "
            f"NumFrames to {len(body)})",
            line=3,
        )


def _count(header: dict[str, str], key: str, source: str) -> int | None:
    """The header's NumFrames / NumMarkers as a count (None when absent or blank); anything but
    a whole number >= 1 is refused ("-5", "1e9", "abc"), not passed over."""
    text = header.get(key.lower(), "")
    if not text:
        return None
    if not (text.isascii() and text.isdigit()) or int(text) < 1:
        problem = f"the header's {key} is {text!r}, not a count of 1 or more"
        raise InputError(source, problem, line=3)
    return int(text)


def _check_time(time: np.ndarray, first: int, source: str) -> None:
    """The Time column must increase from row to row: frames out of order (time running
    backwards, or one time twice) would be analysed as a movement that never happened."""
    seen = np.flatnonzero(np.isfinite(time))
    steps = np.diff(time[seen])
    if (bad := np.flatnonzero(steps <= 0)).size:
        k = seen[bad[0] + 1]
        before = time[seen[bad[0]]]
        what = "runs backwards" if time[k] < before else "repeats"
        raise InputError(
            source,
            f"the Time column {what}: {time[k]:g} s after {before:g} s (frames out of order)",
            line=first + int(k),
        )


def write_trc(
    path: str | Path,
    labels: list[str],
    positions: np.ndarray,
    rate: float,
    units: str = "mm",
) -> Path:
    """Write a tab-separated TRC (OpenSim layout).  ``positions`` (n, m, 3) are in metres."""
    path = Path(path)
    positions = np.asarray(positions, dtype=float)
    n, m, _ = positions.shape
    scale = unit_scale(units, str(path))
    values = positions / scale
    head = [
        f"PathFileType\t4\t(X/Y/Z)\t{path.name}",
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\t"
        "OrigNumFrames",
        f"{rate:g}\t{rate:g}\t{n}\t{m}\t{units}\t{rate:g}\t1\t{n}",
        "Frame#\tTime\t" + "\t".join(f"{lab}\t\t" for lab in labels).rstrip("\t"),
        "\t\t" + "\t".join(f"X{k + 1}\tY{k + 1}\tZ{k + 1}" for k in range(m)),
        "",
    ]
    rows = []
    for i in range(n):
        cells = [str(i + 1), f"{i / rate:.6f}"]
        cells += ["" if not np.isfinite(v) else f"{v:.6f}" for v in values[i].ravel()]
        rows.append("\t".join(cells))
    path.write_text("\n".join(head + rows) + "\n")
    return path
