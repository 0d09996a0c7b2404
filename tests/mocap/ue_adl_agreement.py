"""Agreement of reachlab's analysis with the UE-ADL database's own processed files.

For every forward reach ADLxxxFRn.csv (with its static trial) the database ships
ADLxxxFRnangles.csv: a finger-velocity column and ISB joint angles between *their* onset and
offset (3 % of peak finger velocity, 4th-order 10 Hz Butterworth).  We analyse the raw markers
with threshold 0.03 and compare movement duration, the time-normalised speed profile and the
elbow range; and the marker-based segment lengths against the tape measurements of
subjects.csv.  Run ``python tests/mocap/ue_adl_agreement.py [DATA_DIR] [--all]`` to print
the figures.
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import numpy as np

from reachlab.analysis import load_trial
from reachlab.io import read_markers
from reachlab.io.markers import resolve_landmarks

DEFAULT_DIR = Path(__file__).resolve().parents[3] / "shared" / "data" / "ue_adl"


def trials(data_dir: Path) -> list[tuple[Path, Path, Path]]:
    out = []
    for reach in sorted(data_dir.glob("ADL*/ADL*FR[0-9].csv")):
        subject = reach.parent.name
        out.append(
            (
                reach,
                reach.with_name(f"{subject}_static.csv"),
                reach.with_name(reach.stem + "angles.csv"),
            )
        )
    return out


def compare_one(reach: Path, static: Path, angles: Path, threshold: float = 0.03) -> dict:
    ours = load_trial(reach, static=static, threshold=threshold)
    ref = np.genfromtxt(angles, delimiter=",", names=True)
    v_ref = np.asarray(ref["Finger_Velocity"], dtype=float)
    elbow_ref = np.asarray(ref["elbow_flexionextension"], dtype=float)
    md_ref = (len(v_ref) - 1) / ours.rate  # their rows run from onset to offset, one per frame
    s = np.linspace(0.0, 1.0, len(ours.speed))
    v_ref_200 = np.interp(s, np.linspace(0.0, 1.0, len(v_ref)), v_ref)
    r = float(np.corrcoef(ours.finger_speed_lab, v_ref_200)[0, 1])
    r_plane = float(np.corrcoef(ours.speed, v_ref_200)[0, 1])
    return {
        "trial": reach.stem,
        "md": ours.features.md,
        "md_ref": md_ref,
        "md_rel_diff": abs(ours.features.md - md_ref) / md_ref,
        "speed_r": r,
        "speed_r_plane": r_plane,
        "elbow_range_deg": ours.features.elbow_amplitude_deg,
        "elbow_range_ref_deg": float(np.ptp(elbow_ref)),
        "plane_variance": ours.plane["variance_explained"],
        "plane_tilt_deg": ours.plane["tilt_deg"],
    }


def measure(data_dir: Path = DEFAULT_DIR) -> dict:
    rows = [compare_one(*paths) for paths in trials(data_dir)]
    el = np.array([r["elbow_range_deg"] for r in rows])
    el_ref = np.array([r["elbow_range_ref_deg"] for r in rows])
    return {
        "n_trials": len(rows),
        "median_md_rel_diff": float(np.median([r["md_rel_diff"] for r in rows])),
        "median_speed_r": float(np.median([r["speed_r"] for r in rows])),
        "min_speed_r": float(np.min([r["speed_r"] for r in rows])),
        "median_speed_r_plane": float(np.median([r["speed_r_plane"] for r in rows])),
        "median_elbow_range_deg": float(np.median(el)),
        "median_elbow_range_ref_deg": float(np.median(el_ref)),
        "median_elbow_range_abs_diff_deg": float(np.median(np.abs(el - el_ref))),
        "elbow_range_r": float(np.corrcoef(el, el_ref)[0, 1]),
        "median_elbow_range_ratio": float(np.median(el / el_ref)),
        "median_plane_variance": float(np.median([r["plane_variance"] for r in rows])),
        "median_plane_tilt_deg": float(np.median([r["plane_tilt_deg"] for r in rows])),
        "trials": rows,
    }


def segment_agreement(data_dir: Path = DEFAULT_DIR) -> dict:
    """Marker-based segment lengths (landmarks carried by the clusters) against the tape
    measurements of subjects.csv: upper arm (humeral head RGTH to the epicondyle midpoint) and
    lower arm (epicondyle midpoint to the styloid midpoint), mean over each subject's FR1."""
    with (data_dir / "subjects.csv").open() as fh:
        table = {r["participant"]: r for r in csv.DictReader(fh)}
    rows = []
    for name, info in sorted(table.items()):
        folder = data_dir / name
        found = resolve_landmarks(
            read_markers(folder / f"{name}FR1.csv"), read_markers(folder / f"{name}_static.csv")
        )
        upper = np.linalg.norm(found["elbow"].positions - found["shoulder"].positions, axis=1)
        lower = np.linalg.norm(found["wrist"].positions - found["elbow"].positions, axis=1)
        rows.append(
            {
                "subject": name,
                "upper_arm_ratio": float(upper.mean() * 1e3 / float(info["right_upper_arm_mm"])),
                "lower_arm_ratio": float(lower.mean() * 1e3 / float(info["right_lower_arm_mm"])),
            }
        )
    up = np.array([r["upper_arm_ratio"] for r in rows])
    lo = np.array([r["lower_arm_ratio"] for r in rows])
    return {
        "n_subjects": len(rows),
        "median_upper_arm_ratio": float(np.median(up)),
        "median_lower_arm_ratio": float(np.median(lo)),
        "worst_upper_arm_ratio": float(up[np.argmax(np.abs(up - 1))]),
        "worst_lower_arm_ratio": float(lo[np.argmax(np.abs(lo - 1))]),
        "subjects": rows,
    }


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    figures = measure(Path(args[0]) if args else DEFAULT_DIR)
    lengths = segment_agreement(Path(args[0]) if args else DEFAULT_DIR)
    brief = "--all" not in sys.argv
    if brief:
        figures.pop("trials")
        lengths.pop("subjects")
    figures["segment_lengths_vs_tape"] = lengths
    print(json.dumps(figures, indent=2))
