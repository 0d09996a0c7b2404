"""Experimental conditions: the measured trials that share a start posture (science.md §6)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from reachlab.arm import POSTURES
from reachlab.errors import ParameterError
from reachlab.ioc.measured import Measurement
from reachlab.ioc.metrics import N_SAMPLES


@dataclass
class Condition:
    """One condition of a subject: the measured trials that share a start posture, with their
    mean start posture θ0 (rad), mean duration (s) and fingertip paths.  The IOC fits to it
    (``run_ioc``) and the model comparison measures against it (``reachlab.compare``).

    ``paths`` are time-normalised (each (200, 2), metres, shoulder at the origin; others are
    brought onto 200 samples).  ``end_point`` is the end of the point-to-point variant of the
    task (used with the "point" target; ``run_ioc``'s "auto" picks it when every condition has
    one).  ``theta`` ((n_trials, 200, 2), rad) and ``speed`` ((n_trials, 200), m/s), the trials'
    joint angles and fingertip speeds on the same times, when known (Figs. 9 r² and 10).
    ``starts`` ((n_trials, 2), rad) and ``durations`` ((n_trials,), s), each trial's start
    posture and duration, when known: a bootstrap resample then moves the condition's mean
    start and duration (the planned movement's boundary conditions) with its trials.
    """

    name: str
    theta0: np.ndarray
    duration: float
    paths: list[np.ndarray] = field(default_factory=list)
    end_point: tuple[float, float] | None = None
    theta: np.ndarray | None = field(default=None, kw_only=True)
    speed: np.ndarray | None = field(default=None, kw_only=True)
    measurement: Measurement | None = field(default=None, kw_only=True)
    starts: np.ndarray | None = field(default=None, kw_only=True)
    durations: np.ndarray | None = field(default=None, kw_only=True)

    def __post_init__(self) -> None:
        self.theta0 = np.asarray(self.theta0, dtype=float).reshape(2)
        self.duration = float(self.duration)
        if not np.isfinite(self.duration) or self.duration <= 0:
            raise ParameterError(f"condition {self.name!r}: duration {self.duration} s is not > 0")
        if len(self.paths) == 0:
            raise ParameterError(f"condition {self.name!r} has no measured trial")
        paths = []
        for i, p in enumerate(self.paths):
            p = np.asarray(p, dtype=float)
            if p.ndim != 2 or p.shape[1] != 2 or len(p) < 3 or not np.isfinite(p).all():
                raise ParameterError(
                    f"condition {self.name!r}, trial {i}: a path is a finite (N, 2) array, "
                    f"got shape {p.shape}"
                )
            if len(p) != N_SAMPLES:  # bring every trial onto the common normalised times
                s = np.linspace(0, 1, len(p))
                grid = np.linspace(0, 1, N_SAMPLES)
                p = np.column_stack([np.interp(grid, s, p[:, k]) for k in range(2)])
            paths.append(p)
        self.paths = paths
        if self.end_point is not None:
            self.end_point = (float(self.end_point[0]), float(self.end_point[1]))
        if self.theta is not None:
            self.theta = np.asarray(self.theta, dtype=float)
        if self.speed is not None:
            self.speed = np.asarray(self.speed, dtype=float)
        for name, shape in (("starts", (len(paths), 2)), ("durations", (len(paths),))):
            value = getattr(self, name)
            if value is not None:
                value = np.asarray(value, dtype=float)
                if value.shape != shape or not np.isfinite(value).all():
                    raise ParameterError(
                        f"condition {self.name!r}: {name} must be finite, of shape {shape}"
                    )
                setattr(self, name, value)

    @property
    def mean_path(self) -> np.ndarray:
        """The trial-averaged path, (200, 2)."""
        return np.mean(self.paths, axis=0)


def nearest_posture(theta0: np.ndarray) -> str:
    """The Table-2 posture P1..P5 closest in joint angles to a measured start posture."""
    theta0 = np.asarray(theta0, dtype=float)
    names = list(POSTURES)
    d = [float(np.linalg.norm(_wrap(theta0 - POSTURES[n].theta))) for n in names]
    return names[int(np.argmin(d))]


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


# Grouping unlabelled trials by start posture.  Table 2's postures are >= 42° apart in joint
# angles (P2-P3); a subject's starts from one posture scatter by a few degrees.
CLUSTER_DEG = 20.0  # average linkage: groups merge while their mean pairwise distance is below
MATCH_DEG = 15.0  # a group whose mean start is this close to a Table-2 posture takes its name


def group_by_posture(
    theta0s: Sequence[np.ndarray] | np.ndarray,
    *,
    cluster_deg: float = CLUSTER_DEG,
    match_deg: float = MATCH_DEG,
) -> list[str]:
    """A condition label for each start posture θ0 (rad, (θ1, θ2)): trials that started alike
    share one.

    The rule (deterministic): agglomerative clustering of the starts in joint angles (degrees,
    Euclidean), average linkage, cut at ``cluster_deg`` (scipy ``fcluster``, criterion
    "distance").  A group whose mean start lies within ``match_deg`` of a posture of Table 2 is
    named after it (P1..P5; when two groups are near one posture the nearer takes it); the
    others are S1, S2, ... in the order of their first trial.
    """
    from scipy.cluster.hierarchy import fcluster, linkage

    x = np.degrees(np.asarray(theta0s, dtype=float).reshape(-1, 2))
    if not np.isfinite(x).all():
        raise ParameterError("a start posture is not finite")
    n = len(x)
    if n == 0:
        return []
    ids = np.ones(n, dtype=int) if n == 1 else fcluster(
        linkage(x, method="average"), t=cluster_deg, criterion="distance"
    )  # fmt: skip
    order = list(dict.fromkeys(ids.tolist()))  # groups in the order of their first trial
    means = {g: x[ids == g].mean(axis=0) for g in order}
    pairs = sorted(
        (float(np.linalg.norm(means[g] - np.degrees(p.theta))), k, name)
        for k, g in enumerate(order)
        for name, p in POSTURES.items()
    )
    names: dict[int, str] = {}
    for dist, k, posture in pairs:
        if dist <= match_deg and order[k] not in names and posture not in names.values():
            names[order[k]] = posture
    others = (g for g in order if g not in names)
    names.update({g: f"S{i + 1}" for i, g in enumerate(others)})
    return [names[g] for g in ids.tolist()]


def conditions_from_trials(
    trials: Sequence[Any], labels: Sequence[str], *, point_to_point: bool = False
) -> list[Condition]:
    """Group analysed trials (``reachlab.analysis.TrialAnalysis``) by condition label.

    The condition's start posture and duration are the trials' means; with ``point_to_point``
    its end point is the mean measured end point; its ``measurement`` is the trials' processing.
    Conditions keep the order of first appearance.
    """
    if len(trials) != len(labels):
        raise ParameterError(f"{len(trials)} trials but {len(labels)} condition labels")
    if not trials:
        raise ParameterError("no trials given")
    groups: dict[str, list[Any]] = {}
    for trial, label in zip(trials, labels, strict=True):
        groups.setdefault(str(label), []).append(trial)
    out = []
    for name, group in groups.items():
        paths = [np.asarray(tr.hand, dtype=float) for tr in group]
        starts = np.array([np.asarray(tr.theta0, dtype=float) for tr in group])
        durations = np.array([float(tr.features.md) for tr in group])
        end = np.mean([p[-1] for p in paths], axis=0) if point_to_point else None
        out.append(
            Condition(
                name=name,
                theta0=starts.mean(axis=0),
                duration=float(durations.mean()),
                paths=paths,
                end_point=None if end is None else (float(end[0]), float(end[1])),
                measurement=Measurement.of_trials(group),
                starts=starts,
                durations=durations,
            )
        )
    return out


def plan_alike(a: Sequence[Condition], b: Sequence[Condition]) -> bool:
    """Whether two lists of conditions plan the same movements: start posture, duration and
    end point alike, in order (then one's solutions are the other's)."""
    return len(a) == len(b) and all(
        np.array_equal(x.theta0, y.theta0)
        and x.duration == y.duration
        and x.end_point == y.end_point
        for x, y in zip(a, b, strict=True)
    )


def resample_conditions(conditions: Sequence[Condition], seed: int, index: int) -> list[Condition]:
    """Resample ``index`` of the trials of every condition (with replacement, same counts): the
    bootstrap's resample k of ``seed`` (``reachlab.ioc.uncertainty``), the same in any process.
    Where the condition knows its trials' starts and durations, its mean start and duration are
    those of the resampled trials, and a measured end point (the mean of the paths' ends) too:
    the planned movement's boundary conditions vary with the trials as the recordings do."""
    rng = np.random.default_rng([int(seed), int(index)])
    out = []
    for c in conditions:
        pick = rng.integers(0, len(c.paths), len(c.paths))
        paths = [c.paths[i] for i in pick]
        changes: dict[str, Any] = {"paths": paths}
        for name in ("theta", "speed", "starts", "durations"):
            value = getattr(c, name)
            if value is not None and len(value) == len(c.paths):
                changes[name] = value[pick]
        if c.starts is not None and c.durations is not None:
            changes["theta0"] = changes["starts"].mean(axis=0)
            changes["duration"] = float(changes["durations"].mean())
            if c.end_point is not None and np.allclose(
                c.end_point, np.mean([p[-1] for p in c.paths], axis=0), atol=1e-12
            ):
                end = np.mean([p[-1] for p in paths], axis=0)
                changes["end_point"] = (float(end[0]), float(end[1]))
        out.append(replace(c, **changes))
    return out
