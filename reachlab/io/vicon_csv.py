"""Vicon Nexus CSV export (the ``Trajectories`` section).

Layout: a section title line (``Trajectories``), the rate, the marker names (each over its X, Y, Z
columns, with the subject prefix ``ADL001:RFTP``), the component row (``Frame,Sub Frame,X,Y,Z...``),
the units row (``mm``), then one line per frame until a blank line or the end.
"""

from __future__ import annotations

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
    first = text_head.lstrip("\ufeff").lstrip().splitlines()[:1]
    return bool(first) and first[0].split(",", 1)[0].strip().lower() in ("trajectories", "devices")


def read(text: str, source: str, *, units: str | None = None, max_gap: int = 10) -> MarkerData:
    lines = text.lstrip("\ufeff").splitlines()
    start = next(
        (i for i, ln in enumerate(lines) if ln.split(",", 1)[0].strip().lower() == "trajectories"),
        None,
    )
    if start is None:
        raise InputError(source, "no 'Trajectories' section: not a Vicon Nexus marker export")
    if len(lines) < start + 5:
        raise InputError(source, "the Trajectories header is incomplete (needs 5 lines)")
    rate = check_rate(lines[start + 1].split(",", 1)[0].strip(), source, line=start + 2)
    names = split_header(lines[start + 2], ",", source, start + 3)
    comps = [c.strip().upper() for c in split_header(lines[start + 3], ",", source, start + 4)]
    ncols = len(comps)
    if ncols < 4 or not comps[0].lower().startswith(("frame", "field")):
        raise InputError(
            source, "expected the component row 'Frame,Sub Frame,X,Y,Z,...'", line=start + 4
        )
    unit_line = split_header(lines[start + 4], ",", source, start + 5)
    data_start = start + 5
    declared = {u.strip() for u in unit_line[2:] if u.strip()}
    if not declared:
        raise InputError(source, "the units row is empty", line=start + 5)
    if all(_is_number(u) for u in declared):
        # no units row: the line is already data
        if units is None:
            raise InputError(
                source, "the units row is missing (give the units explicitly)", line=start + 5
            )
        data_start = start + 4
        unit_name = units
    else:
        if len(declared) > 1:
            raise InputError(
                source, f"mixed units {sorted(declared)} in the units row", line=start + 5
            )
        unit_name = units or declared.pop()
    scale = unit_scale(unit_name, source, line=start + 5)

    columns: list[int] = []
    raw_labels: list[str] = []
    for j, name in enumerate(names):
        if not name.strip():
            continue
        if j + 2 >= ncols or comps[j : j + 3] != ["X", "Y", "Z"]:
            raise InputError(
                source,
                f"marker {name.strip()!r} does not head an X, Y, Z column triple",
                line=start + 3,
            )
        columns.append(j)
        raw_labels.append(name)
    if not columns:
        raise InputError(source, "no marker names in the header", line=start + 3)
    labels = check_labels(raw_labels, source)

    body = lines[data_start:]
    end = next((k for k, ln in enumerate(body) if not ln.strip(",; \t")), len(body))
    body = body[:end]
    if not body:
        raise InputError(source, "the Trajectories section has no data rows")
    arr = parse_numeric_rows(body, ",", ncols, data_start + 1, source)
    idx = np.array(columns)[:, None] + np.arange(3)[None, :]
    raw = arr[:, idx]  # (n, m, 3)
    return finish(labels, raw, scale, rate, source, "vicon_csv", unit_name, max_gap=max_gap)


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True
