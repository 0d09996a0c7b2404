"""A planned movement as a lab would record it: rest padding, markers in a lab frame,
soft-tissue drift, white noise, occasional gaps; written as TRC, plain CSV or Vicon Nexus CSV.

The files follow each format's documented vertical (reachlab README, "Which lab axis is up"):
TRC Y up (OpenSim: X forward, Y up, Z right), Vicon Nexus CSV Z up, plain CSV Z up declared by
``# up: z``.  Gaps are empty cells, as the exporters write them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .model import Arm
from .ocp import Plan, sample, symbols_for

FORMATS = {"trc": ".trc", "csv": ".csv", "vicon": ".csv"}
UP = {"trc": "y", "csv": "z", "vicon": "z"}
# labels reachlab's default marker map recognises (shoulder, elbow, wrist, fingertip)
LABELS = {
    "trc": ("RSHO", "RELB", "RWRI", "RFIN"),
    "csv": ("ACRO", "ELBOW", "WRIST", "INDEX"),
    "vicon": ("RACR", "RLEP", "RWRA", "RFTP"),
}
VICON_SUBJECT = "OG01"


@dataclass
class Placement:
    """Where the movement plane sits in a Z-up lab: shoulder position and forward heading."""

    shoulder: np.ndarray
    heading: float  # rad, forward direction's angle from the lab's +X about +Z

    @classmethod
    def random(cls, rng: np.random.Generator) -> Placement:
        shoulder = np.array(
            [rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(1.25, 1.45)]
        )
        return cls(shoulder, float(rng.uniform(-np.pi, np.pi)))

    def to_lab(self, planar: np.ndarray) -> np.ndarray:
        """Model-plane points (n, 2), x forward and y up, to Z-up lab coordinates (n, 3)."""
        fwd = np.array([np.cos(self.heading), np.sin(self.heading), 0.0])
        up = np.array([0.0, 0.0, 1.0])
        return self.shoulder + planar[:, :1] * fwd + planar[:, 1:2] * up


@dataclass
class Recording:
    rate: float
    labels: tuple[str, ...]
    positions: np.ndarray  # (n, 4, 3) m, in the format's lab convention; NaN in gaps
    onset: float  # s, start of the planned movement in the file
    offset: float
    gaps: list[dict] = field(default_factory=list)


def record(
    plan: Plan,
    fmt: str,
    rng: np.random.Generator,
    placement: Placement,
    *,
    rate: float,
    noise_mm: float,
    gap_probability: float = 0.4,
    drift: bool = True,
) -> Recording:
    """Sample ``plan`` at ``rate`` with 0.2–0.8 s of rest before and after, and mark it up.
    ``drift`` False leaves the soft-tissue drift out (the same random draws otherwise)."""
    arm: Arm = plan.arm
    sym = symbols_for(arm)
    before, after = rng.uniform(0.2, 0.8, size=2)
    n = round((before + plan.duration + after) * rate) + 1
    t = np.arange(n) / rate
    states = sample(plan, t - before)  # clipped: rest at θ0 before, on the bar after
    th = states[:, :2]
    elbow = np.column_stack([arm.l1 * np.cos(th[:, 0]), arm.l1 * np.sin(th[:, 0])])
    finger = np.array([np.asarray(sym.tip(q)).ravel() for q in th])
    wrist = elbow + arm.forearm / arm.l2 * (finger - elbow)
    planar = [np.zeros_like(elbow), elbow, wrist, finger]
    lab = np.stack([placement.to_lab(p) for p in planar], axis=1)  # (n, 4, 3)
    # Soft-tissue drift: slow, a few mm, a fixed random linear function of the joint excursion
    # per marker (skin slides as the joints turn).
    excursion = th - th[0]
    span = np.abs(excursion).max(axis=0) + 1e-9
    for m in range(4):
        b = rng.normal(size=(3, 2)) / span
        slide = excursion @ b.T
        size = rng.uniform(2.0, 5.0) * 1e-3 if drift else 0.0
        lab[:, m] += slide * (size / (np.linalg.norm(slide, axis=1).max() + 1e-12))
    lab += rng.normal(scale=noise_mm * 1e-3, size=lab.shape)
    gaps = []
    if rng.uniform() < gap_probability:
        # 3–8 frames (reachlab's readers fill interior gaps up to 10 frames), either in the
        # rest before the movement or in its middle third, never near onset/offset
        m = int(rng.integers(4))
        length = int(rng.integers(3, 9))
        where = "rest" if rng.uniform() < 0.5 else "movement"
        if where == "rest" and before > 0.3:
            lo, hi = 0.05, before - 0.15
        else:
            where = "movement"
            lo, hi = before + plan.duration / 3, before + 2 * plan.duration / 3
        first = int(rng.uniform(lo, hi - length / rate) * rate)
        lab[first : first + length, m] = np.nan
        gaps.append(
            {"marker": LABELS[fmt][m], "first_frame": first + 1, "frames": length, "where": where}
        )
    if UP[fmt] == "y":
        lab = lab[..., [0, 2, 1]] * np.array([1.0, 1.0, -1.0])  # (X, Z, −Y): a rotation
    return Recording(rate, LABELS[fmt], lab, float(before), float(before + plan.duration), gaps)


def _cell(v: float) -> str:
    return "" if not np.isfinite(v) else f"{v:.3f}"


def write(rec: Recording, path: Path, fmt: str) -> Path:
    """Write in millimetres; the whole text is built before the file is opened."""
    mm = rec.positions * 1000.0
    n, m, _ = mm.shape
    rows = [[_cell(v) for v in mm[i].ravel()] for i in range(n)]
    if fmt == "trc":
        lines = [
            f"PathFileType\t4\t(X/Y/Z)\t{path.name}",
            "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\t"
            "OrigDataStartFrame\tOrigNumFrames",
            f"{rec.rate:g}\t{rec.rate:g}\t{n}\t{m}\tmm\t{rec.rate:g}\t1\t{n}",
            "Frame#\tTime\t" + "\t\t\t".join(rec.labels),
            "\t\t" + "\t".join(f"X{k}\tY{k}\tZ{k}" for k in range(1, m + 1)),
            "",
        ]
        lines += [f"{i + 1}\t{i / rec.rate:.5f}\t" + "\t".join(r) for i, r in enumerate(rows)]
    elif fmt == "csv":
        lines = [
            "# units: mm",
            f"# rate: {rec.rate:g}",
            "# up: z",
            ",".join(["time"] + [f"{lab}_{c}" for lab in rec.labels for c in "xyz"]),
        ]
        lines += [f"{i / rec.rate:.5f}," + ",".join(r) for i, r in enumerate(rows)]
    elif fmt == "vicon":
        lines = [
            "Trajectories",
            f"{rec.rate:g}",
            ",," + ",,,".join(f"{VICON_SUBJECT}:{lab}" for lab in rec.labels) + ",,",
            "Frame,Sub Frame," + ",".join("X,Y,Z" for _ in rec.labels),
            ",," + ",".join("mm" for _ in range(3 * m)),
        ]
        lines += [f"{i + 1},0," + ",".join(r) for i, r in enumerate(rows)]
    else:
        raise ValueError(f"format must be one of {', '.join(FORMATS)}, not {fmt!r}")
    path.write_text("\n".join(lines) + "\n")
    return path
