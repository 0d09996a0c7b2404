"""The movement plane and the planar shoulder–elbow–fingertip arm (science.md §1, §7).

The plane is the PCA plane of the arm markers.  In it, ``y`` is the direction closest to the lab
vertical (the vertical's projection) and ``x`` is perpendicular to it, pointing where the
fingertip is relative to the shoulder (forward).  The shoulder is the origin in every frame.
A plane the chosen vertical does not fit is refused (``check_plane``), naming the axis to try.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from reachlab.errors import InputError, ParameterError
from reachlab.io.vertical import normalise_axis

if TYPE_CHECKING:
    from reachlab.arm import Subject

AXES = {"x": 0, "y": 1, "z": 2}


def lab_vertical(up: str | np.ndarray = "z") -> np.ndarray:
    """``"z"``, ``"-y"``... or a 3-vector -> unit vector of the lab's up direction."""
    if isinstance(up, str):
        axis = normalise_axis(up)
        v = np.zeros(3)
        v[AXES[axis[1]]] = -1.0 if axis[0] == "-" else 1.0
        return v
    v = np.asarray(up, dtype=float)
    if v.shape != (3,) or not np.isfinite(v).all() or np.linalg.norm(v) == 0:
        raise ParameterError("the vertical must be a non-zero 3-vector")
    return v / np.linalg.norm(v)


@dataclass
class Plane:
    origin: np.ndarray  # a point of the plane (centroid of the arm markers)
    x_axis: np.ndarray  # unit 3-vectors: forward, up, normal (right-handed)
    y_axis: np.ndarray
    normal: np.ndarray
    variance_explained: float  # share of the variance in the first two components
    tilt_deg: float  # angle between the plane and the lab vertical (0 = vertical plane)
    horizontal: bool  # the plane is within 10° of horizontal: y is then lateral, not up


@dataclass
class PlanarArm:
    plane: Plane
    elbow: np.ndarray  # (n, 2), shoulder at the origin
    hand: np.ndarray  # (n, 2)
    theta: np.ndarray  # (n, 2) rad: θ1 from +x CCW, θ2 elbow flexion
    theta2_clipped: int  # frames where the planar elbow angle was < 0 and set to 0
    upper_arm: np.ndarray  # (n,) 3-D shoulder–elbow distance, m
    forearm_hand: np.ndarray  # (n,) 3-D elbow–fingertip distance, m


def fit_plane(shoulder: np.ndarray, elbow: np.ndarray, finger: np.ndarray, up: np.ndarray) -> Plane:
    cloud = np.concatenate([shoulder, elbow, finger])
    origin = cloud.mean(axis=0)
    _, s, vt = np.linalg.svd(cloud - origin, full_matrices=False)
    var = s**2
    explained = float(var[:2].sum() / var.sum()) if var.sum() > 0 else 0.0
    normal = vt[2]
    sin_tilt = float(abs(normal @ up))
    tilt = float(np.degrees(np.arcsin(min(1.0, sin_tilt))))
    reach = (finger - shoulder).mean(axis=0)
    horizontal = tilt > 80.0
    if not horizontal:
        y = up - (up @ normal) * normal
        y /= np.linalg.norm(y)
        x = np.cross(y, normal)
        if reach @ x < 0:
            x = -x
    else:  # horizontal-plane movement: x forward (towards the hand), y to its left
        x = reach - (reach @ normal) * normal
        if np.linalg.norm(x) < 1e-12:
            raise InputError(None, "the fingertip does not move away from the shoulder")
        x /= np.linalg.norm(x)
        normal = normal if normal @ up >= 0 else -normal
        y = np.cross(normal, x)
    normal = np.cross(x, y)
    return Plane(origin, x, y, normal, explained, tilt, horizontal)


def planar_arm(
    shoulder: np.ndarray,
    elbow: np.ndarray,
    finger: np.ndarray,
    up: str | np.ndarray = "z",
) -> PlanarArm:
    """Project the three landmarks (n, 3) on the movement plane and compute the joint angles."""
    shoulder, elbow, finger = (np.asarray(a, dtype=float) for a in (shoulder, elbow, finger))
    plane = fit_plane(shoulder, elbow, finger, lab_vertical(up))
    e2, h2, th1, th2 = _project(plane, shoulder, elbow, finger)
    if plane.horizontal and np.median(th2) < 0:
        # Seen from above, a right arm flexes counter-clockwise and a left arm clockwise: in a
        # horizontal plane the side of y is chosen so that elbow flexion is positive.
        plane.y_axis, plane.normal = -plane.y_axis, -plane.normal
        e2, h2, th1, th2 = _project(plane, shoulder, elbow, finger)
    negative = th2 < 0
    # In a vertical plane with x forward and y up either arm flexes counter-clockwise; a
    # slightly negative planar angle is hyperextension or projection noise at a straight elbow.
    th2 = np.where(negative, 0.0, th2)
    return PlanarArm(
        plane=plane,
        elbow=e2,
        hand=h2,
        theta=np.column_stack([th1, th2]),
        theta2_clipped=int(negative.sum()),
        upper_arm=np.linalg.norm(elbow - shoulder, axis=1),
        forearm_hand=np.linalg.norm(finger - elbow, axis=1),
    )


def _project(
    plane: Plane, shoulder: np.ndarray, elbow: np.ndarray, finger: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """In-plane elbow and fingertip (shoulder at the origin), θ1 and the signed planar θ2."""
    basis = np.stack([plane.x_axis, plane.y_axis])  # (2, 3)
    e2 = (elbow - shoulder) @ basis.T
    h2 = (finger - shoulder) @ basis.T
    th1 = np.unwrap(np.arctan2(e2[:, 1], e2[:, 0]))
    th1 -= 2 * np.pi * np.round(np.median(th1) / (2 * np.pi))  # keep it within (-π, π]
    fore = h2 - e2
    th2 = np.angle(np.exp(1j * (np.arctan2(fore[:, 1], fore[:, 0]) - th1)))
    return e2, h2, th1, th2


# The model's arm moves in a vertical plane: a movement plane more than 45° from the chosen
# vertical (closer to horizontal than to vertical) means the wrong axis, and is refused; from
# 30° on, the tilt is noted.  A horizontal-plane subject (Text S2 §2, g = 0) expects a plane
# within 10° of horizontal instead.
MAX_TILT_DEG = 45.0
NOTE_TILT_DEG = 30.0
# The plane test cannot tell the vertical from the forward axis (both lie in a sagittal plane):
# a forward axis taken for the vertical keeps the plane vertical and turns the arm by 90°.  Only
# the file (C3D POINT:Y_SCREEN, a CSV's "# up:") or the caller can say which is up; the markers
# cannot (the paper's P1 reaches keep the upper arm above the horizontal, as overhead reaches do).


def vertical_of(up: str | np.ndarray, why: str) -> dict[str, Any]:
    axis = normalise_axis(up) if isinstance(up, str) else lab_vertical(up).tolist()
    return {"axis": axis, "why": why}


def check_plane(
    plane: Plane, vertical: dict[str, Any], source: str, subject: Subject | None
) -> None:
    """Refuse a movement plane that the chosen vertical does not fit (see MAX_TILT_DEG)."""
    if subject is not None and subject.plane == "horizontal":
        if plane.horizontal:
            return
        expected = "horizontal (the subject's plane)"
    elif plane.tilt_deg <= MAX_TILT_DEG:
        return
    else:
        expected = f"vertical (at most {MAX_TILT_DEG:g}° of tilt)"
    raise InputError(
        source,
        f"the movement plane is {plane.tilt_deg:.0f}° from vertical with the vertical axis "
        f"{vertical['axis']} ({vertical['why']}); the model needs it {expected}: "
        + axis_fix(plane, vertical, horizontal=expected.startswith("horizontal")),
    )


def axis_fix(plane: Plane, vertical: dict[str, Any], horizontal: bool = False) -> str:
    """The fix to suggest: the other lab axes within 30° of the movement plane (of its normal for
    a horizontal-plane subject), the common vertical axes first (OpenSim's Y, Vicon's Z, X)."""

    def fits(name: str) -> bool:  # cos 60° = 0.5, cos 30° = 0.866 (angles to the normal)
        c = abs(float(plane.normal["xyz".index(name)]))
        return (c > 0.866 if horizontal else c < 0.5) and name != str(vertical["axis"])[-1:]

    in_plane = [name for name in "yzx" if fits(name)]
    if not in_plane:
        return (
            "no other lab axis fits the movement plane: set the vertical axis (up=...) or "
            "check that the recording is a planar reach"
        )
    return "set the vertical axis: " + " or ".join(f"up='{name}'" for name in in_plane)
