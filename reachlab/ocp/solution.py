"""The solution of one OCP solve, built from the NLP values, and its serialisation (JSON-ready,
non-finite -> None).

``_w``, ``_lam_x``, ``_lam_g`` are the raw primal/dual NLP values, kept for warm starts of a
solver of the same ``_structure`` (reachlab.ocp.solver) and for the sensitivities.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from reachlab import arm, costs
from reachlab.features import PathFeatures, path_features
from reachlab.jsonsafe import json_safe
from reachlab.modes import Energy
from reachlab.ocp.certificate import certificate

N_SAMPLES = 201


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


def build_solution(solver, w, lam_x, lam_g, p, lbx, ubx, weights, subject, duration, converged,
                   status, iterations, elapsed, light: bool = False,
                   g_val: np.ndarray | None = None) -> OcpSolution:  # fmt: skip
    """The solution object of one solver run of ``solver`` (an OcpSolver) from its NLP values;
    ``light``: no certificate and no path features."""
    tr = solver.tr
    c_exact, c_smooth = (np.asarray(v).ravel() for v in tr.costs_fn(w, p))
    c = c_exact if solver.energy == Energy.EXACT else c_smooth
    total = float(np.dot(weights, c))
    contrib = weights * c / total if total > 0 else np.zeros_like(c)
    t = np.linspace(0.0, duration, N_SAMPLES)
    q, u = tr.sample(w, duration, t, p) if solver.shooting else tr.sample(w, duration, t)
    th, dth = q[:, 0:2], q[:, 2:4]
    hx, hy = arm.fingertip(subject, th[:, 0], th[:, 1])
    hand = np.column_stack([hx, hy])
    if light:
        feats, cert = None, {}
    else:
        # exact fingertip velocity J(θ) θ̇
        jac = arm.fingertip_jacobian(subject, th[:, 0], th[:, 1])
        vel = np.einsum("tij,tj->ti", jac, dth)
        feats = path_features(
            t,
            hand,
            subject.L,
            theta=th,
            speed=np.hypot(vel[:, 0], vel[:, 1]),
            bar_x=solver.manifold.bar_x(subject),
        )
        if g_val is None:
            g_val = np.asarray(solver._g_fn(w, p)).ravel()
        try:
            cert = certificate(tr, w, lam_g, p, g_val, lbx, ubx)
        except Exception as exc:  # a certificate must never kill a solve
            cert = {"error": str(exc)}
    cert["energy_c7_exact"] = float(c_exact[costs.ENERGY])
    cert["energy_c7_smoothed"] = float(c_smooth[costs.ENERGY])
    if solver.extra_terms:  # unweighted values of the user's terms; not part of ``cost``
        vals = np.asarray(tr.extra_values_fn(w, p)).ravel()[1:]
        cert["extra_terms"] = {
            t.name: float(v) for t, v in zip(solver.extra_terms, vals, strict=True)
        }
    return OcpSolution(
        converged=converged, status=status, iterations=iterations, solve_time_s=elapsed,
        weights=np.asarray(weights, dtype=float).copy(), cost=total, costs=c,
        contributions=contrib, t=t, theta=th, dtheta=dth, tau=q[:, 4:6], dtau=q[:, 6:8],
        mu=u, hand=hand, features=feats, certificate=cert, target=solver.target,
        energy=solver.energy, _w=w, _lam_x=lam_x, _lam_g=lam_g, _structure=solver.structure,
    )  # fmt: skip
