"""Bad files: every one is an InputError naming the file and the problem, nothing else escapes."""

from __future__ import annotations

import os
import random
from pathlib import Path

import numpy as np
import pytest
from mocap_synth import reach_markers, synthetic_reach

from reachlab.analysis import load_trial
from reachlab.errors import InputError, MarkerMapError
from reachlab.io import read_markers, write_c3d, write_trc

C3D = "formats/pyomeca_markers_analogs.c3d"
VICON = "ue_adl/ADL001/ADL001FR1.csv"


def _vicon_lines(shared_data: Path) -> list[str]:
    return (shared_data / VICON).read_text(encoding="utf-8-sig").splitlines()


def _plain_csv(tmp_path: Path, name: str, header: str, rows: list[str]) -> Path:
    path = tmp_path / name
    path.write_text("\n".join([header, *rows]) + "\n")
    return path


def _good_plain_rows(n: int = 60) -> tuple[str, list[str]]:
    labels, pos = reach_markers(synthetic_reach())
    header = "time," + ",".join(f"{lab}_{c}" for lab in labels for c in "xyz")
    rows = [
        ",".join([f"{i / 100:.2f}", *(f"{v * 1000:.3f}" for v in pos[i].ravel())]) for i in range(n)
    ]
    return header, rows


def case_truncated_c3d(tmp_path, shared_data):
    data = (shared_data / C3D).read_bytes()
    (tmp_path / "cut.c3d").write_bytes(data[:100_000])
    return tmp_path / "cut.c3d", "truncated"


def case_corrupt_c3d(tmp_path, shared_data):
    data = bytearray((shared_data / C3D).read_bytes()[:512])
    data += bytes(random.Random(1).randrange(256) for _ in range(4096))
    (tmp_path / "noise.c3d").write_bytes(bytes(data))
    return tmp_path / "noise.c3d", "c3d"


def case_zeroed_c3d(tmp_path, shared_data):
    data = (shared_data / C3D).read_bytes()
    start = (int.from_bytes(data[16:18], "little") - 1) * 512  # header word 9: data block
    (tmp_path / "zeros.c3d").write_bytes(data[:start] + bytes(len(data) - start))
    return tmp_path / "zeros.c3d", "no marker"


def case_c3d_header_only(tmp_path, shared_data):
    (tmp_path / "head.c3d").write_bytes((shared_data / C3D).read_bytes()[:600])
    return tmp_path / "head.c3d", "c3d"


def case_not_a_c3d(tmp_path, shared_data):
    (tmp_path / "text.c3d").write_text("hello, I am not a C3D file\n" * 40)
    return tmp_path / "text.c3d", "not a c3d"


def case_csv_missing_column(tmp_path, shared_data):
    header, rows = _good_plain_rows()
    cols = header.split(",")
    drop = cols.index("RELB_z")
    header = ",".join(c for j, c in enumerate(cols) if j != drop)
    rows = [",".join(c for j, c in enumerate(r.split(",")) if j != drop) for r in rows]
    return _plain_csv(tmp_path, "missing.csv", header, rows), "RELB_z"


def case_csv_duplicated_column(tmp_path, shared_data):
    header, rows = _good_plain_rows()
    return (
        _plain_csv(tmp_path, "dup.csv", header + ",RFTP_x", [r + ",1.0" for r in rows]),
        "duplicated",
    )


def case_vicon_duplicated_marker(tmp_path, shared_data):
    lines = _vicon_lines(shared_data)
    lines[2] = lines[2].replace("ADL001:RUAR2", "ADL001:RUAR1")
    (tmp_path / "dupmarker.csv").write_text("\n".join(lines))
    return tmp_path / "dupmarker.csv", "duplicated"


def case_vicon_non_numeric(tmp_path, shared_data):
    lines = _vicon_lines(shared_data)
    cells = lines[20].split(",")
    cells[7] = "12.5mm"
    lines[20] = ",".join(cells)
    (tmp_path / "text_cell.csv").write_text("\n".join(lines))
    return tmp_path / "text_cell.csv", "line 21"


def case_plain_non_numeric(tmp_path, shared_data):
    header, rows = _good_plain_rows()
    rows[5] = rows[5].replace(",", ",abc,", 1).rsplit(",", 1)[0]
    return _plain_csv(tmp_path, "abc.csv", header, rows), "non-numeric"


def case_extra_cells(tmp_path, shared_data):
    header, rows = _good_plain_rows()
    rows[3] += ",1,2,3"
    return _plain_csv(tmp_path, "wide.csv", header, rows), "cells"


def case_all_nan(tmp_path, shared_data):
    labels, pos = reach_markers(synthetic_reach())
    path = write_trc(tmp_path / "nan.trc", labels, np.full_like(pos, np.nan), 100.0)
    return path, "no marker"


def case_wrong_units(tmp_path, shared_data):
    lines = _vicon_lines(shared_data)
    lines[4] = lines[4].replace("mm", "furlong")
    (tmp_path / "furlong.csv").write_text("\n".join(lines))
    return tmp_path / "furlong.csv", "units"


def case_mixed_units(tmp_path, shared_data):
    lines = _vicon_lines(shared_data)
    lines[4] = lines[4].replace("mm", "m", 3)
    (tmp_path / "mixed.csv").write_text("\n".join(lines))
    return tmp_path / "mixed.csv", "mixed units"


def case_missing_units_vicon(tmp_path, shared_data):
    lines = _vicon_lines(shared_data)
    del lines[4]
    (tmp_path / "nounits.csv").write_text("\n".join(lines))
    return tmp_path / "nounits.csv", "units row is missing"


def case_missing_units_trc(tmp_path, shared_data):
    labels, pos = reach_markers(synthetic_reach())
    path = write_trc(tmp_path / "nounits.trc", labels, pos, 100.0)
    lines = path.read_text().splitlines()
    lines[1] = lines[1].replace("Units", "Whatever")
    path.write_text("\n".join(lines))
    return path, "units"


def case_undecidable_csv_units(tmp_path, shared_data):
    header, rows = _good_plain_rows()
    rows = [",".join([r.split(",")[0]] + ["0.01"] * (len(r.split(",")) - 1)) for r in rows]
    return _plain_csv(tmp_path, "tiny.csv", header, rows), "infer the units"


def case_rate_zero(tmp_path, shared_data):
    lines = _vicon_lines(shared_data)
    lines[1] = "0"
    (tmp_path / "rate0.csv").write_text("\n".join(lines))
    return tmp_path / "rate0.csv", "rate"


def case_trc_rate_zero(tmp_path, shared_data):
    labels, pos = reach_markers(synthetic_reach())
    path = write_trc(tmp_path / "rate0.trc", labels, pos, 100.0)
    lines = path.read_text().splitlines()
    lines[2] = "0" + lines[2][3:]
    path.write_text("\n".join(lines))
    return path, "rate"


def case_non_uniform_time(tmp_path, shared_data):
    header, rows = _good_plain_rows()
    rows[10] = "0.1050" + rows[10][4:]
    return _plain_csv(tmp_path, "jitter.csv", header, rows), "uniform"


def case_unknown_format(tmp_path, shared_data):
    (tmp_path / "data.xyz").write_text("some; other; format\n1; 2; 3\n")
    return tmp_path / "data.xyz", "unknown file format"


def case_empty_file(tmp_path, shared_data):
    (tmp_path / "empty.csv").write_bytes(b"")
    return tmp_path / "empty.csv", "empty"


def case_blank_file(tmp_path, shared_data):
    (tmp_path / "blank.trc").write_text("\n\n   \n")
    return tmp_path / "blank.trc", "empty"


def case_huge_file(tmp_path, shared_data):
    path = tmp_path / "huge.c3d"
    with path.open("wb") as fh:  # sparse: 200 MB on paper, nothing allocated
        fh.truncate(200 * 1024 * 1024)
    return path, "exceeds the limit"


def case_missing_file(tmp_path, shared_data):
    return tmp_path / "nowhere.c3d", "no such file"


def case_header_only_vicon(tmp_path, shared_data):
    (tmp_path / "header.csv").write_text("\n".join(_vicon_lines(shared_data)[:5]))
    return tmp_path / "header.csv", "no data rows"


def case_trc_marker_count(tmp_path, shared_data):
    labels, pos = reach_markers(synthetic_reach())
    path = write_trc(tmp_path / "count.trc", labels, pos, 100.0)
    lines = path.read_text().splitlines()
    values = lines[2].split("\t")
    values[3] = "7"
    lines[2] = "\t".join(values)
    path.write_text("\n".join(lines))
    return path, "NumMarkers"


def case_csv_header_of_millions_of_columns(tmp_path, shared_data):
    (tmp_path / "wide.csv").write_text("time," + "m_x," * 2_000_000 + "\n0,1\n")
    return tmp_path / "wide.csv", "columns"


def case_vicon_names_line_of_millions_of_columns(tmp_path, shared_data):
    lines = _vicon_lines(shared_data)[:8]
    lines[2] = ",," + "RSHO,,," * 700_000
    (tmp_path / "wide_vicon.csv").write_text("\n".join(lines))
    return tmp_path / "wide_vicon.csv", "columns"


def _synthetic_trc(tmp_path: Path, name: str) -> tuple[Path, list[str]]:
    labels, pos = reach_markers(synthetic_reach())
    path = write_trc(tmp_path / name, labels, pos, 100.0)
    return path, path.read_text().splitlines()


def case_trc_cut_mid_row(tmp_path, shared_data):
    path, lines = _synthetic_trc(tmp_path, "cut.trc")
    cells = lines[-1].split("\t")
    # the file ends inside its last row: NumFrames still matches the count of (partial) rows
    path.write_text("\n".join([*lines[:-1], "\t".join(cells[: len(cells) // 2])]))
    return path, f"line {len(lines)}: the file ends mid-row"


def case_trc_cut_mid_file(tmp_path, shared_data):
    path, lines = _synthetic_trc(tmp_path, "half.trc")
    path.write_text("\n".join(lines[: len(lines) // 2]) + "\n")  # at a row boundary
    return path, "line 3: the header's NumFrames says"


def case_trc_numframes_disagrees(tmp_path, shared_data):
    path, lines = _synthetic_trc(tmp_path, "frames.trc")
    values = lines[2].split("\t")
    values[2] = str(int(values[2]) + 40)  # NumFrames
    lines[2] = "\t".join(values)
    path.write_text("\n".join(lines) + "\n")
    return path, "NumFrames says"


def _trc_numframes(tmp_path: Path, value: str, name: str) -> tuple[Path, str]:
    path, lines = _synthetic_trc(tmp_path, name)
    values = lines[2].split("\t")
    values[2] = value
    lines[2] = "\t".join(values)
    path.write_text("\n".join(lines) + "\n")
    return path, f"line 3: the header's NumFrames is '{value}', not a count"


def case_trc_numframes_negative(tmp_path, shared_data):
    return _trc_numframes(tmp_path, "-5", "minus.trc")


def case_trc_numframes_exponent(tmp_path, shared_data):
    return _trc_numframes(tmp_path, "1e9", "exp.trc")


def case_trc_numframes_text(tmp_path, shared_data):
    return _trc_numframes(tmp_path, "abc", "text.trc")


def case_trc_time_runs_backwards(tmp_path, shared_data):
    path, lines = _synthetic_trc(tmp_path, "back.trc")
    k = 7 + 30  # line 37 (the frames start on line 7): its Time set before the line above's
    cells = lines[k - 1].split("\t")
    cells[1] = "0.100000"
    lines[k - 1] = "\t".join(cells)
    path.write_text("\n".join(lines) + "\n")
    return path, f"line {k}: the Time column runs backwards: 0.1 s after 0.29 s"


def case_trc_frames_swapped(tmp_path, shared_data):
    path, lines = _synthetic_trc(tmp_path, "swap.trc")
    lines[20], lines[21] = lines[21], lines[20]  # lines 21 and 22: two frames out of order
    path.write_text("\n".join(lines) + "\n")
    return path, "line 22: the Time column runs backwards"


def case_png_with_unknown_extension(tmp_path, shared_data):
    # 0x89 0x50: a PNG's first two bytes are a C3D's key; it is not a "corrupt C3D"
    png = b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR" + bytes(3000)
    (tmp_path / "photo.png").write_bytes(png)
    return tmp_path / "photo.png", "unknown file format"


def case_binary_with_a_c3d_key_and_unknown_extension(tmp_path, shared_data):
    # the key, NUL bytes, and at the parameter section's start no processor type (byte 516)
    data = b"\x02\x50" + bytes(510) + b"\x01\x50\x07\x99" + bytes(4000)
    (tmp_path / "capture.bin").write_bytes(data)
    return tmp_path / "capture.bin", "unknown file format"


CASES = [v for k, v in sorted(globals().items()) if k.startswith("case_")]


@pytest.mark.parametrize("case", CASES, ids=[c.__name__[5:] for c in CASES])
def test_bad_file_is_an_input_error_naming_file_and_problem(case, tmp_path, shared_data):
    path, problem = case(tmp_path, shared_data)
    with pytest.raises(InputError) as info:
        read_markers(path)
    message = str(info.value)
    assert path.name in message
    assert problem.lower() in message.lower()
    assert "corrupt c3d" not in message.lower() or path.suffix == ".c3d", message
    # the same through the one-call analysis the API uses, and from bytes (an upload)
    with pytest.raises(InputError):
        load_trial(path)
    if path.exists() and path.stat().st_size < 10_000_000:
        with pytest.raises(InputError) as info:
            read_markers(path.read_bytes(), filename=path.name)
        assert path.name in str(info.value)


def test_at_least_fifteen_cases():
    assert len(CASES) >= 15


def _write_reach(tmp_path: Path, name: str, pos: np.ndarray, rate: float = 100.0) -> Path:
    return write_c3d(tmp_path / name, ["RSHO", "RELB", "RFTP"], pos, rate)


def test_single_frame_recording(tmp_path):
    _, pos = reach_markers(synthetic_reach())
    path = _write_reach(tmp_path, "one.c3d", pos[:1])
    assert read_markers(path).n_frames == 1  # a valid file (could be a static pose) ...
    with pytest.raises(InputError, match=r"one\.c3d.*frame"):
        load_trial(path)  # ... but no movement to analyse


def test_long_gap_in_a_needed_marker_names_it(tmp_path):
    _, pos = reach_markers(synthetic_reach())
    pos[50:80, 2] = np.nan
    with pytest.raises(InputError) as info:
        load_trial(_write_reach(tmp_path, "gap.c3d", pos))
    assert info.value.marker == "RFTP" and "RFTP" in str(info.value)
    # a short gap is filled and the trial analysed
    _, pos = reach_markers(synthetic_reach())
    pos[50:56, 2] = np.nan
    result = load_trial(_write_reach(tmp_path, "short.c3d", pos))
    assert result.gaps["RFTP"]["filled_frames"] == 6


def test_needed_marker_without_data_lists_the_labels(tmp_path):
    _, pos = reach_markers(synthetic_reach())
    pos[:, 1] = np.nan
    with pytest.raises(MarkerMapError) as info:
        load_trial(_write_reach(tmp_path, "noelbow.c3d", pos))
    assert "elbow" in str(info.value) and "RSHO" in str(info.value) and "RFTP" in str(info.value)
    with pytest.raises(MarkerMapError, match="EPIC"):
        load_trial(
            _write_reach(tmp_path, "map.c3d", reach_markers(synthetic_reach())[1]),
            marker_map="shoulder=RSHO,elbow=EPICl+EPICm,finger=RFTP",
        )


def test_degenerate_recordings(tmp_path):
    _, pos = reach_markers(synthetic_reach())
    still = np.repeat(pos[:1], len(pos), axis=0)
    with pytest.raises(InputError, match=r"still\.c3d.*does not move"):
        load_trial(_write_reach(tmp_path, "still.c3d", still))
    same = pos.copy()
    same[:, 1] = same[:, 0]  # the elbow marker on the shoulder
    with pytest.raises(InputError, match=r"same\.c3d.*zero length"):
        load_trial(_write_reach(tmp_path, "same.c3d", same))
    with pytest.raises(MarkerMapError, match=r"map\.c3d.*unknown role"):
        load_trial(_write_reach(tmp_path, "map.c3d", pos), marker_map='{"knee": "RKNE"}')


def test_rate_too_low_for_the_filter(tmp_path):
    _, pos = reach_markers(synthetic_reach())
    with pytest.raises(InputError, match=r"slow\.c3d.*rate"):
        load_trial(_write_reach(tmp_path, "slow.c3d", pos, rate=15.0))


def test_upload_over_the_limit_and_unknown_fmt():
    with pytest.raises(InputError, match=r"big\.c3d.*limit"):
        read_markers(b"\x02\x50" + b"\x00" * 5000, filename="big.c3d", max_bytes=1000)
    with pytest.raises(InputError, match="unknown format"):
        read_markers(b"a,b\n1,2\n", filename="x.csv", fmt="xls")


@pytest.mark.parametrize("seed", range(12))
def test_random_damage_never_escapes_as_another_exception(tmp_path, shared_data, seed):
    """Flip, cut or splice bytes of real files: success or InputError, nothing else."""
    rng = random.Random(seed)
    name = C3D if seed % 2 else VICON
    data = bytearray((shared_data / name).read_bytes())
    kind = seed % 3
    if kind == 0:
        data = data[: rng.randrange(1, len(data))]
    elif kind == 1:
        for _ in range(50):
            data[rng.randrange(len(data))] = rng.randrange(256)
    else:
        a = rng.randrange(len(data))
        data[a : a + 2000] = bytes(rng.randrange(256) for _ in range(2000))
    path = tmp_path / Path(name).name
    path.write_bytes(bytes(data))
    static = shared_data / "ue_adl/ADL001/ADL001_static.csv"
    try:
        result = load_trial(path, static=None if name == C3D else static)
    except InputError as exc:
        assert path.name in str(exc)
    else:
        assert np.isfinite(result.hand).all()
        os.environ.get("PYTEST_CURRENT_TEST")


_HEADER_12 = "time," + ",".join(f"{m}_{a}" for m in ("sho", "elb", "wri", "fin") for a in "xyz")


@pytest.mark.parametrize(
    ("text", "problem"),
    [
        ("time," + "m_x," * 2_500_000 + "\n0,1\n", "columns"),  # a header line
        (_HEADER_12 + "\n0," + "1," * 2_500_000 + "\n", "cells where the header declares 13"),
    ],
    ids=["header", "data-row"],
)
def test_a_line_of_millions_of_cells_is_refused_without_splitting_it(text, problem):
    """A 10 MB line of commas: split, it would be 5 million strings (> 250 MB)."""
    import tracemalloc

    data = text.encode()
    tracemalloc.start()
    try:
        with pytest.raises(InputError, match=problem):
            read_markers(data, filename="wide.csv")
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 5 * len(data), f"peak {peak / 1e6:.0f} MB for a {len(data) / 1e6:.0f} MB file"


def test_unknown_extension_is_identified_by_content(tmp_path, shared_data):
    """A C3D, a TRC and a Vicon CSV under names that say nothing are read as what they are."""
    c3d = tmp_path / "session.bin"
    c3d.write_bytes((shared_data / C3D).read_bytes())
    trc_path, _ = _synthetic_trc(tmp_path, "reach.trc")
    renamed_trc = trc_path.rename(tmp_path / "reach.dat")
    vicon = tmp_path / "reach.export"
    vicon.write_bytes((shared_data / VICON).read_bytes())
    assert [read_markers(p).fmt for p in (c3d, renamed_trc, vicon)] == ["c3d", "trc", "vicon_csv"]
    # and a file whose bytes are none of these is refused as such, whatever its name says
    for name in ("photo.png", "photo.c3d"):
        png = b"\x89PNG\r\n\x1a\n" + bytes(4000)
        with pytest.raises(InputError) as info:
            read_markers(png, filename=name)
        assert name in str(info.value) and "corrupt" not in str(info.value).lower()
