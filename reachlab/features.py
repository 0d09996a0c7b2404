"""Kinematic features of a planar fingertip path (science.md §7).

One implementation shared by the OCP results, the motion analysis of recordings and the IOC
metrics, so a predicted and a measured movement are always measured the same way.
Paths are arrays of shape (N, 2) in metres, shoulder at the origin, x forward, y up.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from scipy.interpolate import CubicSpline


def _as_path(path: np.ndarray) -> np.ndarray:
    path = np.asarray(path, dtype=float)
    if path.ndim != 2 or path.shape[1] != 2 or path.shape[0] < 2:
        raise ValueError(f"a path is an (N >= 2, 2) array, got shape {path.shape}")
    return path


def min_jerk(s: np.ndarray) -> np.ndarray:
    """The minimum-jerk time course 10s³ − 15s⁴ + 6s⁵ on normalised time s ∈ [0, 1]."""
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def resample_uniform(
    t: np.ndarray, values: np.ndarray, n: int = 200
) -> tuple[np.ndarray, np.ndarray]:
    """Cubic-spline resampling of ``values`` (N, ...) on ``n`` equally spaced times."""
    t = np.asarray(t, dtype=float)
    t_new = np.linspace(t[0], t[-1], n)
    return t_new, CubicSpline(t, np.asarray(values, dtype=float), axis=0)(t_new)


def resample_arclength(
    path: np.ndarray, n: int = 200, carry: np.ndarray | None = None
) -> np.ndarray:
    """``n`` points equally spaced in arc length along a path (linear between samples): (n, 2).

    ``carry`` ((N,) or (N, k) values at the path's points, e.g. their times) is interpolated at
    the same arc lengths and appended as columns: (n, 2 + k).  A path that does not move has
    no arc length to follow: its samples are spread evenly in their order instead (``n`` copies
    of the point, and carried times still running from the first to the last).
    """
    path = _as_path(path)
    columns = path
    if carry is not None:
        carry = np.asarray(carry, dtype=float).reshape(len(path), -1)
        columns = np.column_stack([path, carry])
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    if s[-1] == 0.0:
        s, s_new = np.arange(len(path), dtype=float), np.linspace(0.0, len(path) - 1.0, n)
        return np.column_stack([np.interp(s_new, s, c) for c in columns.T])
    keep = np.concatenate([[True], np.diff(s) > 0])  # drop repeated points (arm at rest)
    s_new = np.linspace(0.0, s[-1], n)
    return np.column_stack([np.interp(s_new, s[keep], c[keep]) for c in columns.T])


def tangential_speed(t: np.ndarray, path: np.ndarray) -> np.ndarray:
    path = _as_path(path)
    return np.linalg.norm(np.gradient(path, np.asarray(t, dtype=float), axis=0), axis=1)


def curvilinear_distance(path: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(_as_path(path), axis=0), axis=1).sum())


def signed_chord_distance(path: np.ndarray) -> np.ndarray:
    """Signed distance of each point from the segment joining the path's own endpoints.

    Positive above the chord (the path is concave, science.md §7).  "Above" is taken relative to
    the chord direction made to point forward (+x), so a backward movement is signed alike.
    """
    path = _as_path(path)
    chord = path[-1] - path[0]
    length = float(np.hypot(*chord))
    if length == 0.0:
        return np.zeros(len(path))
    if chord[0] < 0 or (chord[0] == 0 and chord[1] < 0):
        chord = -chord
    rel = path - path[0]
    return (chord[0] * rel[:, 1] - chord[1] * rel[:, 0]) / length


def sipc(path: np.ndarray) -> float:
    """Signed index of path curvature: the largest deviation from the chord over its length."""
    path = _as_path(path)
    length = float(np.linalg.norm(path[-1] - path[0]))
    if length == 0.0:
        return 0.0
    d = signed_chord_distance(path)
    return float(d[np.argmax(np.abs(d))] / length)


def movement_vector_deg(path: np.ndarray) -> float:
    """Counter-clockwise angle (deg) between the horizontal and the start→end segment."""
    path = _as_path(path)
    dx, dy = path[-1] - path[0]
    return math.degrees(math.atan2(dy, dx))


def reached_point(path: np.ndarray, arm_length: float) -> float:
    """RP: end height of the fingertip over the arm length L."""
    return float(_as_path(path)[-1, 1] / arm_length)


def joint_coupling_r2(theta: np.ndarray) -> float:
    """Squared correlation of shoulder and elbow angles (1 for a straight joint-space path)."""
    theta = np.asarray(theta, dtype=float)
    a, b = theta[:, 0] - theta[:, 0].mean(), theta[:, 1] - theta[:, 1].mean()
    denom = float(np.sqrt((a @ a) * (b @ b)))
    if denom == 0.0:
        return 1.0  # one joint still: the joint-space path is a straight line
    return float((a @ b / denom) ** 2)


def point_to_polyline_distance(points: np.ndarray, polyline: np.ndarray) -> np.ndarray:
    """Euclidean distance of each point to the nearest point of a polyline."""
    points, polyline = _as_path(points), _as_path(polyline)
    import shapely  # GEOS: ~6x faster than a dense points x segments array (200 x 199)

    return shapely.distance(shapely.points(points), shapely.LineString(polyline))


def cartesian_error(simulated: np.ndarray, measured: np.ndarray) -> float:
    """E_Cart: the largest distance from a simulated point to the measured path (m)."""
    return float(point_to_polyline_distance(simulated, measured).max())


def curvature_error(simulated: np.ndarray, measured: np.ndarray) -> float:
    """E_Curv: max over time of |d_s(sim) − d_s(meas)|; both paths on the same time samples."""
    simulated, measured = _as_path(simulated), _as_path(measured)
    if len(simulated) != len(measured):
        raise ValueError("E_Curv compares paths sampled at the same normalised times")
    return float(np.abs(signed_chord_distance(simulated) - signed_chord_distance(measured)).max())


def area_between_paths(a: np.ndarray, b: np.ndarray) -> float:
    """Δpaths: exact area (m²) enclosed between two paths, closed by joining their endpoints.

    The closed outline can cross itself where the paths cross; shapely's ``make_valid`` splits
    it into simple pieces so the lobes add up instead of cancelling as in a plain shoelace sum.
    """
    from shapely import make_valid
    from shapely.geometry import Polygon

    ring = np.vstack([_as_path(a), _as_path(b)[::-1]])
    return float(make_valid(Polygon(ring)).area)


@dataclass(frozen=True)
class PathFeatures:
    md: float  # movement duration, s
    pv: float  # peak tangential velocity, m/s
    mean_velocity: float  # CD / MD, m/s
    tpv: float  # relative time to peak velocity
    vpeak_vmean: float
    cd: float  # curvilinear distance, m
    rp: float  # end height / L
    mv_deg: float
    sipc: float
    end_x: float
    end_y: float
    joint_coupling_r2: float | None = None
    shoulder_amplitude_deg: float | None = None
    elbow_amplitude_deg: float | None = None
    constant_error: float | None = None  # |end x − bar x|, m, when a bar is given

    def to_dict(self) -> dict[str, float | None]:
        return asdict(self)


def path_features(
    t: np.ndarray,
    path: np.ndarray,
    arm_length: float,
    *,
    theta: np.ndarray | None = None,
    speed: np.ndarray | None = None,
    bar_x: float | None = None,
) -> PathFeatures:
    """All §7 features of one movement between its onset and offset.

    ``speed`` may be given exactly (e.g. from the OCP's joint velocities); otherwise it is
    differentiated from the samples.  Joint features need ``theta`` (N, 2) in radians.
    """
    t = np.asarray(t, dtype=float)
    path = _as_path(path)
    v = tangential_speed(t, path) if speed is None else np.asarray(speed, dtype=float)
    md = float(t[-1] - t[0])
    cd = curvilinear_distance(path)
    i_peak = int(np.argmax(v))
    mean_v = cd / md if md > 0 else 0.0
    amplitudes: tuple[float | None, float | None] = (None, None)
    r2 = None
    if theta is not None:
        theta = np.asarray(theta, dtype=float)
        r2 = joint_coupling_r2(theta)
        span = np.degrees(theta.max(axis=0) - theta.min(axis=0))
        amplitudes = (float(span[0]), float(span[1]))
    return PathFeatures(
        md=md,
        pv=float(v[i_peak]),
        mean_velocity=mean_v,
        tpv=float((t[i_peak] - t[0]) / md) if md > 0 else 0.0,
        vpeak_vmean=float(v[i_peak] / mean_v) if mean_v > 0 else 0.0,
        cd=cd,
        rp=reached_point(path, arm_length),
        mv_deg=movement_vector_deg(path),
        sipc=sipc(path),
        end_x=float(path[-1, 0]),
        end_y=float(path[-1, 1]),
        joint_coupling_r2=r2,
        shoulder_amplitude_deg=amplitudes[0],
        elbow_amplitude_deg=amplitudes[1],
        constant_error=None if bar_x is None else float(abs(path[-1, 0] - bar_x)),
    )
