"""C3D through ezc3d.

ezc3d accepts some damaged files silently (a truncated file comes back with fewer frames), so
the header's frame count and the file size are checked against what was read.
"""

from __future__ import annotations

import contextlib
import os
import struct
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from reachlab.errors import InputError
from reachlab.io import isolation as sandbox
from reachlab.io._common import MarkerData, check_labels, check_rate, finish, unit_scale
from reachlab.io.vertical import c3d_up, screen_parameters


def looks_like(data: bytes) -> bool:
    """The C3D key: word 1 is the parameter section's block (>= 2) and 0x50, and that block's
    fourth byte a processor type (84 Intel, 85 DEC, 86 MIPS).  The key alone is two bytes many
    binary files share (a PNG starts with 0x89 0x50)."""
    if len(data) < 2 or data[1] != 0x50 or data[0] < 2:
        return False
    at = (data[0] - 1) * 512 + 3
    return len(data) > at and data[at] in (84, 85, 86)


def read(
    data: bytes,
    source: str,
    *,
    path: Path | None = None,
    units: str | None = None,
    max_gap: int = 10,
) -> MarkerData:
    if len(data) < 512 or not looks_like(data):
        raise InputError(source, "not a C3D file (no C3D header and parameter section)")
    try:
        if path is not None:
            points, residuals, params = _load(str(path.resolve()), len(data))
        else:
            with _as_file(data) as name:
                points, residuals, params = _load(name, len(data))
    except (RuntimeError, OSError, ValueError, IndexError, KeyError) as exc:
        if "bad_alloc" in str(exc):  # ezc3d out of memory midway: a reader process starts anew
            raise MemoryError(str(exc)) from None
        raise InputError(source, f"corrupt C3D ({_first_line(exc)})") from None
    except sandbox.ReaderFailure as exc:
        what = f"corrupt C3D ({_first_line(exc)})" if exc.raised else f"could not be read: {exc}"
        raise InputError(source, what) from None

    points = np.asarray(points, dtype=float)  # (4, n_markers, n_frames)
    # ezc3d rewrites its header to the frames it managed to read: use the file's own words
    expected = _announced_frames(data)
    if expected is not None and points.shape[2] < expected:
        raise InputError(
            source,
            f"truncated C3D: the header announces {expected} frames, the file holds "
            f"{points.shape[2]}",
        )
    _check_size(data, source, points.shape[2])
    labels_raw = list(params["LABELS"]["value"])
    n_markers = points.shape[1]
    if len(labels_raw) < n_markers:  # long label lists continue in LABELS2, LABELS3 ...
        for extra in ("LABELS2", "LABELS3", "LABELS4"):
            if extra in params:
                labels_raw += list(params[extra]["value"])
    labels_raw = [_text(x) for x in labels_raw[:n_markers]]
    if len(labels_raw) != n_markers:
        raise InputError(source, f"{n_markers} markers but {len(labels_raw)} labels")
    labels = check_labels(labels_raw, source)
    rate = check_rate(params["RATE"]["value"][0] if len(params["RATE"]["value"]) else 0, source)
    declared = params["UNITS"]["value"][0] if len(params.get("UNITS", {}).get("value", [])) else ""
    unit_name = units or declared
    scale = unit_scale(unit_name, source)

    xyz = points[:3].transpose(2, 1, 0).copy()  # (n_frames, n_markers, 3)
    if residuals.size:
        invalid = np.asarray(residuals[0]).T < 0  # C3D marks unseen points by a negative residual
        xyz[invalid] = np.nan
    # some systems write an unseen marker as exactly (0, 0, 0) with a valid residual
    xyz[(xyz == 0.0).all(axis=2)] = np.nan
    markers = finish(labels, xyz, scale, rate, source, "c3d", unit_name, max_gap=max_gap)
    markers.up, markers.up_why = c3d_up(params, source)
    return markers


def _load(path: str, size: int) -> tuple[np.ndarray, np.ndarray, dict]:
    """Points, residuals and the POINT parameters, parsed by ezc3d in the process's sandbox
    when one is installed (the API: a damaged file can crash ezc3d), else here."""
    return sandbox.run("reachlab._c3d_native:load", path, size=size)


@contextlib.contextmanager
def _as_file(data: bytes) -> Iterator[str]:
    """A path that reads as ``data`` (ezc3d opens a path).  On Linux a memory file with no
    name on disk: a reader killed midway (a crash, its CPU limit) leaves nothing behind."""
    here = sandbox.current() is None  # else ezc3d runs in a reader process: a file it can open
    if here and hasattr(os, "memfd_create") and Path("/proc/self/fd").is_dir():
        with open(os.memfd_create("upload.c3d"), "wb") as memory:
            memory.write(data)
            memory.flush()
            yield f"/proc/self/fd/{memory.fileno()}"
        return
    with tempfile.NamedTemporaryFile(suffix=".c3d") as tmp:
        tmp.write(data)
        tmp.flush()
        yield tmp.name


def _text(label: str) -> str:
    """A label as text: ezc3d hands undecodable bytes over as lone surrogates (which no JSON,
    database or HTTP response can encode) and pads with NUL; those become "?" / nothing."""
    return label.encode("utf-8", "replace").decode().replace("\x00", "")


def _first_line(exc: Exception) -> str:
    return (str(exc).splitlines() or [type(exc).__name__])[0][:120]


def _big_endian(data: bytes) -> bool:
    # byte 4 of the parameter section: 84 Intel, 85 DEC (both little-endian integers), 86 MIPS
    at = (data[0] - 1) * 512 + 3
    return len(data) > at and data[at] == 86


def _announced_frames(data: bytes) -> int | None:
    """Frame count from header words 4-5, None when implausible or big-endian (MIPS)."""
    if _big_endian(data):
        return None
    try:
        first, last = struct.unpack("<HH", data[6:10])
    except struct.error:
        return None
    return last - first + 1 if last >= first >= 1 else None


def _check_size(data: bytes, source: str, n_frames: int) -> None:
    """The data section must hold every announced frame (a cut file fails here)."""
    if _big_endian(data):
        return
    try:
        n_points, n_analog, _, _, _, scale, data_start = struct.unpack("<HHHHHfH", data[2:18])
    except struct.error:
        return
    if not (np.isfinite(scale) and data_start >= 2) or n_points > 65000:
        return  # non-Intel layouts: trust ezc3d's own checks
    word = 4 if scale < 0 else 2
    need = (data_start - 1) * 512 + n_frames * (4 * n_points + n_analog) * word
    if len(data) < need:
        raise InputError(
            source, f"truncated C3D: {len(data)} bytes where the header needs {need} bytes"
        )


def write_c3d(
    path: str | Path, labels: list[str], positions: np.ndarray, rate: float, up: str = "+z"
) -> Path:
    """Write markers (n, m, 3) in metres as a C3D in millimetres; NaN -> residual -1.

    ``up`` is the positions' vertical axis, written as POINT:X_SCREEN / Y_SCREEN so that
    readers (reachlab's included) know it."""
    import ezc3d

    path = Path(path)
    positions = np.asarray(positions, dtype=float)
    n, m, _ = positions.shape
    c3d = ezc3d.c3d()
    c3d["parameters"]["POINT"]["RATE"]["value"] = [float(rate)]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = list(labels)
    c3d["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    x_screen, y_screen = screen_parameters(up)
    c3d.add_parameter("POINT", "X_SCREEN", [x_screen])
    c3d.add_parameter("POINT", "Y_SCREEN", [y_screen])
    pts = np.ones((4, m, n))
    mm = positions.transpose(2, 1, 0) * 1e3
    seen = np.isfinite(mm).all(axis=0)
    pts[:3] = np.where(seen[None], mm, 0.0)
    c3d["data"]["points"] = pts
    residuals = np.where(seen, 0.0, -1.0)[None]
    c3d["data"]["meta_points"]["residuals"] = residuals
    c3d["data"]["meta_points"]["camera_masks"] = np.zeros((7, m, n), dtype=bool)
    c3d.write(str(path))
    return path
