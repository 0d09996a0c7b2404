"""Synthetic recordings for the motion-capture tests (geometry known in closed form)."""

from __future__ import annotations

import numpy as np


def min_jerk(s: np.ndarray) -> np.ndarray:
    """Minimum-jerk position profile 10s³ − 15s⁴ + 6s⁵ on [0, 1], clamped outside."""
    s = np.clip(s, 0.0, 1.0)
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def plane_basis(tilt_deg: float, yaw_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Lab vectors of the plane's forward and up axes: a vertical sagittal plane (Y forward,
    Z up) turned by ``yaw`` about Z and then tilted by ``tilt`` about the forward axis."""
    yaw, tilt = np.radians(yaw_deg), np.radians(tilt_deg)
    fwd = np.array([-np.sin(yaw), np.cos(yaw), 0.0])
    lat = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    up = np.cos(tilt) * np.array([0.0, 0.0, 1.0]) + np.sin(tilt) * lat
    return fwd, up


def synthetic_reach(
    *,
    rate: float = 100.0,
    duration: float = 0.7,
    rest: float = 0.5,
    theta_start=(-1.2, 1.6),
    theta_end=(-0.2, 0.5),
    l1: float = 0.30,
    l2: float = 0.45,
    tilt_deg: float = 12.0,
    yaw_deg: float = 20.0,
    shoulder0=(0.2, -0.3, 1.3),
    shoulder_drift=(0.0, 0.0),  # (forward, up) in the plane, m
) -> dict:
    """A planar two-joint reach with min-jerk joint angles, embedded in 3-D (metres)."""
    n = round((2 * rest + duration) * rate) + 1
    t = np.arange(n) / rate
    s = min_jerk((t - rest) / duration)
    th = np.asarray(theta_start) + np.outer(s, np.subtract(theta_end, theta_start))
    fwd, up = plane_basis(tilt_deg, yaw_deg)
    shoulder = np.asarray(shoulder0) + np.outer(s, shoulder_drift[0] * fwd + shoulder_drift[1] * up)
    e2 = l1 * np.column_stack([np.cos(th[:, 0]), np.sin(th[:, 0])])
    h2 = e2 + l2 * np.column_stack([np.cos(th.sum(1)), np.sin(th.sum(1))])
    lift = lambda p: shoulder + np.outer(p[:, 0], fwd) + np.outer(p[:, 1], up)  # noqa: E731
    return {
        "t": t,
        "theta": th,
        "shoulder": shoulder,
        "elbow": lift(e2),
        "finger": lift(h2),
        "elbow2d": e2,
        "hand2d": h2,
        "rate": rate,
        "duration": duration,
        "rest": rest,
        "tilt_deg": tilt_deg,
        "l1": l1,
        "l2": l2,
    }


def reach_markers(reach: dict) -> tuple[list[str], np.ndarray]:
    labels = ["RSHO", "RELB", "RFTP"]
    return labels, np.stack([reach["shoulder"], reach["elbow"], reach["finger"]], axis=1)
