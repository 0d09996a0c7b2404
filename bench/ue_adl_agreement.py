"""Agreement of reachlab's motion analysis with the UE-ADL database's own processed files.

For every forward reach ADLxxxF{R,L}n.csv (with its static trial) the database ships
ADLxxxF{R,L}nangles.csv: a Finger Velocity column and ISB joint angles, one row per frame from
*their* onset to *their* offset.  Their README documents "onsets and offsets determined using 3 %
finger velocity" and "a fourth-order, low-pass Butterworth filter with a cut-off frequency of
10 Hz".  What the files contain is measured here, independently of reachlab's bounds:

- ``database_cutoff_hz``: the cut-off of a 4th-order zero-phase Butterworth that, applied to the
  raw fingertip marker over the whole recording, turns its lab-frame 3-D speed into their column
  (least squares over the cut-off and the column's position in the recording);
- ``database_edge_level``: their first and last rows' speed as a fraction of the column's peak
  (and the frames just outside): where their rows start and stop.

Both are the same on every participant (2.2 Hz, 5 %), not 10 Hz / 3 %.  reachlab's
``onset_rule="ue-adl"`` reproduces that processing (reachlab/analysis.py, ONSET_RULES); the
figures below compare it with their rows:

- ``md_rel_diff``: |our MD − theirs| / theirs, theirs = (rows − 1) / rate;
- ``speed_r``: correlation of the time-normalised speed profiles, like with like: their column
  against our fingertip speed at their smoothing (``bounds_speed``), each over its own bounds;
- ``speed_r_analysis``: their column against the analysis' own fingertip speed (the paper's
  10 Hz, 5th-order filter) over our bounds, i.e. what the smoothing difference costs;
- ``documented``: the same figures with the documented rule (our filter, 3 % of the peak), the
  comparison this project made before;
- per trial the analysis' notes; an *outlier* (MD off by more than 5 % or r below 0.98) must carry
  a note on its bounds (a sub-movement before/after them, several speed peaks, a recording that
  starts or ends in motion): ``outliers`` lists them with those notes, ``unexplained`` those
  without.

Usage: python bench/ue_adl_agreement.py [RIGHT_DIR [LEFT_DIR]] [--all] [--no-documented]
(defaults: ../shared/data/ue_adl and ue_adl_left).  Prints JSON.
"""

from __future__ import annotations

import csv
import json
import sys
import time
from pathlib import Path

import numpy as np
from scipy.optimize import minimize_scalar

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from reachlab.analysis import TrialAnalysis, load_trial  # noqa: E402
from reachlab.io import read_markers  # noqa: E402
from reachlab.io.markers import resolve_landmarks  # noqa: E402
from reachlab.onset import UE_ADL_ORDER, lowpass  # noqa: E402

DATA = ROOT.parent / "shared" / "data"
RIGHT_DIR = DATA / "ue_adl"
LEFT_DIR = DATA / "ue_adl_left"
# Until the analysis picks the arm that moved by itself, a left reach is read with the left
# twins of the right-arm label set (the fingertip speed and the duration need nothing more).
LEFT_MAP = "shoulder=LGTH@LSHO,elbow=LLEP+LMEP@LUAR|LLAR,wrist=LSPR+LSPU@LLAR|LHAN,finger=LFTP"
MD_OUTLIER = 0.05
R_OUTLIER = 0.98
BOUNDS_NOTES = ("ambiguous onset", "ambiguous offset", "sub-movement", "speed peaks within",
                "recording starts in motion", "recording ends in motion")  # fmt: skip


def trials(data_dir: Path, side: str = "R") -> list[tuple[Path, Path, Path]]:
    """(reach, static, angles) for every ADLxxxF{side}n.csv with its processed file."""
    out = []
    for reach in sorted(data_dir.glob(f"ADL*/ADL*F{side}[0-9].csv")):
        angles = reach.with_name(reach.stem + "angles.csv")
        if angles.is_file():
            out.append((reach, reach.with_name(f"{reach.parent.name}_static.csv"), angles))
    return out


def _profile(v: np.ndarray, n: int = 200) -> np.ndarray:
    return np.interp(np.linspace(0.0, 1.0, n), np.linspace(0.0, 1.0, len(v)), v)


def _corr(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.corrcoef(_profile(a), _profile(b))[0, 1])


def database_fit(finger: np.ndarray, v_ref: np.ndarray, rate: float) -> dict:
    """Which smoothing and which rows make their Finger Velocity column, from the raw marker.

    For a cut-off fc the column is compared with the speed of the marker low-passed at fc
    (4th order, zero phase, whole recording), scaled by least squares, at every position in
    the recording; fc minimises the best residual.
    """
    n_ref = len(v_ref)

    def best(fc: float) -> tuple[float, int, np.ndarray]:
        """Residual, position of the column, our speed in its units."""
        s = np.linalg.norm(np.gradient(lowpass(finger, rate, fc, UE_ADL_ORDER), axis=0), axis=1)
        windows = np.lib.stride_tricks.sliding_window_view(s, n_ref)
        scale = windows @ v_ref / np.einsum("ij,ij->i", windows, windows)
        err = np.sqrt(np.mean((scale[:, None] * windows - v_ref) ** 2, axis=1))
        k = int(np.argmin(err))
        return float(err[k]), k, scale[k] * s

    # the residual has local minima in fc: a grid, then a bounded search around its best point
    grid = np.arange(1.0, min(12.0, 0.4 * rate), 0.5)  # documented: 10 Hz
    fc0 = float(grid[int(np.argmin([best(fc)[0] for fc in grid]))])
    fit = minimize_scalar(
        lambda fc: best(fc)[0], bounds=(fc0 - 0.5, fc0 + 0.5), method="bounded",
        options={"xatol": 0.01},
    )  # fmt: skip
    err, k, s = best(float(fit.x))
    peak = float(v_ref.max())
    return {
        "cutoff_hz": float(fit.x),
        "residual": err / peak,  # rms, fraction of their peak
        "first_row": k,  # their onset frame in the recording
        "last_row": k + n_ref - 1,
        "edge_level": [float(v_ref[0] / peak), float(v_ref[-1] / peak)],
        "outside_level": [  # the frames just before their first and after their last row
            float(s[k - 1] / peak) if k > 0 else None,
            float(s[k + n_ref] / peak) if k + n_ref < len(s) else None,
        ],
    }


def compare_one(
    reach: Path,
    static: Path,
    angles: Path,
    marker_map: str | None = None,
    documented: bool = True,
) -> dict:
    t0 = time.perf_counter()
    ours: TrialAnalysis = load_trial(
        reach, static=static, marker_map=marker_map, onset_rule="ue-adl"
    )
    ref = np.genfromtxt(angles, delimiter=",", names=True)
    v_ref = np.asarray(ref["Finger_Velocity"], dtype=float)
    elbow_ref = np.asarray(ref["elbow_flexionextension"], dtype=float)
    md_ref = (len(v_ref) - 1) / ours.rate
    finger = resolve_landmarks(read_markers(reach), read_markers(static), marker_map)["finger"]
    fit = database_fit(finger.positions, v_ref, ours.rate)
    row = {
        "trial": reach.stem,
        "md": ours.features.md,
        "md_ref": md_ref,
        "md_rel_diff": abs(ours.features.md - md_ref) / md_ref,
        "speed_r": _corr(ours.bounds_speed, v_ref),
        "speed_r_analysis": _corr(ours.finger_speed_lab, v_ref),
        "onset_frames_vs_ref": round(ours.onset_s * ours.rate) - fit["first_row"],
        "offset_frames_vs_ref": round(ours.offset_s * ours.rate) - fit["last_row"],
        "database_cutoff_hz": fit["cutoff_hz"],
        "database_fit_residual": fit["residual"],
        "database_edge_level": fit["edge_level"],
        "database_outside_level": fit["outside_level"],
        "elbow_range_deg": ours.features.elbow_amplitude_deg,
        "elbow_range_ref_deg": float(np.ptp(elbow_ref)),
        "plane_variance": ours.plane["variance_explained"],
        "plane_tilt_deg": ours.plane["tilt_deg"],
        "notes": ours.notes,
    }
    if documented:
        old = load_trial(reach, static=static, marker_map=marker_map, threshold=0.03)
        row["documented"] = {
            "md_rel_diff": abs(old.features.md - md_ref) / md_ref,
            "speed_r": _corr(old.finger_speed_lab, v_ref),
        }
    row["outlier"] = row["md_rel_diff"] > MD_OUTLIER or row["speed_r"] < R_OUTLIER
    row["seconds"] = time.perf_counter() - t0
    return row


def _summary(rows: list[dict]) -> dict:
    md = np.array([r["md_rel_diff"] for r in rows])
    rr = np.array([r["speed_r"] for r in rows])
    worst_md = max(rows, key=lambda r: r["md_rel_diff"])
    worst_r = min(rows, key=lambda r: r["speed_r"])
    return {
        "n_trials": len(rows),
        "median_md_rel_diff": float(np.median(md)),
        "max_md_rel_diff": float(md.max()),
        "worst_md_trial": worst_md["trial"],
        "median_speed_r": float(np.median(rr)),
        "min_speed_r": float(rr.min()),
        "worst_r_trial": worst_r["trial"],
        "median_speed_r_analysis": float(np.median([r["speed_r_analysis"] for r in rows])),
        "min_speed_r_analysis": float(np.min([r["speed_r_analysis"] for r in rows])),
    }


def measure(
    data_dir: Path = RIGHT_DIR,
    side: str = "R",
    marker_map: str | None = None,
    documented: bool = True,
) -> dict:
    rows = [compare_one(*paths, marker_map=marker_map, documented=documented)
            for paths in trials(data_dir, side)]  # fmt: skip
    if not rows:
        return {"n_trials": 0, "trials": []}
    out = _summary(rows)
    subjects = sorted({r["trial"][:6] for r in rows})
    out["per_participant"] = {
        s: _summary([r for r in rows if r["trial"].startswith(s)]) for s in subjects
    }
    for r in out["per_participant"].values():
        for key in ("n_trials", "max_md_rel_diff", "median_speed_r_analysis"):
            r.pop(key)
        r.pop("min_speed_r_analysis")
    cut = np.array([r["database_cutoff_hz"] for r in rows])
    edges = np.array([r["database_edge_level"] for r in rows])
    outside = np.array([[np.nan if x is None else x for x in r["database_outside_level"]]
                        for r in rows])  # fmt: skip
    out["database"] = {
        "cutoff_hz_median": float(np.median(cut)),
        "cutoff_hz_range": [float(cut.min()), float(cut.max())],
        "fit_residual_max": float(max(r["database_fit_residual"] for r in rows)),
        "first_last_row_level_median": np.median(edges, axis=0).tolist(),
        "outside_row_level_median": np.nanmedian(outside, axis=0).tolist(),
    }
    if documented:
        out["documented"] = {
            "median_md_rel_diff": float(np.median([r["documented"]["md_rel_diff"] for r in rows])),
            "median_speed_r": float(np.median([r["documented"]["speed_r"] for r in rows])),
            "min_speed_r": float(np.min([r["documented"]["speed_r"] for r in rows])),
        }
    el = np.array([r["elbow_range_deg"] for r in rows])
    el_ref = np.array([r["elbow_range_ref_deg"] for r in rows])
    out.update(
        {
            "median_elbow_range_deg": float(np.median(el)),
            "median_elbow_range_ref_deg": float(np.median(el_ref)),
            "median_elbow_range_abs_diff_deg": float(np.median(np.abs(el - el_ref))),
            "elbow_range_r": float(np.corrcoef(el, el_ref)[0, 1]) if len(rows) > 2 else None,
            "median_elbow_range_ratio": float(np.median(el / el_ref)),
            "median_plane_variance": float(np.median([r["plane_variance"] for r in rows])),
            "median_plane_tilt_deg": float(np.median([r["plane_tilt_deg"] for r in rows])),
        }
    )
    outliers = [r for r in rows if r["outlier"]]
    out["outliers"] = [
        {
            "trial": r["trial"],
            "md_rel_diff": r["md_rel_diff"],
            "speed_r": r["speed_r"],
            "onset_frames_vs_ref": r["onset_frames_vs_ref"],
            "offset_frames_vs_ref": r["offset_frames_vs_ref"],
            "notes": [n for n in r["notes"] if any(k in n for k in BOUNDS_NOTES)],
        }
        for r in outliers
    ]
    out["unexplained"] = [o["trial"] for o in out["outliers"] if not o["notes"]]
    out["seconds_per_trial"] = float(np.mean([r["seconds"] for r in rows]))
    out["trials"] = rows
    return out


def segment_agreement(data_dir: Path = RIGHT_DIR) -> dict:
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


def main(argv: list[str]) -> dict:
    args = [a for a in argv if not a.startswith("--")]
    right_dir = Path(args[0]) if args else RIGHT_DIR
    left_dir = Path(args[1]) if len(args) > 1 else LEFT_DIR
    documented = "--no-documented" not in argv
    figures = {
        "rule": "onset_rule='ue-adl' (2.24 Hz 4th-order lab-frame fingertip speed, 5 % frames)",
        "right": measure(right_dir, "R", documented=documented),
        "left": measure(left_dir, "L", marker_map=LEFT_MAP, documented=documented),
    }
    if (right_dir / "subjects.csv").is_file():
        figures["segment_lengths_vs_tape"] = segment_agreement(right_dir)
    if "--all" not in argv:
        for arm in ("right", "left"):
            figures[arm].pop("trials")
        figures.get("segment_lengths_vs_tape", {}).pop("subjects", None)
    return figures


if __name__ == "__main__":
    print(json.dumps(main(sys.argv[1:]), indent=1))
