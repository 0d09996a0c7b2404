"""Ingest benchmark: median time to read + reconstruct + analyse one trial (prints JSON).

UE-ADL Vicon CSV reaches (with their static trial: clusters carry the epicondyles) and the
pyomeca C3D fixture, each run ``--repeat`` times in this one process (one core).
Usage: python bench/ingest.py [--repeat 15] [--data ../shared/data]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

from reachlab.analysis import load_trial
from reachlab.io import read_markers, write_c3d

ROOT = Path(__file__).resolve().parents[1]


CPU: list[float] = []  # process CPU time of every timed call, by run order


def timed(fn, repeat: int) -> list[float]:
    """Wall times of ``repeat`` calls; their CPU times go to CPU (on a shared machine the
    wall time includes waiting for a core, the CPU time does not)."""
    fn()  # warm-up: imports, caches
    out = []
    for _ in range(repeat):
        c0, t0 = time.process_time(), time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
        CPU.append(time.process_time() - c0)
    return out


def cpu_median(start: int) -> float:
    return 1e3 * statistics.median(CPU[start:])


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeat", type=int, default=15)
    parser.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data")
    args = parser.parse_args()
    ue = args.data / "ue_adl"
    reaches = sorted(ue.glob("ADL*/ADL*FR[0-9].csv"))[::5]  # one reach per subject
    c3d = args.data / "formats" / "pyomeca_markers_analogs.c3d"

    ue_times: list[float] = []
    read_times: list[float] = []
    ue_cpu: list[float] = []
    for reach in reaches:
        static = reach.with_name(f"{reach.parent.name}_static.csv")
        mark = len(CPU)
        ue_times += timed(lambda r=reach, s=static: load_trial(r, static=s), args.repeat)
        ue_cpu += CPU[mark:]
        read_times += timed(lambda r=reach: read_markers(r), args.repeat)
    mark = len(CPU)
    c3d_times = timed(lambda: load_trial(c3d), args.repeat)
    c3d_cpu = cpu_median(mark)
    c3d_read = timed(lambda: read_markers(c3d), args.repeat)
    # the same 580 frames x 51 markers without the fixture's 38 analog channels at 2 kHz
    # (440 000 samples that ezc3d parses even when only the markers are wanted)
    fixture = read_markers(c3d)
    with tempfile.TemporaryDirectory() as tmp:
        lean = write_c3d(Path(tmp) / "markers_only.c3d", fixture.labels, fixture.positions, 100.0)
        mark = len(CPU)
        lean_times = timed(lambda: load_trial(lean), args.repeat)
        lean_cpu = cpu_median(mark)
    result = {
        "benchmark": "ingest",
        "unit": "ms",
        "target_ms": 50.0,
        "ue_adl_trial_median_ms": 1e3 * statistics.median(ue_times),
        "ue_adl_trial_median_cpu_ms": 1e3 * statistics.median(ue_cpu),
        "ue_adl_read_only_median_ms": 1e3 * statistics.median(read_times),
        "ue_adl_trials": len(reaches),
        "c3d_trial_median_ms": 1e3 * statistics.median(c3d_times),
        "c3d_trial_median_cpu_ms": c3d_cpu,
        "c3d_read_only_median_ms": 1e3 * statistics.median(c3d_read),
        "c3d_markers_only_trial_median_ms": 1e3 * statistics.median(lean_times),
        "c3d_markers_only_trial_median_cpu_ms": lean_cpu,
        "repeat": args.repeat,
        "note": "UE-ADL time includes reading the static trial and the Kabsch landmark fits",
        "python": platform.python_version(),
        "cpu_count": os.cpu_count(),
        "load_average_1min": os.getloadavg()[0],
    }
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
