"""The design criterion and the choice of conditions: A-optimality on the contributions at the
reference conditions, worst over the rivals (``reachlab.design``).  NumPy only."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from reachlab.design.model import RIDGE, SEPARATION_DEG, Candidate, Noise
from reachlab.errors import ParameterError


@dataclass
class Hypothesis:
    """One rival taken as the truth: its weights, which are free, and per candidate its
    per-trial information and costs."""

    name: str
    alpha: np.ndarray
    fixed: int
    free: list[int]
    info: dict[str, np.ndarray] = field(default_factory=dict)
    costs: dict[str, np.ndarray] = field(default_factory=dict)
    reference: list[str] = field(default_factory=list)  # where the contributions are taken
    noise: Noise = field(default_factory=Noise)


def share_gradient(h: Hypothesis, names: Sequence[str], searched: Sequence[int]) -> np.ndarray:
    """d(mean contribution of each searched cost over ``names``)/d α_free, (n_searched, n_free),
    the costs held at their values."""
    g = np.zeros((len(searched), len(h.free)))
    for c in names:
        cost = h.costs[c]
        total = float(np.dot(h.alpha, cost))
        for r, i in enumerate(searched):
            for col, m in enumerate(h.free):
                own = cost[i] / total if i == m else 0.0
                g[r, col] += own - h.alpha[i] * cost[i] * cost[m] / total**2
    return g / len(names)


def share_covariance(
    h: Hypothesis, allocation: Mapping[str, int], searched: Sequence[int]
) -> np.ndarray:
    """Delta-method covariance of the searched costs' mean contributions at the hypothesis'
    reference conditions (else at the design's own) for a design (condition name → trials)."""
    names = [c for c, n in allocation.items() if n > 0]
    f = sum(h.noise.trials_worth(n) * h.info[c] for c, n in allocation.items() if n > 0)
    p = len(h.free)
    f = np.asarray(f, dtype=float) + RIDGE * max(float(np.trace(f)) / p, 1e-300) * np.eye(p)
    g = share_gradient(h, h.reference or names, searched)
    return g @ np.linalg.solve(f, g.T)


def criterion(
    hyps: Sequence[Hypothesis], allocation: Mapping[str, int], searched: Sequence[int]
) -> float:
    """The design's worst (over hypotheses) sum of the contributions' variances."""
    worst = 0.0
    for h in hyps:
        if any(c not in h.info for c, n in allocation.items() if n > 0):
            return math.inf  # a hypothesis whose OCP failed there: that design is not assessable
        worst = max(worst, float(np.trace(share_covariance(h, allocation, searched))))
    return worst


def _separated(cands: Mapping[str, Candidate], chosen: Sequence[str], new: str) -> bool:
    t = np.degrees(cands[new].theta0)
    return all(np.linalg.norm(np.degrees(cands[c].theta0) - t) >= SEPARATION_DEG for c in chosen)


def choose(
    hyps: Sequence[Hypothesis],
    cands: Mapping[str, Candidate],
    searched: Sequence[int],
    budget: int,
    n_conditions: int,
    min_trials: int,
) -> dict[str, int]:
    """Greedy forward selection of ``n_conditions`` starts with equal trials, one exchange pass,
    then the budget's allocation trial by trial (module docstring)."""
    usable = [c for c in cands if all(c in h.info for h in hyps)]
    if len(usable) < n_conditions:
        raise ParameterError(
            f"only {len(usable)} candidate(s) converged for every rival; {n_conditions} needed"
        )

    def equal(names: Sequence[str]) -> float:
        return criterion(hyps, {c: max(1, budget // len(names)) for c in names}, searched)

    chosen: list[str] = []
    while len(chosen) < n_conditions:
        options = [c for c in usable if c not in chosen and _separated(cands, chosen, c)]
        if not options:
            break
        chosen.append(min(options, key=lambda c: equal([*chosen, c])))
    best = equal(chosen)
    for k in range(len(chosen)):  # one exchange pass
        for c in usable:
            if c in chosen:
                continue
            trial = [*chosen[:k], c, *chosen[k + 1 :]]
            if not _separated(cands, [x for x in trial if x != c], c):
                continue
            value = equal(trial)
            if value < best:
                best, chosen = value, trial
    alloc = {c: min_trials for c in chosen}
    for _ in range(budget - min_trials * len(chosen)):
        step = min(chosen, key=lambda c: criterion(hyps, {**alloc, c: alloc[c] + 1}, searched))
        alloc[step] += 1
    return alloc
