"""Motion analysis of a recorded reach, as in the paper's Materials and Methods (science.md §7).

read -> landmarks (marker map, static-trial clusters) -> zero-phase low-pass -> movement plane
-> onset/offset at a fraction of the peak fingertip speed -> 200-point spline resampling ->
features (reachlab.features, shared with the OCP results).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.interpolate import CubicSpline

from reachlab.arm import BOUNDS, Subject
from reachlab.errors import InputError, ParameterError, ReachlabError
from reachlab.features import PathFeatures, path_features
from reachlab.io import MarkerData, read_markers
from reachlab.io._common import DEFAULT_MAX_GAP, source_name
from reachlab.io.markers import Landmark
from reachlab.io.vertical import CALLER_WHY, DEFAULT_UP, normalise_axis
from reachlab.jsonsafe import json_safe
from reachlab.onset import (
    ONSET_RULES,
    UE_ADL_AMBIGUITY_S,
    UE_ADL_CUTOFF_HZ,
    UE_ADL_ORDER,
    bounds_notes,
    lowpass,
    movement_bounds,
    noise_notes,
    white_noise_sd,
)
from reachlab.planar import (
    NOTE_TILT_DEG,
    PlanarArm,
    check_plane,
    lab_vertical,
    planar_arm,
    vertical_of,
)
from reachlab.sides import choose_arm, mirror, reflect, travel

MIN_FRAMES = 32  # a 5th-order filtfilt needs a few times its order of samples, and a movement
# A recording is a reach only if its fingertip (low-passed, lab frame) peaks at 0.10 m/s or more
# and travels at least 5 cm.  Reaches, even slow pathological ones, peak at a few tenths of a m/s
# and cover tens of cm (Table 2: CD 0.30-0.72 m); a resting arm's marker noise and sway stay
# around 0.02-0.05 m/s and 1-2 cm (the right arm during the UE-ADL left reaches).
MIN_PEAK_SPEED = 0.10  # m/s
MIN_PATH = 0.05  # m


@dataclass
class TrialAnalysis:
    t: np.ndarray  # (n,) s from onset
    hand: np.ndarray  # (n, 2) m, shoulder at the origin, x forward, y up
    elbow: np.ndarray  # (n, 2)
    theta: np.ndarray  # (n, 2) rad
    speed: np.ndarray  # (n,) fingertip tangential speed in the plane, shoulder fixed, m/s
    features: PathFeatures
    onset_s: float  # from the first analysed frame
    offset_s: float
    rate: float
    n_frames: int
    plane: dict[str, Any]
    segment_lengths: dict[str, float | None]
    marker_map: dict[str, str]
    gaps: dict[str, dict[str, int]]
    fmt: str
    theta0: np.ndarray  # start posture, within the model's joint bounds
    source: str = ""
    arm_length: float = 0.0  # L used for RP and CI, m
    threshold: float = 0.05
    cutoff_hz: float = 10.0
    notes: list[str] = field(default_factory=list)
    finger_speed_lab: np.ndarray | None = None  # (n,) 3-D fingertip speed in the lab frame, m/s
    onset_from: str = "lab"
    # the lab vertical used ({"axis": "+y", "why": ...}) and the arm analysed
    # ({"side": "left", "mirrored": True, "why": ...}; side None for landmarks handed in)
    vertical: dict[str, Any] = field(default_factory=dict)
    arm: dict[str, Any] = field(
        default_factory=lambda: {"side": None, "mirrored": False, "why": "landmarks given"}
    )
    onset_rule: str = "paper"
    bounds_speed: np.ndarray | None = None  # (n,) the speed onset and offset were found on, m/s
    # sd of the white noise on each landmark (m, per coordinate), from the low-pass's residual:
    # what the IOC adds to its predictions to measure them as the recordings were
    marker_noise_m: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able: lists and floats, None for what is unknown (never NaN)."""
        return json_safe(
            {
                "source": self.source,
                "fmt": self.fmt,
                "rate": self.rate,
                "n_frames": self.n_frames,
                "onset_s": self.onset_s,
                "offset_s": self.offset_s,
                "threshold": self.threshold,
                "cutoff_hz": self.cutoff_hz,
                "arm_length": self.arm_length,
                "features": self.features.to_dict(),
                "plane": self.plane,
                "segment_lengths": self.segment_lengths,
                "marker_map": self.marker_map,
                "gaps": self.gaps,
                "theta0": self.theta0,
                "notes": self.notes,
                "trajectory": {
                    "t": self.t,
                    "hand": self.hand,
                    "elbow": self.elbow,
                    "theta": self.theta,
                    "speed": self.speed,
                    "finger_speed_lab": self.finger_speed_lab,
                },
                "onset_from": self.onset_from,
                "vertical": self.vertical,
                "arm": self.arm,
                "onset_rule": self.onset_rule,
                "marker_noise_m": self.marker_noise_m,
            }
        )



def analyse_landmarks(
    landmarks: Mapping[str, np.ndarray],
    rate: float,
    *,
    source: str = "<landmarks>",
    subject: Subject | None = None,
    bar_distance: float | None = None,
    cutoff_hz: float = 10.0,
    threshold: float = 0.05,
    n_samples: int = 200,
    up: str | np.ndarray = "z",
    onset_from: str = "lab",
    up_why: str = CALLER_WHY,
    onset_rule: str = "paper",
    estimate_noise: bool = True,
) -> tuple[TrialAnalysis, PlanarArm]:
    """The analysis proper, from shoulder/elbow/finger trajectories (n, 3) in metres.

    ``up`` is the lab vertical and ``up_why`` where it comes from.  A fingertip that does not
    reach (MIN_PEAK_SPEED, MIN_PATH) and a movement plane far from vertical (MAX_TILT_DEG) are
    InputErrors.  ``onset_from="lab"`` finds onset and offset on the fingertip's speed in the
    lab frame (the hand starting and stopping, as motion-capture labs define it; trunk motion
    included);
    ``"shoulder"`` on its speed relative to the shoulder in the movement plane.
    ``onset_rule="ue-adl"`` finds them as the UE-ADL database's processed files do (see
    ONSET_RULES): on the lab-frame fingertip speed low-passed at 2.24 Hz (4th order), whole
    frames at or above ``threshold`` × its peak; the analysed trajectory keeps ``cutoff_hz``.
    ``estimate_noise`` False skips ``marker_noise_m`` (a prediction measured with known noise).
    """
    if onset_from not in ("lab", "shoulder"):
        raise ParameterError(f"onset_from must be 'lab' or 'shoulder', not {onset_from!r}")
    if onset_rule not in ONSET_RULES:
        raise ParameterError(f"onset_rule must be one of {ONSET_RULES}, not {onset_rule!r}")
    if onset_rule == "ue-adl" and onset_from != "lab":
        raise ParameterError("the UE-ADL onset rule uses the lab-frame fingertip speed")
    if not 0.0 < threshold < 1.0:
        raise ParameterError(
            f"threshold must be a fraction of the peak speed in (0, 1), not {threshold}"
        )
    if n_samples < 10:
        raise ParameterError(f"n_samples must be at least 10, not {n_samples}")
    if not 0.0 < cutoff_hz < rate / 2:
        raise InputError(
            source,
            f"a {cutoff_hz:g} Hz low-pass needs a sampling rate above {2 * cutoff_hz:g} Hz "
            f"(the file says {rate:g} Hz)",
        )
    n = len(landmarks["finger"])
    if n < MIN_FRAMES:
        raise InputError(
            source, f"{n} frame(s): too short to filter and analyse (needs {MIN_FRAMES})"
        )
    smooth = {
        role: lowpass(np.asarray(p, dtype=float), rate, cutoff_hz) for role, p in landmarks.items()
    }
    marker_noise = {
        role: float(white_noise_sd(p, rate, cutoff_hz)) for role, p in landmarks.items()
    } if estimate_noise else {}  # fmt: skip
    try:
        arm = planar_arm(smooth["shoulder"], smooth["elbow"], smooth["finger"], up)
    except InputError as exc:
        raise InputError(source, exc.problem) from None
    if min(arm.upper_arm.mean(), arm.forearm_hand.mean()) < 1e-3:
        raise InputError(source, "a segment has zero length: two landmarks coincide")
    frame_t = np.arange(n) / rate
    speed_frames = np.linalg.norm(np.gradient(arm.hand, 1.0 / rate, axis=0), axis=1)
    if not np.isfinite(speed_frames).all() or speed_frames.max() < 1e-4:  # < 0.1 mm/s
        raise InputError(source, "the fingertip does not move")
    path, peak = travel(smooth["finger"], rate)
    if peak < MIN_PEAK_SPEED or path < MIN_PATH:
        raise InputError(
            source,
            f"nothing reaches: the fingertip peaks at {peak:.3f} m/s over a {100 * path:.1f} cm "
            f"path (a reach needs {MIN_PEAK_SPEED:g} m/s and {100 * MIN_PATH:g} cm); is this "
            "the resting arm? Choose the arm that moved (arm='left' or arm='right')",
        )
    vertical = vertical_of(up, up_why)
    check_plane(arm.plane, vertical, source, subject)
    lab_frames = np.linalg.norm(np.gradient(smooth["finger"], 1.0 / rate, axis=0), axis=1)
    if onset_rule == "ue-adl":
        bounds_finger = lowpass(
            np.asarray(landmarks["finger"], dtype=float), rate, UE_ADL_CUTOFF_HZ, UE_ADL_ORDER
        )
        bounds_frames = np.linalg.norm(np.gradient(bounds_finger, 1.0 / rate, axis=0), axis=1)
    else:
        bounds_finger = smooth["finger"] if onset_from == "lab" else None
        bounds_frames = lab_frames if onset_from == "lab" else speed_frames
    onset, offset = movement_bounds(bounds_frames, rate, threshold, frames=onset_rule == "ue-adl")
    if offset - onset < 3.0 / rate:
        raise InputError(source, "no movement found: the speed peak lasts under three frames")

    t_new = np.linspace(onset, offset, n_samples)
    hand_spline = CubicSpline(frame_t, arm.hand, axis=0)
    hand = hand_spline(t_new)
    speed = np.linalg.norm(hand_spline(t_new, 1), axis=1)
    elbow = CubicSpline(frame_t, arm.elbow, axis=0)(t_new)
    theta = CubicSpline(frame_t, arm.theta, axis=0)(t_new)
    theta[:, 1] = np.clip(theta[:, 1], 0.0, np.pi)  # the spline may overshoot a clipped 0
    t = t_new - onset
    lab_speed = np.linalg.norm(CubicSpline(frame_t, smooth["finger"], axis=0)(t_new, 1), axis=1)
    bounds_speed = (
        speed
        if bounds_finger is None
        else np.linalg.norm(CubicSpline(frame_t, bounds_finger, axis=0)(t_new, 1), axis=1)
    )

    upper, fore = float(arm.upper_arm.mean()), float(arm.forearm_hand.mean())
    lengths: dict[str, float | None] = {
        "upper_arm": upper,
        "forearm_hand": fore,
        "upper_arm_sd": float(arm.upper_arm.std()),
        "forearm_hand_sd": float(arm.forearm_hand.std()),
        "anthropometric_upper_arm": subject.l1 if subject else None,
        "anthropometric_forearm_hand": subject.l2 if subject else None,
    }
    arm_length = subject.L if subject is not None else upper + fore
    features = path_features(t, hand, arm_length, theta=theta, speed=speed, bar_x=bar_distance)
    theta0 = np.clip(
        theta[0],
        [BOUNDS["theta1"][0], BOUNDS["theta2"][0]],
        [BOUNDS["theta1"][1], BOUNDS["theta2"][1]],
    )
    numbers = [hand, elbow, theta, speed, lab_speed, theta0]
    numbers += [np.asarray(v, dtype=float) for v in features.to_dict().values() if v is not None]
    if not all(np.isfinite(x).all() for x in numbers):  # never hand back a half-made result
        raise InputError(source, "the analysis produced non-finite values (degenerate markers?)")
    # physical notes on the analysed fingertip speed; the UE-ADL rule's own speed rings next to
    # a sharp start or stop, so its nearby returns to the level make a bound ambiguous
    notes = bounds_notes(
        lab_frames if onset_from == "lab" else speed_frames, rate, threshold, onset, offset
    )
    if onset_rule == "ue-adl":
        notes += [
            note
            for note in bounds_notes(
                bounds_frames, rate, threshold, onset, offset, ambiguity_window=UE_ADL_AMBIGUITY_S
            )
            if note.startswith("ambiguous")
        ]
    notes += noise_notes(marker_noise.get("finger", 0.0), cutoff_hz, threshold)
    if arm.theta2_clipped:
        notes.append(f"planar elbow angle below 0 in {arm.theta2_clipped} frames, set to 0")
    if arm.plane.horizontal:
        notes.append("the movement plane is horizontal: y is lateral, not up")
    elif arm.plane.tilt_deg > NOTE_TILT_DEG:
        notes.append(
            f"the movement plane is {arm.plane.tilt_deg:.0f}° from vertical with the vertical "
            f"axis {vertical['axis']} ({vertical['why']})"
        )
    result = TrialAnalysis(
        t=t,
        hand=hand,
        elbow=elbow,
        theta=theta,
        speed=speed,
        features=features,
        onset_s=float(onset),
        offset_s=float(offset),
        rate=float(rate),
        n_frames=int(n),
        plane={
            "variance_explained": arm.plane.variance_explained,
            "tilt_deg": arm.plane.tilt_deg,
            "normal": arm.plane.normal,
            "x_axis": arm.plane.x_axis,
            "y_axis": arm.plane.y_axis,
            "horizontal": arm.plane.horizontal,
        },
        segment_lengths=lengths,
        marker_map={},
        gaps={},
        fmt="",
        theta0=theta0,
        source=source,
        arm_length=float(arm_length),
        threshold=threshold,
        cutoff_hz=cutoff_hz,
        notes=notes,
        finger_speed_lab=lab_speed,
        onset_from=onset_from,
        vertical=vertical,
        onset_rule=onset_rule,
        bounds_speed=bounds_speed,
        marker_noise_m=marker_noise,
    )
    return result, arm


def _as_input_error(load: Callable[..., TrialAnalysis]) -> Callable[..., TrialAnalysis]:
    """Any exception out of ``load`` that is not already a ReachlabError becomes an InputError
    naming the file: degenerate geometry the checks missed is still the file's fault."""

    @functools.wraps(load)
    def wrapper(source: str | Path | bytes | MarkerData, **kwargs: Any) -> TrialAnalysis:
        try:
            return load(source, **kwargs)
        except ReachlabError:
            raise
        except Exception as exc:
            name = (
                source.source
                if isinstance(source, MarkerData)
                else source_name(source, kwargs.get("filename"))
            )
            raise InputError(
                name, f"cannot analyse the recording ({type(exc).__name__}: {exc})"
            ) from None

    return wrapper


@_as_input_error
def load_trial(
    source: str | Path | bytes | MarkerData,
    *,
    filename: str | None = None,
    fmt: str | None = None,
    static: str | Path | bytes | MarkerData | None = None,
    static_filename: str | None = None,
    marker_map: Mapping[str, str] | str | None = None,
    subject: Subject | None = None,
    bar_distance: float | None = None,
    cutoff_hz: float = 10.0,
    threshold: float = 0.05,
    n_samples: int = 200,
    units: str | None = None,
    up: str | None = None,
    arm: str | None = None,
    onset_from: str = "lab",
    onset_rule: str = "paper",
    max_gap: int = DEFAULT_MAX_GAP,
    max_bytes: int | None = None,
) -> TrialAnalysis:
    """Read, reconstruct and analyse one trial.  Any problem with the files is an InputError.

    ``static`` is the static calibration trial whose landmarks (epicondyles, humeral head) are
    carried by rigid clusters; ``marker_map`` overrides the auto-detected roles; ``up`` is the
    lab's vertical axis ("z", "y", "-y" ...; None: the format's convention, reachlab.io.vertical);
    ``arm`` the side to analyse ("left", "right"; None: the arm that moved, reachlab.sides), a
    left arm being mirrored into the model's right-arm convention; ``onset_from`` chooses the
    speed that defines onset and offset and ``onset_rule`` how (``"paper"``, or ``"ue-adl"`` to
    reproduce that database's bounds).
    """
    kw: dict[str, Any] = {"max_gap": max_gap}
    if max_bytes is not None:
        kw["max_bytes"] = max_bytes
    data = (
        source
        if isinstance(source, MarkerData)
        else read_markers(source, filename=filename, fmt=fmt, units=units, **kw)
    )
    static_data = (
        static
        if static is None or isinstance(static, MarkerData)
        else read_markers(static, filename=static_filename, units=units, **kw)
    )
    if up is not None:
        up, up_why = normalise_axis(up, data.source), CALLER_WHY
    else:
        up, up_why = (data.up, data.up_why) if data.up else DEFAULT_UP
    landmarks, frames, side = choose_arm(
        data,
        static_data,
        marker_map,
        arm,
        max_gap,
        lambda p: lowpass(p, data.rate, cutoff_hz),
    )
    series = {
        role: lm.positions[frames]
        for role, lm in landmarks.items()
        if role in ("shoulder", "elbow", "finger")
    }
    if side.mirrored:
        series, mirror_normal = mirror(series, lab_vertical(up))
    result, _ = analyse_landmarks(
        series,
        data.rate,
        source=data.source,
        subject=subject,
        bar_distance=bar_distance,
        cutoff_hz=cutoff_hz,
        threshold=threshold,
        n_samples=n_samples,
        up=up,
        onset_from=onset_from,
        up_why=up_why,
        onset_rule=onset_rule,
    )
    result.arm = side.to_dict()
    if side.mirrored:  # the plane's directions in the recording's own lab frame
        for key in ("normal", "x_axis", "y_axis"):
            result.plane[key] = reflect(result.plane[key], mirror_normal)
    result.marker_map = {role: _describe(lm) for role, lm in landmarks.items()}
    result.gaps = data.gaps
    result.fmt = data.fmt
    result.notes = data.notes + result.notes
    if not side.routine:
        result.notes.append(
            f"the {side.side} arm analysed ({side.why})"
            + ("; mirrored into the model's right-arm convention" if side.mirrored else "")
        )
    if frames.start or frames.stop != data.n_frames:
        result.notes.append(
            f"frames {frames.start}..{frames.stop - 1} analysed (markers missing outside)"
        )
    result.onset_s += frames.start / data.rate
    result.offset_s += frames.start / data.rate
    return result


def _describe(lm: Landmark) -> str:
    text = f"{lm.spec} ({lm.method}"
    if lm.fit_rms is not None and math.isfinite(lm.fit_rms):
        text += f", fit rms {lm.fit_rms * 1e3:.1f} mm"
    return text + ")"


