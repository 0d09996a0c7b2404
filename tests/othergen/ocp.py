"""Direct multiple shooting of the reaching OCP (explicit RK4, piecewise-constant μ = τ̈).

A transcription deliberately unlike reachlab's (Radau collocation on a graded mesh): stages
graded towards both ends by a sine map (``stage_times``), RK4 substeps, Simpson quadrature of
the costs on each stage (start, middle, end: the middle is the end of the first of two
substeps), and the absolute work |P| = p⁺ + p⁻ exactly through positive/negative power slacks
at those same quadrature points.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import casadi as ca
import numpy as np

from .model import BOUNDS, COSTS, Arm, Symbols

# Variable scaling: the solver sees quantities of order one.
X_SCALE = np.array([1.0, 1.0, 10.0, 10.0, 10.0, 10.0, 100.0, 100.0])
U_SCALE = 1000.0
P_SCALE = 10.0  # joint power, W
GEODESIC_EPS = 1e-3  # sqrt(v + ε²) − ε; ε in sqrt(kg)·m/s: at most ε·T = 0.0008 below sqrt(v)


def stage_times(duration: float, stages: int, grading: float = 0.0) -> np.ndarray:
    """The stages' node times: s = k/N − g sin(2πk/N) / 2π, times T·s.  g = 0 is uniform; g → 1
    shrinks the end stages to (1 − g) T/N and widens the middle ones to (1 + g) T/N.  The rest
    conditions (θ̈ = θ⃛ = 0 at both ends) make boundary layers where μ sits at its bound for a few
    ms: 50 uniform stages put pure angle jerk's end point 4 mm from the refined plan."""
    s = np.arange(stages + 1) / stages
    return duration * (s - grading * np.sin(2 * np.pi * s) / (2 * np.pi))


@dataclass
class Plan:
    """One solved movement: nodes ``x`` (N+1, 8) at ``times`` and controls ``u`` (N, 2)."""

    mass: float
    height: float
    weights: dict[str, float]
    theta0: list[float]
    duration: float
    stages: int
    x: np.ndarray
    u: np.ndarray
    converged: bool
    status: str
    iterations: int
    seconds: float
    costs: dict[str, float] = field(default_factory=dict)
    contributions: dict[str, float] = field(default_factory=dict)
    slack_energy: float | None = None
    grading: float = 0.0  # of the mesh (``stage_times``)

    @property
    def times(self) -> np.ndarray:
        return stage_times(self.duration, self.stages, self.grading)

    @property
    def arm(self) -> Arm:
        return Arm(self.mass, self.height)

    def to_dict(self) -> dict[str, Any]:
        out = {k: v for k, v in self.__dict__.items() if k not in ("x", "u")}
        out["x"], out["u"] = self.x.tolist(), self.u.tolist()
        return out

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Plan:
        d = dict(d)
        d["x"], d["u"] = np.asarray(d["x"], dtype=float), np.asarray(d["u"], dtype=float)
        return cls(**d)

    def end_point(self) -> np.ndarray:
        return np.asarray(symbols_for(self.arm).tip(self.x[-1, :2])).ravel()


@lru_cache(maxsize=8)
def symbols_for(arm: Arm) -> Symbols:
    return Symbols(arm, GEODESIC_EPS)


def contributions(weights: dict[str, float], costs: dict[str, float]) -> dict[str, float]:
    terms = {k: weights.get(k, 0.0) * costs[k] for k in COSTS}
    total = sum(terms.values())
    return {k: (v / total if total > 0 else float("nan")) for k, v in terms.items()}


class Planner:
    """One NLP per (arm, stages, energy or not), re-solved with new weights, θ0 and T."""

    def __init__(
        self, arm: Arm, stages: int = 50, *, energy: bool, substeps: int = 2, grading: float = 0.0
    ) -> None:
        if substeps != 2:
            raise ValueError("Simpson's middle point is the end of the first of two substeps")
        self.arm, self.stages, self.energy, self.grading = arm, stages, energy, grading
        frac = np.diff(stage_times(1.0, stages, grading))  # stage lengths / T
        sym = symbols_for(arm)
        self.sym = sym
        n = stages
        opti = ca.Opti()
        xs = opti.variable(8, n + 1)
        us = opti.variable(2, n)
        w = opti.parameter(len(COSTS))
        norm = opti.parameter()
        th0 = opti.parameter(2)
        dur = opti.parameter()
        sx, su = ca.DM(X_SCALE), U_SCALE
        X = ca.diag(sx) @ xs  # physical units
        U = su * us
        integrals = {k: 0 for k in COSTS}
        if energy:
            pp = opti.variable(2, 3 * n)
            pm = opti.variable(2, 3 * n)
            opti.subject_to(ca.vec(pp) >= 0)
            opti.subject_to(ca.vec(pm) >= 0)
        for k in range(n):
            h = dur * frac[k]
            xk, uk = X[:, k], U[:, k]
            xm = sym.rk4(xk, uk, h / 2)
            xe = sym.rk4(xm, uk, h / 2)
            opti.subject_to((xe - X[:, k + 1]) / sx == 0)
            for name, fn in sym.smooth.items():
                integrals[name] += h / 6 * (fn(xk, uk) + 4 * fn(xm, uk) + fn(X[:, k + 1], uk))
            if energy:
                s = []
                for j, pt in enumerate((xk, xm, X[:, k + 1])):
                    c = 3 * k + j
                    opti.subject_to(sym.power(pt) / P_SCALE == pp[:, c] - pm[:, c])
                    s.append(P_SCALE * ca.sum1(pp[:, c] + pm[:, c]))
                integrals["energy"] += h / 6 * (s[0] + 4 * s[1] + s[2])
        objective = sum(
            w[i] * integrals[name] for i, name in enumerate(COSTS) if name != "energy" or energy
        )
        opti.minimize(norm * objective)
        # rest at θ0 (θ̇ = 0, τ = G, τ̇ = 0); rest on the bar at the end
        g0 = sym.gravity(th0)
        opti.subject_to(xs[:, 0] == ca.vertcat(th0, 0, 0, g0, 0, 0) / sx)
        xn = X[:, n]
        opti.subject_to((sym.tip(xn[0:2])[0] - arm.bar_x) == 0)
        opti.subject_to(xn[2:4] / 10 == 0)
        opti.subject_to((xn[4:6] - sym.gravity(xn[0:2])) / 10 == 0)
        opti.subject_to(xn[6:8] / 100 == 0)
        b = BOUNDS
        opti.subject_to(opti.bounded(b["theta1"][0], xs[0, :], b["theta1"][1]))
        opti.subject_to(opti.bounded(b["theta2"][0], xs[1, :], b["theta2"][1]))
        opti.subject_to(opti.bounded(-b["omega"] / 10, ca.vec(xs[2:4, :]), b["omega"] / 10))
        opti.subject_to(opti.bounded(-b["tau"] / 10, ca.vec(xs[4:6, :]), b["tau"] / 10))
        opti.subject_to(opti.bounded(-b["dtau"] / 100, ca.vec(xs[6:8, :]), b["dtau"] / 100))
        opti.subject_to(opti.bounded(-b["mu"] / su, ca.vec(us), b["mu"] / su))
        opti.solver(
            "ipopt",
            {"print_time": False},
            {
                "print_level": 0,
                "sb": "yes",
                "tol": 1e-8,
                "acceptable_tol": 1e-6,
                "max_iter": 3000,
                "max_wall_time": 120.0,
            },
        )
        self.opti, self.xs, self.us, self.w, self.norm, self.th0, self.dur = (
            opti,
            xs,
            us,
            w,
            norm,
            th0,
            dur,
        )
        if energy:
            self.pp, self.pm = pp, pm
        # every cost exactly (|P| by fabs) at a solution, for the report
        xv, uv, tv = ca.MX.sym("x", 8, n + 1), ca.MX.sym("u", 2, n), ca.MX.sym("T")
        vals = {k: 0 for k in COSTS}
        for k in range(n):
            hv = tv * frac[k]
            xk, uk = xv[:, k], uv[:, k]
            xm = sym.rk4(xk, uk, hv / 2)
            for name, fn in sym.smooth.items():
                vals[name] += hv / 6 * (fn(xk, uk) + 4 * fn(xm, uk) + fn(xv[:, k + 1], uk))
            vals["energy"] += (
                hv / 6 * (sym.abs_power(xk) + 4 * sym.abs_power(xm) + sym.abs_power(xv[:, k + 1]))
            )
        self.cost_values = ca.Function(
            "costs", [xv, uv, tv], [ca.vertcat(*[vals[k] for k in COSTS])]
        )

    def evaluate(self, x: np.ndarray, u: np.ndarray, duration: float) -> dict[str, float]:
        v = np.asarray(self.cost_values(x.T, u.T, duration)).ravel()
        return {k: float(v[i]) for i, k in enumerate(COSTS)}

    def solve(
        self,
        weights: dict[str, float],
        theta0: np.ndarray,
        duration: float,
        guess: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> Plan:
        unknown = set(weights) - set(COSTS)
        if unknown:
            raise ValueError(f"unknown cost(s) {sorted(unknown)}; costs: {', '.join(COSTS)}")
        if weights.get("energy", 0.0) > 0 and not self.energy:
            raise ValueError("this planner has no energy slacks")
        theta0 = np.asarray(theta0, dtype=float)
        x0, u0 = (
            guess
            if guess is not None
            else initial_guess(self.arm, theta0, duration, self.stages, self.grading)
        )
        wv = np.array([float(weights.get(k, 0.0)) for k in COSTS])
        ref = float(wv @ np.array(list(self.evaluate(x0, u0, duration).values())))
        opti = self.opti
        opti.set_value(self.w, wv)
        opti.set_value(self.norm, 1.0 / max(ref, 1e-12))
        opti.set_value(self.th0, theta0)
        opti.set_value(self.dur, duration)
        opti.set_initial(self.xs, (x0 / X_SCALE).T)
        opti.set_initial(self.us, (u0 / U_SCALE).T)
        if self.energy:
            p = power_points(self.sym, x0, u0, duration, self.grading) / P_SCALE
            opti.set_initial(self.pp, np.maximum(p, 0.0))
            opti.set_initial(self.pm, np.maximum(-p, 0.0))
        start = time.perf_counter()
        try:
            sol = opti.solve()
            converged = True
            xs, us = sol.value(self.xs), sol.value(self.us)
            slack = sol.value(self.pp) + sol.value(self.pm) if self.energy else None
        except RuntimeError:
            converged = False
            xs, us = opti.debug.value(self.xs), opti.debug.value(self.us)
            slack = opti.debug.value(self.pp) + opti.debug.value(self.pm) if self.energy else None
        stats = opti.stats()
        seconds = time.perf_counter() - start
        x = np.asarray(xs).T * X_SCALE
        u = np.asarray(us).reshape(2, -1).T * U_SCALE
        costs = self.evaluate(x, u, duration)
        slack_energy = None
        if slack is not None:
            s = P_SCALE * np.asarray(slack).sum(axis=0).reshape(-1, 3)
            h = np.diff(stage_times(duration, self.stages, self.grading))
            slack_energy = float((h / 6 * (s[:, 0] + 4 * s[:, 1] + s[:, 2])).sum())
        return Plan(
            mass=self.arm.mass,
            height=self.arm.height,
            weights={k: float(v) for k, v in weights.items() if v},
            theta0=theta0.tolist(),
            duration=float(duration),
            stages=self.stages,
            x=x,
            u=u,
            converged=converged and bool(stats.get("success", False)),
            status=str(stats.get("return_status", "")),
            iterations=int(stats.get("iter_count", -1)),
            seconds=seconds,
            costs=costs,
            contributions=contributions(weights, costs),
            slack_energy=slack_energy,
            grading=self.grading,
        )


def power_points(
    sym: Symbols, x: np.ndarray, u: np.ndarray, duration: float, grading: float = 0.0
) -> np.ndarray:
    """Joint powers (2, 3N) at each stage's start, middle and end (the slacks' points)."""
    n = len(u)
    h = np.diff(stage_times(duration, n, grading))
    out = np.zeros((2, 3 * n))
    for k in range(n):
        xm = sym.rk4(x[k], u[k], h[k] / 2)
        for j, pt in enumerate((x[k], xm, x[k + 1])):
            out[:, 3 * k + j] = np.asarray(sym.power(pt)).ravel()
    return out


def initial_guess(
    arm: Arm, theta0: np.ndarray, duration: float, stages: int, grading: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """A minimum-jerk joint-space path to the bar point at the start's height (clipped to the
    reachable part), with the torques of inverse dynamics; consistent enough to start IPOPT."""
    sym = symbols_for(arm)
    tip0 = np.asarray(sym.tip(theta0)).ravel()
    reach = arm.length * np.sqrt(1 - 0.85**2)
    thf = arm.inverse_kinematics(arm.bar_x, float(np.clip(tip0[1], -0.8 * reach, 0.8 * reach)))
    t = stage_times(duration, stages, grading)
    s = t / duration
    pos = 10 * s**3 - 15 * s**4 + 6 * s**5
    vel = (30 * s**2 - 60 * s**3 + 30 * s**4) / duration
    acc = (60 * s - 180 * s**2 + 120 * s**3) / duration**2
    d = thf - theta0
    th = theta0 + np.outer(pos, d)
    om = np.outer(vel, d)
    al = np.outer(acc, d)
    tau = np.zeros_like(th)
    for i in range(len(t)):
        x = np.concatenate([th[i], om[i], np.zeros(4)])
        mm = np.asarray(ca.DM(arm.mass_matrix(ca.DM(th[i])))).reshape(2, 2)
        # τ = M θ̈ + (C θ̇ + G + F θ̇), the bracket being −M·acc(x with τ = 0)
        bias = -mm @ np.asarray(sym.acc(x)).ravel()
        tau[i] = mm @ al[i] + bias
    dtau = np.gradient(tau, t, axis=0)
    dtau[0] = dtau[-1] = 0.0
    mu = np.diff(dtau, axis=0) / np.diff(t)[:, None]
    x = np.hstack([th, om, tau, dtau])
    return x, mu


def sample(plan: Plan, times: np.ndarray) -> np.ndarray:
    """States (len(times), 8) at times in [0, T] (clipped): each from its stage's node,
    integrated with 16 RK4 steps under that stage's constant μ (all times in one call)."""
    times = np.clip(np.asarray(times, dtype=float), 0.0, plan.duration)
    nodes = plan.times
    k = np.clip(np.searchsorted(nodes, times, side="right") - 1, 0, plan.stages - 1)
    flow = symbols_for(plan.arm).flow.map(len(times))
    return np.asarray(flow(plan.x[k].T, plan.u[k].T, times - nodes[k])).T
