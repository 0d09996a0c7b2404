"""A fitted mix's movement as the motion analysis would record it: the processing's own bias.

The IOC compares the OCP's movement, from the start posture at rest over the measured
duration, with recordings that went through the motion analysis: onset and offset at 5 % of
peak speed trim the movement's slow ends, so the measured start posture is already moving and
the measured duration is 6–10 % short of the planned one.  Even noise-free recordings of a
mix α are therefore fitted best by another mix α̂(α) ≠ α (``bench/onset_bias.py``: Φ1 of the
true weights ≈ 12 mm against such recordings).  That bias is systematic: no resampling of the
trials sees it.

``recorded_path`` simulates it for one condition: the OCP of α from a rest posture over a
planned duration, found so that the analysed movement (``reachlab.analysis.analyse_landmarks``,
the same code every recording goes through) starts at the condition's measured posture and
lasts its measured duration; the analysed, time-normalised fingertip path is what a noise-free
recording of α in that condition would look like.  Refitting those paths from α (the bootstrap
machinery, ``reachlab.ioc.uncertainty``) gives α̂(α) − α at the fitted optimum: the processing
bias, to first order the same at the true mix.  Not beyond first order: the bias and the Φ gap
it leaves differ across the simplex, so the profile's floor also takes the gap at the pure
searched costs (``reachlab.ioc.uncertainty.vertex_gaps``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from reachlab.arm import Subject, elbow, fingertip
from reachlab.errors import ParameterError

RATE_HZ = 100.0  # a typical motion-capture rate (the synthetic studies' own)
REST_S = 0.4  # still frames before and after, so that onset and offset are found
SHOULDER_LAB_M = np.array([0.25, 0.0, 1.25])  # any lab placement: the analysis is planar
S5 = 0.0593  # minimum jerk's time fraction below 5 % of peak speed at each end (first guess)
MAX_STRETCH = 2.0  # planned over measured duration at most (minimum jerk: 1.13)


@dataclass
class RecordedPath:
    path: np.ndarray  # (200, 2) analysed fingertip path, time-normalised
    theta0: np.ndarray  # its measured start posture
    duration: float  # its measured duration, s
    rest_theta: np.ndarray  # the rest posture the OCP started from
    planned_duration: float  # the OCP's duration, s
    matched: bool  # measured start and duration match the condition's within tolerance
    solves: int


def _analysed(sol: Any, subject: Subject) -> Any:
    from reachlab.analysis import analyse_landmarks

    t, theta = np.asarray(sol.t, dtype=float), np.asarray(sol.theta, dtype=float)
    n = round(float(t[-1]) * RATE_HZ) + 1
    s = np.linspace(0.0, float(t[-1]), n)
    th = np.column_stack([np.interp(s, t, theta[:, k]) for k in range(2)])
    rest = round(REST_S * RATE_HZ)
    th = np.vstack([np.repeat(th[:1], rest, 0), th, np.repeat(th[-1:], rest, 0)])
    zeros = np.zeros(len(th))
    planar = {
        "shoulder": (zeros, zeros),
        "elbow": elbow(subject, th[:, 0]),
        "finger": fingertip(subject, th[:, 0], th[:, 1]),
    }
    # in-plane x (forward) is lab Y, in-plane y (up) is lab Z
    landmarks = {
        role: SHOULDER_LAB_M + np.column_stack([zeros, px, py]) for role, (px, py) in planar.items()
    }
    analysis, _ = analyse_landmarks(landmarks, RATE_HZ, subject=subject, up="z")
    return analysis


def recorded_path(
    solve: Callable[[np.ndarray, float, Any], Any],
    subject: Subject,
    theta0: np.ndarray,
    duration: float,
    *,
    iterations: int = 4,
    tol_deg: float = 0.1,
    tol_s: float = 0.006,
) -> RecordedPath | None:
    """The noise-free recording of a mix in a condition measured at (``theta0``,
    ``duration``), or None when an OCP did not converge; ``solve(rest posture, duration,
    warm start)`` solves that mix's OCP.  A fixed-point iteration on the rest posture and
    planned duration matches the measured start and duration (to ``tol_deg`` / ``tol_s``;
    the analysis sees whole 10 ms frames)."""
    theta0 = np.asarray(theta0, dtype=float)

    def mismatch(r: RecordedPath) -> float:
        return float(
            np.degrees(np.max(np.abs(theta0 - r.theta0))) / tol_deg
            + abs(r.duration - duration) / tol_s
        )

    rest, planned = theta0.copy(), float(duration) / (1.0 - 2.0 * S5)
    best: RecordedPath | None = None
    warm = None
    solves = 0
    for _ in range(iterations):
        try:
            sol = solve(rest, planned, warm)
            solves += 1
            if not sol.converged and warm is not None:
                sol = solve(rest, planned, None)
                solves += 1
        except ParameterError:  # a planned duration the solver refuses: keep the best so far
            break
        if not sol.converged:
            break
        warm = sol
        a = _analysed(sol, subject)
        d_theta = theta0 - np.asarray(a.theta0, dtype=float)
        md = float(a.features.md)
        matched = bool(
            np.degrees(np.max(np.abs(d_theta))) <= tol_deg and abs(md - duration) <= tol_s
        )
        cand = RecordedPath(
            path=np.asarray(a.hand, dtype=float), theta0=np.asarray(a.theta0, dtype=float),
            duration=md, rest_theta=rest.copy(), planned_duration=planned, matched=matched,
            solves=solves,
        )  # fmt: skip

        if best is None or mismatch(cand) < mismatch(best):
            best = cand
        if matched:
            break
        rest = rest + d_theta
        # a mix whose slow ends the 5 % rule trims by most of the movement (a pure cost far
        # from the data, e.g. in vertex_gaps) would drive the planned duration off the solver's
        # range: no planned duration beyond MAX_STRETCH × the measured one (then unmatched)
        planned = min(planned * float(duration) / max(md, 1e-3), MAX_STRETCH * float(duration))
    if best is not None:
        best.solves = solves
    return best
