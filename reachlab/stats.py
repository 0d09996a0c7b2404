"""One-way ANOVA of the starting posture on a movement parameter, Scheffé post-hoc (§7).

scipy.stats.f_oneway gives the omnibus test; ``scheffe`` the pairwise comparisons (α = 0.05 in
the paper), from the textbook formula on scipy's F distribution.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import stats

from reachlab.errors import ParameterError


@dataclass
class AnovaResult:
    parameter: str
    groups: list[str]
    means: dict[str, float]
    sds: dict[str, float]
    n: dict[str, int]
    f: float
    p: float
    df_between: int
    df_within: int
    posthoc: dict[str, dict[str, float]]  # Scheffé p-values, symmetric, 1 on the diagonal
    alpha: float = 0.05

    @property
    def significant(self) -> bool:
        return self.p < self.alpha

    def different_pairs(self) -> list[tuple[str, str]]:
        """Pairs whose Scheffé p-value is below α."""
        g = self.groups
        return [
            (a, b) for i, a in enumerate(g) for b in g[i + 1 :] if self.posthoc[a][b] < self.alpha
        ]

    def to_dict(self) -> dict[str, Any]:
        return {
            "parameter": self.parameter,
            "groups": self.groups,
            "means": self.means,
            "sds": self.sds,
            "n": self.n,
            "f": self.f,
            "p": self.p,
            "df_between": self.df_between,
            "df_within": self.df_within,
            "alpha": self.alpha,
            "significant": self.significant,
            "posthoc_scheffe": self.posthoc,
            "different_pairs": [list(p) for p in self.different_pairs()],
        }


def posture_anova(
    values: Mapping[str, Sequence[float]], parameter: str = "", alpha: float = 0.05
) -> AnovaResult:
    """ANOVA of ``values`` = {posture: one value per subject (or trial)} and Scheffé post-hoc."""
    groups = [str(k) for k in values]
    data = {str(k): np.asarray(v, dtype=float) for k, v in values.items()}
    if len(groups) < 2:
        raise ParameterError("an ANOVA needs at least two postures")
    for g, v in data.items():
        if v.ndim != 1 or len(v) < 2:
            raise ParameterError(f"posture {g!r} needs at least two values, got {v.size}")
        if not np.isfinite(v).all():
            raise ParameterError(f"posture {g!r} has non-finite values")
    f, p = stats.f_oneway(*data.values())
    total = sum(len(v) for v in data.values())
    posthoc = scheffe(data)
    return AnovaResult(
        parameter=parameter,
        groups=groups,
        means={g: float(v.mean()) for g, v in data.items()},
        sds={g: float(v.std(ddof=1)) for g, v in data.items()},
        n={g: len(v) for g, v in data.items()},
        f=float(f),
        p=float(p),
        df_between=len(groups) - 1,
        df_within=total - len(groups),
        posthoc=posthoc,
        alpha=alpha,
    )


def scheffe(data: Mapping[str, np.ndarray]) -> dict[str, dict[str, float]]:
    """Scheffé's pairwise p-values {a: {b: p}} (1 on the diagonal): for groups a, b of k groups
    and N values, F = (m_a − m_b)² / (MS_within (1/n_a + 1/n_b) (k − 1)) on F(k − 1, N − k),
    MS_within the pooled within-group variance."""
    names = list(data)
    n = np.array([len(data[g]) for g in names], dtype=float)
    means = np.array([data[g].mean() for g in names])
    variances = np.array([data[g].var(ddof=1) for g in names])
    k, total = len(names), n.sum()
    ms_within = np.sum(variances * (n - 1.0)) / (total - k)
    out: dict[str, dict[str, float]] = {a: {a: 1.0} for a in names}
    for i, a in enumerate(names):
        for j in range(i + 1, k):
            with np.errstate(divide="ignore", invalid="ignore"):  # no spread: F = inf (p = 0)
                f = (means[i] - means[j]) ** 2 / (ms_within * (1 / n[i] + 1 / n[j]) * (k - 1.0))
            out[a][names[j]] = out[names[j]][a] = float(stats.f.sf(f, k - 1.0, total - k))
    return out


def posture_anova_from_trials(
    trials: Sequence[tuple[str, str, Any]], parameter: str, alpha: float = 0.05
) -> AnovaResult:
    """ANOVA across subjects from (subject, posture, TrialAnalysis) triples.

    Each subject contributes one value per posture, the mean of its trials' ``parameter``
    (a PathFeatures field, e.g. "md", "rp", "sipc"), as in the paper's analysis.
    """
    cells: dict[str, dict[str, list[float]]] = {}
    for subject, posture, trial in trials:
        value = getattr(trial.features, parameter, None)
        if value is None:
            if not hasattr(trial.features, parameter):
                raise ParameterError(f"unknown movement parameter {parameter!r}")
            continue
        cells.setdefault(str(posture), {}).setdefault(str(subject), []).append(float(value))
    values = {p: [float(np.mean(v)) for v in by.values()] for p, by in sorted(cells.items())}
    return posture_anova(values, parameter=parameter, alpha=alpha)
