"""Experimental conditions: the measured trials that share a start posture (science.md §6)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from reachlab.arm import POSTURES
from reachlab.errors import ParameterError
from reachlab.ioc.metrics import N_SAMPLES


@dataclass
class Condition:
    """One condition of a subject: start posture, duration and the measured fingertip paths.

    ``paths`` are time-normalised (each (200, 2), metres, shoulder at the origin).  With
    ``end_point`` the inner OCP is the point-to-point variant instead of the bar.
    """

    name: str
    theta0: np.ndarray
    duration: float
    paths: list[np.ndarray] = field(default_factory=list)
    end_point: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        self.theta0 = np.asarray(self.theta0, dtype=float).reshape(2)
        self.duration = float(self.duration)
        if not np.isfinite(self.duration) or self.duration <= 0:
            raise ParameterError(f"condition {self.name!r}: duration {self.duration} s is not > 0")
        if not self.paths:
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


def nearest_posture(theta0: np.ndarray) -> str:
    """The Table-2 posture P1..P5 closest in joint angles to a measured start posture."""
    theta0 = np.asarray(theta0, dtype=float)
    names = list(POSTURES)
    d = [float(np.linalg.norm(_wrap(theta0 - POSTURES[n].theta))) for n in names]
    return names[int(np.argmin(d))]


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def conditions_from_trials(
    trials: Sequence[Any], labels: Sequence[str], *, point_to_point: bool = False
) -> list[Condition]:
    """Group analysed trials (``reachlab.analysis.TrialAnalysis``) by condition label.

    The condition's start posture and duration are the trials' means; with ``point_to_point``
    its end point is the mean measured end point.  Conditions keep the order of first appearance.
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
        theta0 = np.mean([np.asarray(tr.theta0, dtype=float) for tr in group], axis=0)
        duration = float(np.mean([tr.features.md for tr in group]))
        end = np.mean([p[-1] for p in paths], axis=0) if point_to_point else None
        out.append(
            Condition(
                name=name,
                theta0=theta0,
                duration=duration,
                paths=paths,
                end_point=None if end is None else (float(end[0]), float(end[1])),
            )
        )
    return out
