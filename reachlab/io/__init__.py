"""Marker recordings in: C3D, Vicon Nexus CSV, TRC and plain CSV, all to one MarkerData.

``read_markers`` never lets a parser's own exception escape: anything wrong with the file is an
InputError naming the file and the problem, so the API can answer 4xx.
"""

from __future__ import annotations

from pathlib import Path

from reachlab.errors import InputError, ReachlabError
from reachlab.io import c3d, plain_csv, trc, vicon_csv
from reachlab.io import isolation as sandbox
from reachlab.io._common import DEFAULT_MAX_BYTES, DEFAULT_MAX_GAP, MarkerData, source_name
from reachlab.io.c3d import write_c3d
from reachlab.io.trc import write_trc
from reachlab.io.vertical import CSV_UP, TRC_UP, VICON_CSV_UP

FORMATS = ("c3d", "vicon_csv", "trc", "csv")

__all__ = ["FORMATS", "MarkerData", "detect_format", "read_markers", "write_c3d", "write_trc"]


def detect_format(data: bytes, name: str) -> str:
    """The format from the content (extensions lie): a C3D by its key and parameter section,
    TRC and Vicon Nexus CSV by their first lines; the extension only for a plain CSV and to
    name what a ``.c3d`` should have been.  Anything else is an unknown format."""
    suffix = Path(name).suffix.lower()
    if c3d.looks_like(data):
        return "c3d"
    text = data[:4096].decode("utf-8", errors="replace")
    if trc.looks_like(text):
        return "trc"
    if vicon_csv.looks_like(text):
        return "vicon_csv"
    if suffix == ".c3d":
        return "c3d"
    if suffix in (".csv", ".txt") and "," in text:
        return "csv"
    raise InputError(
        name,
        "unknown file format (expected C3D, Vicon Nexus CSV, TRC or a CSV with "
        "time and <marker>_x/_y/_z columns)",
    )


def read_markers(
    source: str | Path | bytes,
    *,
    filename: str | None = None,
    fmt: str | None = None,
    units: str | None = None,
    max_bytes: int = DEFAULT_MAX_BYTES,
    max_gap: int = DEFAULT_MAX_GAP,
) -> MarkerData:
    """Read a marker recording from a path or bytes (give ``filename`` with bytes).

    ``fmt`` in {"c3d", "vicon_csv", "trc", "csv"} or None to detect; ``units`` overrides or
    supplies the file's length units; files above ``max_bytes`` are refused before reading;
    interior gaps up to ``max_gap`` frames are filled by spline interpolation.
    """
    name = source_name(source, filename)
    if sandbox.current() is not None:
        return _read_isolated(source, name, fmt, units, max_bytes, max_gap)
    return _read_guarded(source, name, fmt, units, max_bytes, max_gap)


def _read_isolated(
    source: str | Path | bytes,
    name: str,
    fmt: str | None,
    units: str | None,
    max_bytes: int,
    max_gap: int,
) -> MarkerData:
    """The whole reading in a reader process of the installed sandbox: a 40 MB CSV costs that
    process its memory and time, not the API's, and a native reader that hangs or crashes is
    ended there.  ``sandbox.ReadersBusy`` (every reader busy) passes through."""
    if isinstance(source, bytes | bytearray | memoryview):
        source = bytes(source)
        size = len(source)
    else:
        source = str(source)
        size = Path(source).stat().st_size if Path(source).is_file() else 0
    if size > max_bytes:  # before the bytes travel
        raise InputError(name, f"file of {size} bytes exceeds the limit of {max_bytes}")
    args = (source, name, fmt, units, max_bytes, max_gap)
    try:
        tag, value = sandbox.run("reachlab.io:_read_in_child", *args, size=size)
    except sandbox.ReaderFailure as exc:
        if exc.raised:  # the reader's own bug, not caught as an InputError
            raise InputError(name, f"unreadable file ({exc.raised}: {exc})") from None
        raise InputError(name, f"could not be read: {exc}") from None
    if tag == "error":
        raise value
    return value


def _read_in_child(
    source: str | bytes,
    name: str,
    fmt: str | None,
    units: str | None,
    max_bytes: int,
    max_gap: int,
) -> tuple[str, MarkerData | ReachlabError]:
    """A reader process's side: the markers, or the error itself (it pickles whole, with
    its file, line and marker).  A MemoryError goes to the sandbox, which starts a fresh
    process after one (native code may have run out midway) and names its memory limit."""
    try:
        return "ok", _read(source, name, fmt, units, max_bytes, max_gap)
    except ReachlabError as exc:
        return "error", exc
    except MemoryError:
        raise
    except Exception as exc:
        return "error", _unreadable(name, exc)


def _read_guarded(
    source: str | Path | bytes,
    name: str,
    fmt: str | None,
    units: str | None,
    max_bytes: int,
    max_gap: int,
) -> MarkerData:
    try:
        return _read(source, name, fmt, units, max_bytes, max_gap)
    except ReachlabError:
        raise
    except MemoryError:
        raise InputError(name, "the recording does not fit in memory") from None
    except Exception as exc:
        raise _unreadable(name, exc) from None


def _unreadable(name: str, exc: Exception) -> InputError:
    # a parser bug or an exotic file: still the user's 4xx
    return InputError(name, f"unreadable file ({type(exc).__name__}: {exc})")


def _read(
    source: str | Path | bytes,
    name: str,
    fmt: str | None,
    units: str | None,
    max_bytes: int,
    max_gap: int,
) -> MarkerData:
    path: Path | None = None
    if isinstance(source, bytes | bytearray | memoryview):
        data = bytes(source)
        if len(data) > max_bytes:
            raise InputError(name, f"file of {len(data)} bytes exceeds the limit of {max_bytes}")
    else:
        path = Path(source)
        if not path.is_file():
            raise InputError(name, "no such file")
        size = path.stat().st_size
        if size > max_bytes:
            raise InputError(name, f"file of {size} bytes exceeds the limit of {max_bytes}")
        data = path.read_bytes()
    if not data.strip():
        raise InputError(name, "empty file (0 bytes of data)")
    if fmt is None:
        fmt = detect_format(data, name)
    elif fmt not in FORMATS:
        raise InputError(name, f"unknown format {fmt!r}; expected one of {', '.join(FORMATS)}")
    if fmt == "c3d":
        return c3d.read(data, name, path=path, units=units, max_gap=max_gap)
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError:
        try:
            text = data.decode("latin-1")
        except UnicodeDecodeError:  # pragma: no cover - latin-1 decodes every byte
            raise InputError(name, "not a text file") from None
    if "\x00" in text:
        raise InputError(name, f"binary content in a {fmt} file")
    reader = {"vicon_csv": vicon_csv.read, "trc": trc.read, "csv": plain_csv.read}[fmt]
    markers = reader(text, name, units=units, max_gap=max_gap)
    if markers.up is None:  # the format's documented convention (reachlab.io.vertical)
        markers.up, markers.up_why = {"trc": TRC_UP, "vicon_csv": VICON_CSV_UP}.get(fmt, CSV_UP)
    return markers
