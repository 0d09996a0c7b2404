"""Predictions measured like recordings: the IOC's forward model goes through the motion analysis.

A recording is trimmed at 5 % of its peak speed (``reachlab.analysis``): its start posture is
already moving and its duration is shorter than the movement's.  A prediction planned from rest
at the measured posture over the measured duration is therefore another movement.  Here each
predicted movement is padded with rest, sampled at the recordings' rate and sent through the same
``analyse_landmarks`` as every recording; its planned rest posture, duration (and, for a point
target, end point) are per-condition nuisance parameters found so that the *measured* prediction
starts where, lasts as long as (and ends where) the condition's recordings do.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from reachlab.arm import Subject, elbow, fingertip
from reachlab.errors import InputError, ParameterError
from reachlab.features import path_features

REST_S = 0.4  # still frames before and after, so that onset and offset are found
SHOULDER_LAB_M = np.array([0.25, 0.0, 1.25])  # any lab placement: the analysis is planar
S5 = 0.0593  # minimum jerk's time fraction below 5 % of peak speed at each end (first guess)
MAX_STRETCH = 2.0  # planned over measured duration at most (minimum jerk: 1.13)
# Matching tolerances (crossings are interpolated, so the match is continuous).  Tight, because
# the slack is a free parameter per condition that the outer search exploits: an energy mix's
# path moves 3-5 mm on average for 10 ms of planned duration, and at 2 ms / 0.05° pure energy
# fitted 94.5 % at a Φ1 1.9 mm *below* the generating mix's, 99.4 % at these
# (bench/results/calibration_notes.md, "Eleventh session").
TOL_DEG = 0.005
TOL_S = 0.0002
TOL_M = 0.00002
# The noise draws' crossings make the measured duration jump by fractions of a ms as the plan
# changes, so some targets are out of the iteration's reach: the closest attempt is kept, and
# reported as matched within 10x the tolerances (the 0.05° and 2 ms these were before).
MATCHED_FACTOR = 10.0
ROLES = ("shoulder", "elbow", "finger")
# A prediction is recorded NOISE_DRAWS times with the recordings' marker noise, the same draws
# for every mix (common random numbers: Φ stays a deterministic function of the weights), and
# the draws' measurements averaged, as a condition's recordings are.
NOISE_DRAWS = 16
NOISE_SEED = 20110929
# Below 0.1 mm the 10 Hz-filtered speed's noise is ~2 mm/s, a tenth of 5 % of a slow reach's
# peak: such a noise (or a generator's interpolation ripple) moves no crossing, so none is drawn.
NOISE_FLOOR_M = 1e-4


@dataclass(frozen=True)
class Measurement:
    """How a condition's recordings were processed (``reachlab.analysis.analyse_landmarks``),
    and the white noise on their shoulder, elbow and fingertip markers (m, per coordinate)."""

    rate: float = 100.0
    cutoff_hz: float = 10.0
    threshold: float = 0.05
    onset_rule: str = "paper"
    noise_m: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:  # from JSON, a list
        object.__setattr__(self, "noise_m", tuple(float(v) for v in self.noise_m))

    @classmethod
    def of_trials(cls, trials: Any) -> Measurement:
        """The processing of analysed trials (``TrialAnalysis``)."""
        return cls.of_settings(
            (t.rate, t.cutoff_hz, t.threshold, t.onset_rule, t.marker_noise_m) for t in trials
        )

    @classmethod
    def of_settings(cls, rows: Any) -> Measurement:
        """From (rate, cutoff, threshold, onset rule[, marker noise by role]) per trial: their
        median rate (the interpolated crossings make the analysis nearly rate-free), their
        shared settings and the median noise of each marker."""
        rows = list(rows)
        settings = {(float(r[1]), float(r[2]), str(r[3])) for r in rows}
        if len(settings) != 1:
            raise ParameterError("the trials of a condition were analysed with different settings")
        cutoff, threshold, rule = settings.pop()
        rate = float(np.median([r[0] for r in rows]))
        noises = [r[4] for r in rows if len(r) > 4 and r[4]]
        noise = tuple(
            float(np.median([n.get(role, 0.0) for n in noises])) if noises else 0.0
            for role in ROLES
        )
        return cls(rate=rate, cutoff_hz=cutoff, threshold=threshold, onset_rule=rule,
                   noise_m=noise)  # fmt: skip

    def to_dict(self) -> dict[str, Any]:
        return {
            "rate": self.rate,
            "cutoff_hz": self.cutoff_hz,
            "threshold": self.threshold,
            "onset_rule": self.onset_rule,
            "noise_m": list(self.noise_m),
        }


@dataclass
class Measured:
    """A planned movement as the motion analysis records it."""

    path: np.ndarray  # (200, 2) fingertip path, time-normalised over [onset, offset]
    theta: np.ndarray  # (200, 2) joint angles on the same times
    speed: np.ndarray  # (200,) fingertip speed on the same times, m/s
    theta0: np.ndarray  # measured start posture
    duration: float  # measured duration MD, s
    end: np.ndarray  # measured end point
    onset_s: float  # from the planned movement's start (negative: in the rest before)
    offset_s: float
    features: Any  # reachlab.features.PathFeatures of the measured path


@dataclass
class Nuisance:
    """What the planned movement of a condition needs for its measurement to match the data."""

    rest: np.ndarray  # rest posture the OCP starts from (rad)
    planned: float  # the OCP's duration (s)
    end_point: tuple[float, float] | None = None  # planned end point (point target)

    def to_dict(self) -> dict[str, Any]:
        return {
            "rest_theta": [float(v) for v in self.rest],
            "planned_duration": float(self.planned),
            "planned_end_point": None if self.end_point is None else list(self.end_point),
        }


@dataclass
class Matched:
    solution: Any
    measured: Measured
    nuisance: Nuisance
    matched: bool
    solves: int
    mismatch: dict[str, float] = field(default_factory=dict)


def measure(
    t: np.ndarray,
    theta: Callable[[np.ndarray], np.ndarray],
    subject: Subject,
    measurement: Measurement,
    bar_distance: float | None = None,
    *,
    draws: int = NOISE_DRAWS,
    noise_seed: Sequence[int] = (NOISE_SEED,),
) -> Measured:
    """The motion analysis of a planned movement lasting ``t`` seconds, whose joint angles at
    any times are ``theta(times)`` ((n, 2), rad): rest, sampling, the recordings' marker noise,
    filter, onset/offset, spline; with noise, the mean of ``draws`` measurements (one: a single
    recording, as ``reachlab.ioc.uncertainty.bias`` simulates them, each with its own seed)."""
    from reachlab.analysis import analyse_landmarks

    rate = measurement.rate
    n = int(np.floor(t * rate)) + 1
    s = np.arange(n) / rate
    th = np.asarray(theta(s), dtype=float)
    end_th = np.asarray(theta(np.array([t])), dtype=float)
    rest = round(REST_S * rate)
    th = np.vstack([np.repeat(th[:1], rest, 0), th, np.repeat(end_th, rest, 0)])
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
    sd = dict(zip(ROLES, measurement.noise_m, strict=True))
    noisy = max(sd.values()) >= NOISE_FLOOR_M
    draws = draws if noisy else 1
    out: list[Measured] = []
    for k in range(draws):
        # a stream per draw and marker, frames counted from the first: the same noise at the
        # same time whatever the planned duration (a stream's first n values do not depend on
        # how many are drawn)
        marked = {
            role: p
            + sd[role] * np.random.default_rng([*noise_seed, k, i]).normal(size=p.shape)
            if noisy else p
            for i, (role, p) in enumerate(landmarks.items())
        }  # fmt: skip
        try:
            a, _ = analyse_landmarks(
                marked, rate, subject=subject, up="z", cutoff_hz=measurement.cutoff_hz,
                threshold=measurement.threshold, onset_rule=measurement.onset_rule,
                bar_distance=bar_distance, estimate_noise=False,
            )  # fmt: skip
        except InputError:
            if not noisy:
                raise
            continue  # a draw whose noise hides the movement; the others say what it records
        hand = np.asarray(a.hand, dtype=float)
        one = Measured(
            path=hand, theta=np.asarray(a.theta, dtype=float),
            speed=np.asarray(a.speed, dtype=float), theta0=np.asarray(a.theta0, dtype=float),
            duration=float(a.features.md), end=hand[-1],
            onset_s=float(a.onset_s) - rest / rate, offset_s=float(a.offset_s) - rest / rate,
            features=a.features,
        )  # fmt: skip
        out.append(one)
    if len(out) * 2 < draws:
        raise InputError("<prediction>", "most noise draws of the prediction show no movement")
    if len(out) == 1:
        return out[0]
    path = np.mean([m.path for m in out], axis=0)
    mean_theta = np.mean([m.theta for m in out], axis=0)
    speed = np.mean([m.speed for m in out], axis=0)
    duration = float(np.mean([m.duration for m in out]))
    features = path_features(
        np.linspace(0.0, duration, len(path)), path, subject.L, theta=mean_theta, speed=speed,
        bar_x=bar_distance,
    )  # fmt: skip
    return Measured(
        path=path, theta=mean_theta, speed=speed,
        theta0=np.mean([m.theta0 for m in out], axis=0), duration=duration, end=path[-1],
        onset_s=float(np.mean([m.onset_s for m in out])),
        offset_s=float(np.mean([m.offset_s for m in out])), features=features,
    )  # fmt: skip


def first_guess(theta0: np.ndarray, duration: float, end: tuple[float, float] | None) -> Nuisance:
    return Nuisance(np.asarray(theta0, dtype=float).copy(), float(duration) / (1 - 2 * S5), end)


def match(
    solve: Callable[[Nuisance, Any], Any],
    measure_solution: Callable[[Any, Nuisance], Measured],
    theta0: np.ndarray,
    duration: float,
    end_point: tuple[float, float] | None = None,
    *,
    start: Nuisance | None = None,
    warm: Any = None,
    iterations: int = 8,
) -> Matched | None:
    """The planned movement whose measurement starts at ``theta0``, lasts ``duration`` (and ends
    at ``end_point``): a fixed-point iteration on the nuisance from ``start`` (a neighbour's, or
    the first guess).  ``solve(nuisance, warm)`` solves the OCP; ``measure_solution`` measures
    it.  None when no OCP converged; ``matched`` False when 10x the tolerances were not met (the
    closest attempt is returned)."""
    theta0 = np.asarray(theta0, dtype=float)
    nu = start if start is not None else first_guess(theta0, duration, end_point)
    nu = Nuisance(nu.rest.copy(), nu.planned, end_point if nu.end_point is None else nu.end_point)
    best: Matched | None = None
    best_score = np.inf
    solves = 0
    tried: list[tuple[float, float]] = []  # (planned, measured) durations
    for _ in range(iterations):
        try:
            sol = solve(nu, warm)
            solves += 1
            if not sol.converged and warm is not None:
                sol = solve(nu, None)
                solves += 1
        except ParameterError:  # a rest posture or duration the solver refuses
            break
        if not sol.converged:
            break
        warm = sol
        try:
            m = measure_solution(sol, nu)
        except (InputError, ParameterError):  # unmeasurable (e.g. no movement found)
            break
        d_theta = theta0 - m.theta0
        d_end = None if end_point is None else np.asarray(end_point) - m.end
        mismatch = {
            "start_deg": float(np.degrees(np.max(np.abs(d_theta)))),
            "duration_s": float(abs(m.duration - duration)),
            "end_m": 0.0 if d_end is None else float(np.linalg.norm(d_end)),
        }
        score = (
            mismatch["start_deg"] / TOL_DEG
            + mismatch["duration_s"] / TOL_S
            + mismatch["end_m"] / TOL_M
        )
        ok = _within(mismatch, 1.0)
        if score < best_score:
            best_score = score
            best = Matched(sol, m, nu, _within(mismatch, MATCHED_FACTOR), solves, mismatch)
        if ok:
            break
        tried.append((nu.planned, m.duration))
        planned = _next_planned(tried, duration)
        if planned is None:
            break
        new_end = None
        if d_end is not None and nu.end_point is not None:
            new_end = (nu.end_point[0] + float(d_end[0]), nu.end_point[1] + float(d_end[1]))
        nu = Nuisance(nu.rest + d_theta, planned, new_end)
    if best is not None:
        best.solves = solves
    return best


def _within(mismatch: dict[str, float], factor: float) -> bool:
    return (
        mismatch["start_deg"] <= factor * TOL_DEG
        and mismatch["duration_s"] <= factor * TOL_S
        and mismatch["end_m"] <= factor * TOL_M
    )


def _next_planned(tried: list[tuple[float, float]], duration: float) -> float | None:
    """The next planned duration: a secant step on measured(planned) = ``duration`` through the
    last two tries (measured duration grows with the planned one), else a proportional one;
    within (duration, MAX_STRETCH × duration].  None when the bound is already tried."""
    (p1, m1) = tried[-1]
    step = p1 * duration / max(m1, 1e-3)
    if len(tried) >= 2:
        p0, m0 = tried[-2]
        if (m1 - m0) * (p1 - p0) > 0 and abs(m1 - m0) > 1e-6:
            step = p1 + (duration - m1) * (p1 - p0) / (m1 - m0)
    planned = float(np.clip(step, duration, MAX_STRETCH * duration))
    if planned == p1:
        return None
    return planned


def solve_measured(
    solve: Callable[..., Any],
    angles: Callable[[Any, float, np.ndarray], np.ndarray],
    subject: Subject,
    condition: Any,
    *,
    point_target: bool = False,
    start: Nuisance | None = None,
    warm: Any = None,
) -> Matched | None:
    """A mix's prediction for a condition, measured like its recordings
    (``condition.measurement``): ``solve(rest, planned duration, end point, warm)`` is the
    mix's OCP and ``angles(solution, planned duration, times)`` its joint angles at any times
    (``reachlab.ocp.angles_at``)."""
    end = condition.end_point if point_target else None

    def run(nu: Nuisance, warm_start: Any) -> Any:
        return solve(nu.rest, nu.planned, nu.end_point if point_target else None, warm_start)

    def meas(sol: Any, nu: Nuisance) -> Measured:
        return measure(
            nu.planned, lambda t: angles(sol, nu.planned, t), subject, condition.measurement
        )

    return match(run, meas, condition.theta0, condition.duration, end, start=start, warm=warm)


def prediction(
    solve: Callable[..., Any],
    angles: Callable[[Any, float, np.ndarray], np.ndarray],
    subject: Subject,
    condition: Any,
    *,
    point_target: bool = False,
    start: Nuisance | None = None,
    warm: Any = None,
) -> tuple[Any, np.ndarray, Matched | None]:
    """A mix's prediction for a condition and the path to compare with its recordings:
    (solution, time-normalised path, match).  Measured as the recordings are when the condition
    says how (``solve_measured``; a match that missed its tolerances is still the mix's closest
    measured prediction, ``Matched.matched`` says so), else planned from rest to rest.  A
    match with no converged OCP returns the cold unmeasured solve, marked not converged: its
    path was not measured like the recordings, so it is no prediction to score."""
    from reachlab.ioc.metrics import time_normalised

    end = condition.end_point if point_target else None
    if condition.measurement is None:
        sol = solve(condition.theta0, condition.duration, end, warm)
        return sol, time_normalised(sol.t, sol.hand), None
    m = solve_measured(
        solve, angles, subject, condition, point_target=point_target, start=start, warm=warm
    )
    if m is not None:
        m.solution.n_solves = m.solves
        return m.solution, m.measured.path, m
    sol = solve(condition.theta0, condition.duration, end, None)
    if sol.converged:
        sol.converged = False
        sol.status = f"no OCP of the measured match converged (unmeasured solve: {sol.status})"
    return sol, time_normalised(sol.t, sol.hand), None


def predict(
    solver: Any, weights: np.ndarray, subject: Subject, condition: Any,
    *,
    point_target: bool = False,
) -> tuple[Any, np.ndarray, Matched | None]:
    """``prediction`` with an ``OcpSolver`` and fixed weights."""
    from reachlab.ocp import angles_at

    return prediction(
        lambda rest, planned, e, warm: solver.solve(
            weights, subject, rest, planned, end_point=e, warm_start=warm
        ),
        lambda sol, planned, t: angles_at(solver, sol, planned, t),
        subject, condition, point_target=point_target,
    )  # fmt: skip
