"""The outcome of an inverse optimal control run, JSON-able through ``to_dict``."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


def _f(x: Any) -> float | None:
    x = float(x)
    return x if np.isfinite(x) else None


@dataclass
class IocResult:
    """Weights found, how well they reproduce each condition, and how the search went.

    ``status``: "converged" (the outer search met its tolerance, every condition's inner solve
    converged at the best weights), "not_converged" (stopped at the evaluation cap, a failed
    search step, or a condition failing at the best weights: the weights are the best seen, not
    an optimum), "failed" (no inner solve ever converged: no weights, Φ NaN) or "stopped"
    (``should_stop`` asked for it).  ``status_detail`` says why in words.
    """

    cost_names: tuple[str, ...]
    weights: np.ndarray  # (8,) raw α over all cost names (0 for costs not searched)
    phi: float
    status: str
    method: str
    metric: str
    n_solves: int
    wall_time_s: float
    outer_iterations: int
    status_detail: str = ""
    contributions: dict[str, np.ndarray] = field(default_factory=dict)  # condition -> (8,)
    fitted: dict[str, dict[str, Any]] = field(default_factory=dict)
    e_cart: dict[str, float] = field(default_factory=dict)
    e_curv: dict[str, float] = field(default_factory=dict)
    phi_conditions: dict[str, float] = field(default_factory=dict)
    history: list[dict[str, Any]] = field(default_factory=list)
    searched: tuple[str, ...] = ()
    fixed: str = ""
    rescaling: np.ndarray | None = None
    starts: list[dict[str, Any]] = field(default_factory=list)
    stability: dict[str, Any] = field(default_factory=dict)
    failed_solves: int = 0
    basin_checks: int = 0
    basin_jumps: int = 0
    notes: list[str] = field(default_factory=list)
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def converged(self) -> bool:
        return self.status == "converged"

    @property
    def weights_normalised(self) -> np.ndarray:
        total = float(np.sum(self.weights))
        return self.weights / total if total > 0 else self.weights.copy()

    @property
    def table3_error(self) -> float:
        """Paper Table 3: (1/n) Σ ½ (E_Cart + E_Curv) over the conditions, in metres."""
        if not self.e_cart:
            return float("nan")
        return float(np.mean([0.5 * (self.e_cart[c] + self.e_curv[c]) for c in self.e_cart]))

    @property
    def phi_lowest(self) -> float:
        """The lowest Φ the search saw: Φ itself, or the best mix's when the parsimony rule
        reported a pure cost instead (``reachlab.ioc.parsimony``); the reference of Φ excesses."""
        mix = (self.extra.get("parsimony") or {}).get("best_mix") or {}
        return min(self.phi, float(mix.get("phi", self.phi)))

    def mean_contributions(self) -> np.ndarray:
        if not self.contributions:
            return np.zeros(len(self.cost_names))
        return np.mean(list(self.contributions.values()), axis=0)

    def named(self, values: np.ndarray) -> dict[str, float | None]:
        return {n: _f(v) for n, v in zip(self.cost_names, values, strict=True)}

    def to_dict(self) -> dict[str, Any]:
        return {
            "method": self.method,
            "metric": self.metric,
            "status": self.status,
            "status_detail": self.status_detail,
            "converged": self.converged,
            "phi": _f(self.phi),
            "weights": self.named(self.weights),
            "weights_normalised": self.named(self.weights_normalised),
            "contributions": {c: self.named(v) for c, v in self.contributions.items()},
            "mean_contributions": self.named(self.mean_contributions()),
            "fitted": self.fitted,
            "e_cart": {c: _f(v) for c, v in self.e_cart.items()},
            "e_curv": {c: _f(v) for c, v in self.e_curv.items()},
            "phi_conditions": {c: _f(v) for c, v in self.phi_conditions.items()},
            "table3_error": _f(self.table3_error),
            "table3_error_cm": _f(100 * self.table3_error),
            "history": self.history,
            "n_solves": self.n_solves,
            "outer_iterations": self.outer_iterations,
            "wall_time_s": self.wall_time_s,
            "searched": list(self.searched),
            "fixed": self.fixed,
            "rescaling": None if self.rescaling is None else self.named(self.rescaling),
            "starts": self.starts,
            "stability": self.stability,
            "failed_solves": self.failed_solves,
            "basin_checks": self.basin_checks,
            "basin_jumps": self.basin_jumps,
            "notes": self.notes,
            **self.extra,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> IocResult:
        """Back from ``to_dict()`` (a stored result), enough to assess the fit again: weights,
        Φ, contributions, the fitted movements (their planned rest and duration: the bias
        check records them again), what was searched and fixed, the rescaling and the target."""
        names = tuple(d["weights"])

        def vec(named: dict[str, Any]) -> np.ndarray:
            return np.array([np.nan if named[n] is None else named[n] for n in names], float)

        phi = d.get("phi")
        return cls(
            cost_names=names,
            weights=vec(d["weights"]),
            phi=float("nan") if phi is None else float(phi),
            status=d["status"],
            method=d["method"],
            metric=d["metric"],
            n_solves=int(d.get("n_solves", 0)),
            wall_time_s=float(d.get("wall_time_s", 0.0)),
            outer_iterations=int(d.get("outer_iterations", 0)),
            status_detail=d.get("status_detail", ""),
            contributions={c: vec(v) for c, v in (d.get("contributions") or {}).items()},
            fitted=dict(d.get("fitted") or {}),
            searched=tuple(d.get("searched") or ()),
            fixed=d.get("fixed", ""),
            rescaling=None if d.get("rescaling") is None else vec(d["rescaling"]),
            extra={k: d[k] for k in ("target", "parsimony") if k in d},
        )
