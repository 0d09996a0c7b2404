"""C3D files that make ezc3d spin for ever, made from good ones (the tests' and bench/'s).

A C3D parameter record starts with its name's length (a signed byte: negative means locked)
and its group's number (negative for a group record), then the name and a 16-bit offset to the
next record.  A name length of 127 makes ezc3d take the next 127 bytes as the name and read the
offset from the wrong place: on POINT:DATA_START of a file ezc3d wrote, and on ANALYSIS:USED of
the pyomeca fixture (a real recording), it then never returns (found by setting each record's
name length to 127 in turn).
"""

from __future__ import annotations

import struct

HANG_RECIPES = {  # (file, group, parameter): name length set to 127
    "fixture": ("ANALYSIS", "USED"),
    "written": ("POINT", "DATA_START"),
}


def records(data: bytes) -> list[tuple[int, str, str]]:
    """(offset, group name, parameter name) of every parameter record, in file order."""
    at = (data[0] - 1) * 512 + 4
    groups: dict[int, str] = {}
    out: list[tuple[int, str, str]] = []
    while at + 4 < len(data):
        name_len, group = struct.unpack("bb", data[at : at + 2])
        if name_len == 0:
            break
        name = data[at + 2 : at + 2 + abs(name_len)].decode("latin-1")
        if group < 0:
            groups[-group] = name
        else:
            out.append((at, groups.get(group, "?"), name))
        (step,) = struct.unpack("<h", data[at + 2 + abs(name_len) : at + 4 + abs(name_len)])
        if step == 0:
            break
        at += 2 + abs(name_len) + step
    return out


def with_name_length(data: bytes, group: str, name: str, length: int = 127) -> bytes:
    """``data`` with the name-length byte of GROUP:NAME set to ``length``."""
    at = next(a for a, g, n in records(data) if (g, n) == (group, name))
    out = bytearray(data)
    out[at] = length
    return bytes(out)
