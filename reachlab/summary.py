"""Per subject and condition: the mean path, variable error and consistency index of a
condition's analysed trials, and Δpaths between two paths."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from reachlab.analysis import TrialAnalysis
from reachlab.errors import ParameterError
from reachlab.features import area_between_paths
from reachlab.jsonsafe import json_safe


@dataclass
class ConditionSummary:
    n_trials: int
    mean_path: np.ndarray  # (n_samples, 2)
    mean_features: dict[str, float | None]
    sd_features: dict[str, float | None]
    variable_error: float  # RMS distance of the end points from their mean, m
    end_height_sd: float  # m
    consistency_index: float | None  # end-height sd / length of the reachable bar

    def to_dict(self) -> dict[str, Any]:
        return json_safe(self.__dict__)


def summarise_condition(
    trials: Sequence[TrialAnalysis], arm_length: float | None = None, bar_fraction: float = 0.85
) -> ConditionSummary:
    """Mean path, variable error and consistency index CI of the trials of one condition.

    CI = sd of the end height / length of the reachable part of the bar, 2 L √(1 − 0.85²);
    L defaults to the mean arm length of the trials.
    """
    if not trials:
        raise ParameterError("no trials to summarise")
    shapes = {tr.hand.shape for tr in trials}
    if len(shapes) != 1:
        raise ParameterError(f"trials have different numbers of samples: {sorted(shapes)}")
    paths = np.stack([tr.hand for tr in trials])
    ends = paths[:, -1, :]
    ve = float(np.sqrt(((ends - ends.mean(axis=0)) ** 2).sum(axis=1).mean()))
    sd_y = float(ends[:, 1].std(ddof=1)) if len(trials) > 1 else 0.0
    L = arm_length if arm_length is not None else float(np.mean([tr.arm_length for tr in trials]))
    reach = 2 * L * math.sqrt(1 - bar_fraction**2)
    names = [k for k, v in trials[0].features.to_dict().items()]
    mean_f: dict[str, float | None] = {}
    sd_f: dict[str, float | None] = {}
    for name in names:
        vals = [tr.features.to_dict()[name] for tr in trials]
        if any(v is None for v in vals):
            mean_f[name] = sd_f[name] = None
            continue
        arr = np.asarray(vals, dtype=float)
        mean_f[name] = float(arr.mean())
        sd_f[name] = float(arr.std(ddof=1)) if len(arr) > 1 else 0.0
    return ConditionSummary(
        n_trials=len(trials),
        mean_path=paths.mean(axis=0),
        mean_features=mean_f,
        sd_features=sd_f,
        variable_error=ve,
        end_height_sd=sd_y,
        consistency_index=sd_y / reach if reach > 0 else None,
    )


def delta_paths(a: TrialAnalysis | np.ndarray, b: TrialAnalysis | np.ndarray) -> float:
    """Δpaths: the exact area (m²) between two planar paths (trials or (N, 2) arrays)."""
    pa = a.hand if isinstance(a, TrialAnalysis) else np.asarray(a, dtype=float)
    pb = b.hand if isinstance(b, TrialAnalysis) else np.asarray(b, dtype=float)
    return area_between_paths(pa, pb)
