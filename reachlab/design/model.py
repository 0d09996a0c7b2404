"""The design's model of one condition: candidates, the noise of recorded paths, each rival's
optimal path and its information per trial (``reachlab.design``).  Science only: NumPy, SciPy,
shapely and ``reachlab``'s OCP; no web, queue or database imports."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from reachlab.arm import POSTURES, Subject, fingertip
from reachlab.costs import PAPER_RESCALING
from reachlab.errors import ParameterError

DEFAULT_NOISE_M = 0.002  # per coordinate, the marker noise a lab states (2 mm)
DEFAULT_CUTOFF_HZ = 10.0  # the motion analysis' low-pass (science.md §7)
SEPARATION_DEG = 25.0  # recommended starts this far apart (the grouping cuts at 20°)
RIDGE = 1e-9  # relative to the information's trace: keeps a single-condition F invertible
N_PATH = 200  # samples per path, as the IOC's


@dataclass(frozen=True)
class Candidate:
    """A condition a lab could record: a start posture (rad), a duration (s), the bar target
    (``end_point`` None) or a point."""

    name: str
    theta0: tuple[float, float]
    duration: float
    end_point: tuple[float, float] | None = None

    def to_dict(self, subject: Subject) -> dict[str, Any]:
        x, y = fingertip(subject, self.theta0[0], self.theta0[1])
        return {
            "name": self.name,
            "theta0_deg": [round(math.degrees(a), 3) for a in self.theta0],
            "duration_s": self.duration,
            "end_point": None if self.end_point is None else list(self.end_point),
            "start_fingertip_m": [float(x), float(y)],
        }


def paper_candidates(durations: Mapping[str, float] | None = None) -> list[Candidate]:
    """The paper's five postures with Table 2's durations (or ``durations`` by name)."""
    return [
        Candidate(
            p.name,
            (float(p.theta[0]), float(p.theta[1])),
            float((durations or {}).get(p.name, p.duration)),
        )
        for p in POSTURES.values()
    ]


def workspace_grid(
    subject: Subject,
    *,
    shoulder_deg: Sequence[float] = (-150, -120, -90, -60, -30, 0, 30),
    elbow_deg: Sequence[float] = (15, 45, 75, 105, 135),
    durations: Sequence[float] = (0.72,),
    min_distance_m: float = 0.15,
    min_forward_m: float = 0.1,
) -> list[Candidate]:
    """Start postures on a grid over the arm's workspace, each with every duration: those whose
    fingertip is at least ``min_distance_m`` short of the bar (a reach, not a touch), at least
    ``min_forward_m`` in front of the shoulder (a hand behind the trunk is no posture a lab
    would ask for) and inside the joint bounds (Text S1 Eq. 3).  Named ``G<θ1>_<θ2>[_<ms>]``."""
    out = []
    for t1 in shoulder_deg:
        for t2 in elbow_deg:
            if not (-180 <= t1 <= 180 and 0 <= t2 <= 180):
                raise ParameterError(f"start ({t1}°, {t2}°) is outside the joint bounds")
            th = (math.radians(t1), math.radians(t2))
            x, _ = fingertip(subject, th[0], th[1])
            if x > subject.bar_x - min_distance_m or x < min_forward_m:
                continue
            for d in durations:
                if not 0.1 <= d <= 5.0:
                    raise ParameterError(f"duration {d} s is outside 0.1-5 s")
                suffix = "" if len(durations) == 1 else f"_{round(1000 * d)}"
                out.append(Candidate(f"G{t1:g}_{t2:g}{suffix}", th, float(d)))
    if not out:
        raise ParameterError("no start of the grid lies short of the bar")
    return out


@dataclass(frozen=True)
class Noise:
    """Noise of a recorded path about its condition's optimal one: ``sd_m`` per coordinate,
    ``samples`` effective independent samples per path (None: 2 · cutoff · duration),
    ``floor_m`` the model-error floor per sample that averaging trials does not remove."""

    sd_m: float = DEFAULT_NOISE_M
    samples: float | None = None
    cutoff_hz: float = DEFAULT_CUTOFF_HZ
    source: str = "stated: 2 mm per coordinate, 2·f_c·T independent samples"
    floor_m: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.sd_m) and self.sd_m > 0):
            raise ParameterError(f"noise sd {self.sd_m} m is not a positive number")
        if self.samples is not None and not (math.isfinite(self.samples) and self.samples >= 1):
            raise ParameterError(f"effective samples {self.samples} is not >= 1")
        if not (math.isfinite(self.floor_m) and self.floor_m >= 0):
            raise ParameterError(f"model-error floor {self.floor_m} m is not >= 0")

    def trials_worth(self, n: int) -> float:
        """How many noise-only trials n trials at one condition are worth: n σ² / (σ² + n b²)."""
        return n * self.sd_m**2 / (self.sd_m**2 + n * self.floor_m**2)

    def samples_for(self, duration: float) -> float:
        if self.samples is not None:
            return float(self.samples)
        return max(1.0, 2.0 * self.cutoff_hz * duration)

    @classmethod
    def from_conditions(cls, conditions: Sequence[Any]) -> Noise:
        """Measured from recordings (``reachlab.ioc.Condition``s, ≥ 2 trials in some): σ is the
        RMS orthogonal distance of each trial's path from its condition's mean path (× √(n/(n−1))
        per condition, the mean being estimated); K the participation ratio (Σλ)²/Σλ² of the
        residuals' pooled covariance over the path's normal components (at most the number of
        residual paths)."""
        import shapely

        resid, sq, dof = [], 0.0, 0
        for c in conditions:
            paths = [np.asarray(p, dtype=float) for p in c.paths]
            if len(paths) < 2:
                continue
            mean = np.mean(paths, axis=0)
            normal = _normals(mean)
            line = shapely.LineString(mean)
            for p in paths:
                d = shapely.distance(shapely.points(p), line)
                sq += float(np.sum(d**2))
                resid.append(np.einsum("ka,ka->k", p - mean, normal))
            dof += (len(paths) - 1) * len(mean)
        if dof == 0:
            raise ParameterError("measuring the noise needs a condition with at least 2 trials")
        sd = math.sqrt(sq / dof)
        r = np.array(resid)
        lam = np.linalg.eigvalsh(r.T @ r)
        k = float(lam.sum() ** 2 / max(float(np.sum(lam**2)), 1e-300))
        n = sum(len(c.paths) for c in conditions)
        return cls(
            sd_m=sd,
            samples=k,
            source=f"measured: residuals of {n} trials in {len(conditions)} conditions",
        )

    @classmethod
    def from_fit(cls, conditions: Sequence[Any], predicted: Mapping[str, np.ndarray]) -> Noise:
        """``from_conditions`` plus the model-error floor of a pilot fit: ``predicted`` holds
        each condition's prediction at the fitted weights (measured as its recordings, e.g.
        ``reachlab.ioc.measured.predict``); b² = mean over conditions of the squared RMS
        orthogonal distance of the mean path from the prediction, less σ²/n (≥ 0)."""
        import shapely

        base = cls.from_conditions(conditions)
        excess = []
        for c in conditions:
            if c.name not in predicted:
                continue
            mean = np.mean([np.asarray(p, dtype=float) for p in c.paths], axis=0)
            d = shapely.distance(shapely.points(mean), shapely.LineString(predicted[c.name]))
            excess.append(float(np.mean(d**2)) - base.sd_m**2 / len(c.paths))
        if not excess:
            raise ParameterError("the pilot fit predicts none of the conditions")
        floor = math.sqrt(max(0.0, float(np.mean(excess))))
        source = f"{base.source}; model-error floor from a fit of {len(excess)} conditions"
        return dataclasses.replace(base, floor_m=floor, source=source)

    def to_dict(self) -> dict[str, Any]:
        return {
            "sd_m": self.sd_m,
            "samples": self.samples,
            "cutoff_hz": self.cutoff_hz,
            "floor_m": self.floor_m,
            "source": self.source,
        }


def _normals(path: np.ndarray) -> np.ndarray:
    """Unit normals (n, 2) of a path from its tangent (central differences; at rest ends the
    neighbouring direction)."""
    tan = np.gradient(np.asarray(path, dtype=float), axis=0)
    norm_ = np.linalg.norm(tan, axis=1)
    good = norm_ > 1e-12 * max(float(norm_.max()), 1e-300)
    if not good.any():
        raise ParameterError("a path without movement has no normal")
    idx = np.flatnonzero(good)
    nearest = idx[np.clip(np.searchsorted(idx, np.arange(len(path))), 0, len(idx) - 1)]
    tan = tan[nearest] / norm_[nearest][:, None]
    return np.column_stack([-tan[:, 1], tan[:, 0]])


@dataclass
class Prediction:
    """One mix at one candidate: its optimal path, costs, and d(path normal)/d(free weights)."""

    converged: bool
    status: str
    path: np.ndarray  # (N_PATH, 2) time-normalised over [0, T]
    costs: np.ndarray  # (8,)
    normal_jacobian: np.ndarray | None  # (N_PATH, n_free): n_kᵀ dh_k/dα_free


def _floored(alpha: np.ndarray, searched: Sequence[int]) -> np.ndarray:
    """Zero searched weights raised to 1e-9 of the largest (scaled): the NLP instance with every
    searched cost active, as the IOC's inner solves (``InnerEvaluator._floored``)."""
    out = alpha.copy()
    r = PAPER_RESCALING.astype(float)
    top = float(np.max(alpha / r))
    for i in searched:
        if out[i] <= 0:
            out[i] = 1e-9 * r[i] * top
    return out


def predict(
    solver: Any,
    alpha: np.ndarray,
    subject: Subject,
    cand: Candidate,
    searched: Sequence[int],
    free: Sequence[int],
    *,
    sensitivity: bool = True,
    warm: Any = None,
) -> tuple[Prediction, Any]:
    """Solve the mix at the candidate and differentiate its path (``path_jacobian``)."""
    from reachlab.ocp import path_jacobian

    a = _floored(np.asarray(alpha, dtype=float), searched)
    theta0 = np.asarray(cand.theta0, dtype=float)
    sol = solver.solve(a, subject, theta0, cand.duration, end_point=cand.end_point, warm_start=warm)
    times = np.linspace(0.0, cand.duration, N_PATH)
    if not sol.converged:
        return Prediction(
            False,
            str(sol.status),
            np.full((N_PATH, 2), np.nan),
            np.asarray(sol.costs, dtype=float),
            None,
        ), None
    from reachlab.ocp import angles_at

    th = angles_at(solver, sol, cand.duration, times)
    path = np.column_stack(fingertip(subject, th[:, 0], th[:, 1]))
    jac = None
    if sensitivity:
        full = path_jacobian(
            solver, sol, subject, theta0, cand.duration, cand.end_point, times=times
        )
        jac = np.einsum("ka,kai->ki", _normals(path), full[:, :, list(free)])
    return Prediction(True, str(sol.status), path, np.asarray(sol.costs, dtype=float), jac), sol


def information(pred: Prediction, noise: Noise, duration: float) -> np.ndarray:
    """Fisher information of the free weights from one trial, (n_free, n_free)."""
    a = pred.normal_jacobian
    k = noise.samples_for(duration)
    return (k / len(a)) * (a.T @ a) / noise.sd_m**2


def rival_gap(path_a: np.ndarray, path_b: np.ndarray, noise: Noise, duration: float) -> dict:
    """How far apart two rivals' paths are: the RMS and largest orthogonal distance (m, the
    mean of both directions) and λ = (K/n) Σ d² / σ², the per-trial non-centrality."""
    import shapely

    d_ab = shapely.distance(shapely.points(path_a), shapely.LineString(path_b))
    d_ba = shapely.distance(shapely.points(path_b), shapely.LineString(path_a))
    sq = 0.5 * (np.mean(d_ab**2) + np.mean(d_ba**2))
    lam = noise.samples_for(duration) * sq / noise.sd_m**2
    return {
        "rms_m": float(math.sqrt(sq)),
        "max_m": float(max(d_ab.max(), d_ba.max())),
        "lambda_per_trial": float(lam),
        "sds_apart_per_trial": float(math.sqrt(lam)),
    }
