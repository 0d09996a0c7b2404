"""Multiple shooting of the OCP: explicit dynamics integrated by RK4 (``SUBSTEPS`` per stage),
one control μ per stage, variables ordered stage by stage [x0, u0, s0, x1, …, xN].

Beside reachlab.ocp.collocation, on the same graded grid (``mesh_fractions``) and the same
declared problem: the eight costs (and the user's terms) are integrated by the RK4 quadrature
of the same steps, the absolute work's |·| either smoothed or, exactly, with one slack per joint
and RK4 evaluation point (stage controls, rows s ≥ ±z).  Every row of stage k is its gap
``x_{k+1} − F(x_k, u_k)`` followed by its path rows; the start state and the terminal rest are
rows too (the start is a parameter after the LAYOUT ones), so one NLP serves IPOPT and FATROP
(whose barrier forbids fixed variables; ``fatrop_options`` gives its manual structure).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from reachlab import arm, costs
from reachlab.modes import Energy
from reachlab.ocp import problem as pb
from reachlab.ocp.collocation import mesh_fractions
from reachlab.ocp.terms import CostTerm, Point, explicit_point

# Two stages of one RK4 step per collocation interval (``nodes`` keeps its meaning: the
# resolution of the default 20 intervals): measured against collocation with 80 intervals, 20
# stages of two steps are 0.3-1.2 % off in cost (μ is one value per stage), 40 stages 0.02-0.13 %
# like collocation's own 20 intervals (bench/results/ocp_notes.md).
STAGES_PER_NODE = 2
SUBSTEPS = 1
_RK4 = np.array([1.0, 2.0, 2.0, 1.0]) / 6.0  # quadrature weights of the four evaluations
_REST = (2, 3, 6, 7)  # θ̇(T) = 0, τ̇(T) = 0
# μ is a state, linear on each stage (first-order hold), its rate v the stage control; μ's
# bounds then hold everywhere.  With μ constant per stage effort costs 0.6 % more than with
# collocation (40 stages); with μ linear but free at the nodes (two controls per stage) energy
# lands 0.5-9 % above collocation in 3 of 5 postures at 2-3x the iterations (ocp_notes.md).
NX = pb.N_STATES + pb.N_CONTROLS
X_SCALE = np.concatenate([pb.Q_SCALE, pb.U_SCALE])
V_SCALE = 1e5  # N·m/s³, the rate of μ


@dataclass
class Shooting:
    """The shooting NLP of one problem structure (target kind, stage count, energy mode)."""

    target: str
    nodes: int
    energy: str
    extra_terms: tuple[CostTerm, ...] = ()
    substeps: int = SUBSTEPS
    stages_per_node: int = STAGES_PER_NODE

    def __post_init__(self) -> None:
        self.stages = n = self.nodes * self.stages_per_node
        m = self.substeps
        lay = pb.LAYOUT
        self.manifold = pb.target_manifold(self.target)
        self.slacks = self.energy == Energy.EXACT
        self.n_slack = 2 * 4 * m if self.slacks else 0
        self.nu = pb.N_CONTROLS + self.n_slack
        p = ca.SX.sym("p", lay.size + pb.N_STATES)  # LAYOUT, then the scaled start state
        self.x_scale = X_SCALE
        self.p = p
        prm = arm.ArmParams(*ca.vertsplit(p[lay.arm]))
        duration, inv_scale, gain = p[lay.duration], p[lay.inv_scale], p[lay.gain]
        self.mesh = np.repeat(mesh_fractions(self.nodes) / self.stages_per_node,
                              self.stages_per_node)  # fmt: skip
        self.edges = np.concatenate([[0.0], np.cumsum(self.mesh)])
        self.edges[-1] = 1.0
        running = [t for t in self.extra_terms if t.at is None]
        self._running = running

        # one evaluation point of RK4: scaled rate and every integrand (explicit θ̈, θ⃛)
        x_s, v_s = ca.SX.sym("x", NX), ca.SX.sym("v", pb.N_CONTROLS)
        q, u = x_s[: pb.N_STATES] * pb.Q_SCALE, x_s[pb.N_STATES :] * pb.U_SCALE
        rate = ca.vertcat(costs.dynamics(prm, q, u), v_s * V_SCALE)
        reg = pb.CONTROL_REGULARISER * ca.sumsqr(u / 1000.0) / (duration * inv_scale)
        pt = explicit_point(prm, q, u)
        mode = Energy.EXACT if self.slacks else self.energy
        terms = [
            ca.SX(0) if self.slacks and c.activation == "abs" else c.value(pt, mode, gain)
            for c in costs.COSTS
        ]
        (power,) = (c for c in costs.COSTS if c.activation == "abs")
        outs = [
            rate / X_SCALE,
            ca.vertcat(*terms),
            ca.vertcat(*(c.value(pt, Energy.EXACT) for c in costs.COSTS)),
            ca.vertcat(*(c.value(pt, Energy.SMOOTH) for c in costs.COSTS)),
            ca.vertcat(ca.SX(0), *(t.value(pt) for t in running)),
            power.residual(pt) / pb.POWER_SCALE,
            reg,
        ]
        point_fn = ca.Function("rk4_point", [x_s, v_s, p], outs)
        self.rate_fn = ca.Function("rate", [x_s, v_s, p], [outs[0]])
        # the Lagrangian L(q, u) the certificate reads: the objective's integrand (exact |·|
        # where slacks realise it), unnormalised, with the regulariser and the running terms
        lagr = ca.dot(p[lay.weights], outs[2] if self.slacks else outs[1]) + reg
        lagr += sum((t.weight * t.value(pt) for t in running), ca.SX(0))
        self.lagrangian_fn = ca.Function("lagr_point", [x_s, v_s, p], [rate, lagr]).map(n)

        # one stage: m RK4 steps of h = T · mesh_k / m, integrands by the same quadrature
        x0, uu = ca.SX.sym("x0", NX), ca.SX.sym("uu", self.nu)
        h = ca.SX.sym("h")
        u_ctl, s = uu[: pb.N_CONTROLS], uu[pb.N_CONTROLS :]
        acc = [ca.SX.zeros(costs.N_COSTS) for _ in range(3)] + [ca.SX.zeros(len(running) + 1)]
        acc.append(ca.SX(0))
        rows, sl_cost = [], ca.SX(0)
        x, e = x0, 0
        for _ in range(m):
            ks, xe = [], x
            for i, c in enumerate((0.0, 0.5, 0.5, 1.0)):
                xe = x if i == 0 else x + c * h * ks[-1]
                f, t_obj, t_ex, t_sm, t_run, z, t_reg = point_fn(xe, u_ctl, p)
                ks.append(f)
                wq = _RK4[i] * h
                acc = [a + wq * v for a, v in zip(acc, (t_obj, t_ex, t_sm, t_run, t_reg),
                                                  strict=True)]  # fmt: skip
                if self.slacks:
                    se = s[2 * e : 2 * e + 2]
                    rows.append(ca.vertcat(se - z, se + z))
                    sl_cost += wq * ca.sum1(se) * pb.POWER_SCALE
                    e += 1
            x = x + h * sum(_RK4[i] * ks[i] for i in range(4))
        obj_terms = acc[0]
        if self.slacks:
            obj_terms[costs.ENERGY] = sl_cost
        self.stage_fn = ca.Function(
            "stage",
            [x0, uu, h, p],
            [x, obj_terms, acc[4], acc[1], acc[2], acc[3],
             ca.vertcat(*rows) if rows else ca.SX(0, 1)],
        )  # fmt: skip

        # decision variables, stage-wise
        xs = [ca.SX.sym(f"X{k}", NX) for k in range(n + 1)]
        us = [ca.SX.sym(f"U{k}", self.nu) for k in range(n)]
        self.w = ca.vertcat(*[v for k in range(n) for v in (xs[k], us[k])], xs[n])
        self.n_w = self.w.numel()
        base = np.arange(n + 1)[:, None] * (NX + self.nu)
        self._rows_x = base + np.arange(NX)[None, :]  # (N+1, 10): q, then μ
        self._rows_u = base[:n] + NX + np.arange(pb.N_CONTROLS)[None, :]  # (N, 2): μ̇
        self._rows_s = base[:n] + NX + pb.N_CONTROLS + np.arange(self.n_slack)[None, :]

        g, lbg, ubg, ng = [], [], [], []
        self.g_gap = np.zeros((n, NX), dtype=int)
        obj_terms = ca.SX.zeros(costs.N_COSTS)
        obj_reg = 0
        c_exact, c_smooth, run_vals = 0, 0, ca.SX.zeros(len(running) + 1)
        goff = 0

        def add(rows: ca.SX, lo: float, hi: float) -> np.ndarray:
            nonlocal goff
            g.append(rows)
            lbg.append(np.full(rows.numel(), lo))
            ubg.append(np.full(rows.numel(), hi))
            goff += rows.numel()
            return np.arange(goff - rows.numel(), goff)

        for k in range(n):
            xn, tk, rk, ek, sk, run, srow = self.stage_fn(
                xs[k], us[k], duration * self.mesh[k] / m, p
            )
            self.g_gap[k] = add(xs[k + 1] - xn, 0.0, 0.0)
            path = 0
            if k == 0:
                self.g_start = add(xs[0][: pb.N_STATES] - p[lay.size :], 0.0, 0.0)
                path += pb.N_STATES
            if self.slacks:
                path += add(srow, 0.0, np.inf).size
            ng.append(path)
            obj_terms += tk
            obj_reg += rk
            c_exact, c_smooth, run_vals = c_exact + ek, c_smooth + sk, run_vals + run
        x_end = xs[n][: pb.N_STATES] * pb.Q_SCALE
        self.g_term = add(self.manifold.rows(prm, x_end, p[lay.target]) / self.manifold.row_scale,
                          0.0, 0.0)  # fmt: skip
        self.g_rest = add(xs[n][list(_REST)], 0.0, 0.0)
        ng.append(self.g_term.size + self.g_rest.size)
        self._ng = ng
        # point terms: the state at t = at · T, integrated within its stage from x_k with u_k
        point_values = []
        for t in self.extra_terms:
            if t.at is None:
                continue
            k = int(np.clip(np.searchsorted(self.edges, t.at, side="right") - 1, 0, n - 1))
            x_at = _rk4(self.rate_fn, xs[k], us[k][: pb.N_CONTROLS], p,
                        (t.at - self.edges[k]) * duration / m, m)  # fmt: skip
            point_values.append(t.value(Point(q=x_at[: pb.N_STATES] * pb.Q_SCALE, prm=prm)))
        obj_extra = sum((t.weight * v for t, v in zip(running, ca.vertsplit(run_vals)[1:],
                                                      strict=True)), ca.SX(0))  # fmt: skip
        pts = iter(point_values)
        vals, it_run = [], iter(ca.vertsplit(run_vals)[1:])
        for t in self.extra_terms:
            v = next(it_run) if t.at is None else next(pts)
            vals.append(v)
            if t.at is not None:
                obj_extra += t.weight * v
        self.extra_values_fn = ca.Function("extra_terms", [self.w, p], [ca.vertcat(0, *vals)])
        self.g = ca.vertcat(*g)
        self.n_g = goff
        self.lbg, self.ubg = np.concatenate(lbg), np.concatenate(ubg)
        self._obj_terms, self._obj_reg, self._obj_extra = obj_terms, obj_reg, obj_extra
        self._weights, self._inv_scale = p[lay.weights], inv_scale
        self.costs_fn = ca.Function("costs", [self.w, p], [c_exact, c_smooth])
        q_s = ca.SX.sym("q", pb.N_STATES)
        self.manifold_fn = ca.Function(
            "manifold", [q_s, p],
            [ca.mtimes(ca.jacobian(pb.manifold(self.manifold, prm, q_s * pb.Q_SCALE,
                                               p[lay.target]), q_s), np.diag(1 / pb.Q_SCALE))],
        )  # fmt: skip
        self._rate_map = self.rate_fn.map(n + 1)  # θ̈ at the nodes, for sample()

    # --- the NLP ---------------------------------------------------------------------------

    def objective(self, active: np.ndarray) -> ca.SX:
        """The NLP objective with only the ``active`` costs (the others' weights must be 0)."""
        obj = self._obj_reg if self.extra_terms == () else self._obj_reg + self._obj_extra
        for i in np.flatnonzero(active):
            obj = obj + self._weights[i] * self._obj_terms[i]
        return obj * self._inv_scale

    def nlp(self, active: np.ndarray) -> dict[str, ca.SX]:
        f, g = ca.vertsplit(
            ca.cse(ca.vertcat(self.objective(active), self.g)), [0, 1, 1 + self.n_g]
        )
        return {"x": self.w, "p": self.p, "f": f, "g": g}

    def fatrop_options(self) -> dict:
        """FATROP's manual structure: per stage nx, nu and the path rows after its gap."""
        n = self.stages
        return {
            "structure_detection": "manual",
            "N": n,
            "nx": [NX] * (n + 1),
            "nu": [self.nu] * n + [0],
            "ng": list(self._ng),
            "equality": (self.lbg == self.ubg).tolist(),
        }

    def nlp_parameters(self, p: np.ndarray, x_start: np.ndarray) -> np.ndarray:
        return np.concatenate([p, x_start / pb.Q_SCALE])

    def bounds(self, x_start: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Scaled variable bounds (the start and the end's rest are rows, not bounds)."""
        if getattr(self, "_bounds", None) is None:
            lbx, ubx = np.full(self.n_w, -np.inf), np.full(self.n_w, np.inf)
            lo, hi = (
                np.concatenate([pb.Q_LOWER, pb.U_LOWER]),
                np.concatenate([pb.Q_UPPER, pb.U_UPPER]),
            )
            lbx[self._rows_x], ubx[self._rows_x] = lo / X_SCALE, hi / X_SCALE
            lbx[self._rows_s] = 0.0
            self._bounds = (lbx, ubx)
        return self._bounds[0].copy(), self._bounds[1].copy()

    # --- unpacking ---------------------------------------------------------------------------

    def node_times(self, duration: float) -> np.ndarray:
        return duration * self.edges

    def states(self, w: np.ndarray) -> np.ndarray:
        """Unscaled states q at the nodes, (N+1, 8)."""
        return w[self._rows_x[:, : pb.N_STATES]] * pb.Q_SCALE

    def controls(self, w: np.ndarray) -> np.ndarray:
        """Unscaled μ at the nodes, (N+1, 2) (linear in between)."""
        return w[self._rows_x[:, pb.N_STATES :]] * pb.U_SCALE

    def slack_values(self, w: np.ndarray) -> np.ndarray | None:
        return w[self._rows_s] * pb.POWER_SCALE if self.slacks else None

    def _locate(self, duration: float, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s = np.clip(np.asarray(t, dtype=float) / duration, 0.0, 1.0)
        k = np.clip(np.searchsorted(self.edges, s, side="right") - 1, 0, self.stages - 1)
        h = self.mesh[k] * duration
        return k, (s - self.edges[k]) * duration, h

    def angles(self, w: np.ndarray, duration: float, t: np.ndarray) -> np.ndarray:
        """θ(t) (len(t), 2, ...) by the cubic Hermite interpolant of the nodes' θ and θ̇;
        linear in w, which may carry trailing columns."""
        k, dt, h = self._locate(duration, t)
        sc = X_SCALE.reshape((-1,) + (1,) * (w.ndim - 1))
        xn = w[self._rows_x] * sc[None]  # (N+1, 10, ...)
        return _hermite(xn[k, 0:2], xn[k, 2:4], xn[k + 1, 0:2], xn[k + 1, 2:4], dt, h)

    def sample(
        self, w: np.ndarray, duration: float, t: np.ndarray, p: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """States and μ at ``t``: θ and θ̇ cubic Hermite (θ̈ at the nodes from the dynamics at
        the NLP parameters ``p``; without them θ̇ is linear), τ, τ̇ and μ exact."""
        k, dt, h = self._locate(duration, t)
        xn, un = self.states(w), self.controls(w)
        q = np.zeros((len(k), pb.N_STATES))
        q[:, 0:2] = _hermite(xn[k, 0:2], xn[k, 2:4], xn[k + 1, 0:2], xn[k + 1, 2:4], dt, h)
        if p is None:
            s = (dt / h)[:, None]
            q[:, 2:4] = (1 - s) * xn[k, 2:4] + s * xn[k + 1, 2:4]
        else:
            rate = np.asarray(self._rate_map(w[self._rows_x].T, 0.0, p)).T
            acc = rate[:, 2:4] * pb.Q_SCALE[2:4]
            q[:, 2:4] = _hermite(xn[k, 2:4], acc[k], xn[k + 1, 2:4], acc[k + 1], dt, h)
        d, slope = dt[:, None], (un[k + 1] - un[k]) / h[:, None]
        u = un[k] + slope * d
        q[:, 6:8] = xn[k, 6:8] + un[k] * d + slope * d**2 / 2
        q[:, 4:6] = xn[k, 4:6] + xn[k, 6:8] * d + un[k] * d**2 / 2 + slope * d**3 / 6
        return q, u

    def pack_guess(self, q_nodes: np.ndarray, mu_nodes: np.ndarray, duration: float
                   ) -> np.ndarray:  # fmt: skip
        """Scaled decision vector from node states (N+1, 8) and μ (N+1, 2); its rates from
        the nodes, slacks from the joint powers of the stage's end states."""
        w = np.zeros(self.n_w)
        w[self._rows_x] = np.hstack([q_nodes, mu_nodes]) / X_SCALE
        w[self._rows_u] = np.diff(mu_nodes, axis=0) / (self.mesh[:, None] * duration) / V_SCALE
        if self.slacks:
            z = np.abs(q_nodes[:, 2:4] * q_nodes[:, 4:6])
            zmax = np.maximum(z[:-1], z[1:]) + 1e-3  # (N, 2)
            w[self._rows_s] = np.tile(zmax, (1, self.n_slack // 2)) / pb.POWER_SCALE
        return w

    def guess(self, subject, theta0, duration: float, theta_end) -> np.ndarray:
        """The default guess (problem.guess_trajectory) at the nodes."""
        t = self.node_times(duration)
        q, u = pb.guess_trajectory(subject, theta0, theta_end, duration, t)
        return self.pack_guess(q, u, duration)


def _rk4(rate: ca.Function, x: ca.SX, u: ca.SX, p: ca.SX, h: ca.SX, m: int) -> ca.SX:
    for _ in range(m):
        k1 = rate(x, u, p)
        k2 = rate(x + h / 2 * k1, u, p)
        k3 = rate(x + h / 2 * k2, u, p)
        k4 = rate(x + h * k3, u, p)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def _hermite(y0, d0, y1, d1, dt: np.ndarray, h: np.ndarray):
    """Cubic Hermite on [0, h] at dt (the leading axis of every array)."""
    s = (dt / h).reshape((-1,) + (1,) * (np.ndim(y0) - 1))
    hh = h.reshape(s.shape)
    h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
    h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
    return h00 * y0 + h10 * hh * d0 + h01 * y1 + h11 * hh * d1


def transfer(
    src: Shooting, dst: Shooting, w: np.ndarray, lam_x: np.ndarray, lam_g: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Primal and dual values of one energy mode mapped onto the other (same grid): states,
    controls and the gap, start and terminal rows are copied, slacks from the powers."""
    if src.nodes != dst.nodes or src.target != dst.target:
        raise ValueError("transfer needs the same grid and target")
    w2 = dst.pack_guess(src.states(w), src.controls(w), 1.0)
    w2[dst._rows_u] = w[src._rows_u]  # the rates as they are (pack_guess's need T)
    lx2 = np.zeros(dst.n_w)
    lx2[dst._rows_x], lx2[dst._rows_u] = lam_x[src._rows_x], lam_x[src._rows_u]
    lg2 = np.zeros(dst.n_g)
    for rows in ("g_gap", "g_start", "g_term", "g_rest"):
        lg2[getattr(dst, rows)] = lam_g[getattr(src, rows)]
    return w2, lx2, lg2
