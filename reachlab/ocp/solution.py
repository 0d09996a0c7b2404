"""The solution of one OCP solve and its serialisation (JSON-ready, non-finite -> None).

``_w``, ``_lam_x``, ``_lam_g`` are the raw primal/dual NLP values, kept for warm starts of a
solver of the same ``_structure`` (reachlab.ocp.solver) and for the sensitivities.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from reachlab import costs
from reachlab.features import PathFeatures
from reachlab.jsonsafe import json_safe


@dataclass
class OcpSolution:
    converged: bool
    status: str
    iterations: int
    solve_time_s: float
    weights: np.ndarray
    cost: float
    costs: np.ndarray
    contributions: np.ndarray
    t: np.ndarray
    theta: np.ndarray
    dtheta: np.ndarray
    tau: np.ndarray
    dtau: np.ndarray
    mu: np.ndarray
    hand: np.ndarray
    features: PathFeatures
    certificate: dict
    model: str | None = None
    posture: str | None = None
    target: str = "bar"
    energy: str = "smooth"
    # raw NLP data for warm starts (same structure only)
    _w: np.ndarray | None = field(default=None, repr=False)
    _lam_x: np.ndarray | None = field(default=None, repr=False)
    _lam_g: np.ndarray | None = field(default=None, repr=False)
    _structure: tuple | None = field(default=None, repr=False)

    @property
    def endpoint(self) -> tuple[float, float]:
        return float(self.hand[-1, 0]), float(self.hand[-1, 1])

    def to_dict(self) -> dict:
        f = self.features
        return {
            "model": self.model,
            "posture": self.posture,
            "target": self.target,
            "energy": self.energy,
            "converged": self.converged,
            "status": self.status,
            "solve_time_s": self.solve_time_s,
            "iterations": self.iterations,
            "cost": _num(self.cost),
            "weights": dict(zip(costs.COST_NAMES, map(_num, self.weights), strict=True)),
            "costs": dict(zip(costs.COST_NAMES, map(_num, self.costs), strict=True)),
            "contributions": dict(
                zip(costs.COST_NAMES, map(_num, self.contributions), strict=True)
            ),
            "rp": _num(f.rp),
            "mv_deg": _num(f.mv_deg),
            "sipc": _num(f.sipc),
            "joint_coupling_r2": _num(f.joint_coupling_r2),
            "endpoint": {"x": _num(self.hand[-1, 0]), "y": _num(self.hand[-1, 1])},
            "features": {k: _num(v) for k, v in f.to_dict().items()},
            "certificate": json_safe(self.certificate),
            "trajectory": {
                "t": _arr(self.t),
                "theta": _arr(self.theta),
                "dtheta": _arr(self.dtheta),
                "tau": _arr(self.tau),
                "dtau": _arr(self.dtau),
                "mu": _arr(self.mu),
                "hand": _arr(self.hand),
            },
        }


def _num(v: Any) -> float | None:
    return None if v is None else json_safe(float(v))


def _arr(a: np.ndarray) -> list:
    a = np.asarray(a, dtype=float)
    return np.where(np.isfinite(a), a, np.nan).round(10).tolist()
