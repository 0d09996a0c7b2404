"""Direct collocation of the OCP on Legendre–Gauss–Radau (Radau IIA) points.

Why this transcription: the costs are smooth integrals of the state, the optimal trajectories
are smooth except for very short bang arcs of μ at the ends (Text S1 §2.2), and Radau collocation
of degree 3 is a stiffly accurate, order-5 (states) scheme, the same family GPOPS (the paper's
solver) used.  The last Radau point of an interval is its end, so the terminal state is a
collocation point: the terminal conditions and the costate there (for the transversality check)
come directly from the NLP.  With the default 20 intervals (60 collocation points) the fingertip
end point moves by well under 1 mm when the grid is doubled (tests/ocp/test_grid.py).

The NLP variables are the scaled states at the mesh points and at the interior collocation
points; at each collocation point the scaled control μ, the joint accelerations a = θ̈ and jerks
j = θ⃛ (implicit dynamics: tied to the state by the inverse dynamics and its time derivative, see
``problem.implicit_residuals``) and, for the exact absolute work, a slack ``s ≥ |θ̇i τi|`` per joint.
Implicit dynamics cut the Hessian of the Lagrangian from ~4e5 to ~7e4 instructions (all costs
active; ~1.8e4 for one cost) compared with θ⃛ = d/dt M⁻¹(…), at identical collocation equations.
All inputs that vary between solves are in the parameter vector (reachlab.ocp.problem.LAYOUT).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from reachlab import arm, costs
from reachlab.modes import Energy
from reachlab.ocp import problem as pb
from reachlab.ocp.terms import CostTerm, Point, explicit_point

DEGREE = 3
# Mesh grading: interval boundaries at t/T = (1 − β) s + β (1 − cos π s) / 2, s uniform: the
# optimal μ has short bang arcs at both ends (θ⃛ = 0 there, |μ| ≤ 5000).  End-point change
# N = 20 -> 40 (mean participant, 5 postures): uniform mesh up to 4.2 mm (angle jerk); β = 0.5 up
# to 1.9 mm; β = 1 (end intervals ~0.6 % of T) ≤ 0.42 mm for every model except minimum torque
# (≤ 1.8 mm, it rides the velocity bounds) and absolute work (≤ 3.2 mm).
MESH_GRADING = 1.0


def mesh_fractions(n: int, grading: float = MESH_GRADING) -> np.ndarray:
    """Interval lengths as fractions of T, (n,), summing to 1."""
    s = np.linspace(0.0, 1.0, n + 1)
    edges = (1 - grading) * s + grading * (1 - np.cos(np.pi * s)) / 2
    return np.diff(edges)


def _radau_matrices(d: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Roots (with 0), derivative matrix C[r, j], continuity D[r], quadrature B[j], indexed by
    the d + 1 points of an interval (column/entry 0, the interval's start, is not a
    collocation point: C[:, 0] and B[0] are zero), from ``casadi.collocation_coeff``."""
    roots = ca.collocation_points(d, "radau")
    c_cc, d_cc, b_cc = (np.asarray(m, dtype=float) for m in ca.collocation_coeff(roots))
    c = np.zeros((d + 1, d + 1))
    c[:, 1:] = c_cc  # c[r, j] = L_r'(tau_j): the derivative at collocation point j
    return np.array([0.0, *roots]), c, d_cc.ravel(), np.array([0.0, *b_cc.ravel()])


def lagrange_basis(roots: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Values (len(x), len(roots)) of the Lagrange polynomials on ``roots`` at ``x``."""
    out = np.ones((len(x), len(roots)))
    for r in range(len(roots)):
        for s in range(len(roots)):
            if s != r:
                out[:, r] *= (x - roots[s]) / (roots[r] - roots[s])
    return out


@dataclass
class Transcription:
    """The NLP of one problem structure (target kind, interval count, energy mode)."""

    target: str
    nodes: int
    energy: str
    extra_terms: tuple[CostTerm, ...] = ()  # user-declared terms (reachlab.ocp.terms)
    w: ca.SX = field(init=False)
    p: ca.SX = field(init=False)

    def __post_init__(self) -> None:
        n, d = self.nodes, DEGREE
        self.manifold = pb.target_manifold(self.target)
        self.tau, self.C, self.D, self.B = _radau_matrices(d)
        self.slacks = self.energy == Energy.EXACT
        # the one |·|-activated cost, the absolute work: two slacks per collocation point
        (power,) = (c for c in costs.COSTS if c.activation == "abs")
        lay = pb.LAYOUT
        p = ca.SX.sym("p", lay.size)
        self.p = p
        weights = p[lay.weights]
        prm = arm.ArmParams(*ca.vertsplit(p[lay.arm]))
        duration = p[lay.duration]
        point = p[lay.target]
        inv_scale = p[lay.inv_scale]
        self.mesh = mesh_fractions(n)
        self.edges = np.concatenate([[0.0], np.cumsum(self.mesh)])
        self.edges[-1] = 1.0

        # One collocation point as an SX function.  Implicit dynamics: θ̈ and θ⃛ are NLP variables
        # (a, j) tied to the state by the inverse dynamics r = M a + C θ̇ + G + F θ̇ − τ = 0 and
        # its time derivative ṙ = 0.  These residuals are polynomial-trigonometric without M⁻¹,
        # so the Hessian of the Lagrangian is several times cheaper than with θ⃛ = d/dt M⁻¹(…),
        # and the jerk/acceleration costs become plain squares of variables.
        q_s, u_s = ca.SX.sym("q", pb.N_STATES), ca.SX.sym("u", pb.N_CONTROLS)
        a_s, j_s = ca.SX.sym("a", 2), ca.SX.sym("j", 2)
        q = q_s * pb.Q_SCALE
        u = u_s * pb.U_SCALE
        acc = a_s * pb.A_SCALE
        jrk = j_s * pb.J_SCALE
        f_s = ca.vertcat(q[2], q[3], acc, q[6], q[7], u) / pb.Q_SCALE
        resid = pb.implicit_residuals(prm, q, acc, jrk) / pb.RESIDUAL_SCALE
        gain = p[lay.gain]
        here = Point(q=q, prm=prm, u=u, accel=acc, jerk=jrk)
        slack = ca.SX.sym("s", 2)
        # Each cost is residual + activation (reachlab.costs.COSTS); how an activation is
        # realised is this transcription's choice: the |·| of the absolute work either as the
        # energy mode's function ("smooth" tanh, "exact" kink) or, with power slacks, as Σ s
        # subject to s ≥ ±z (rows below).
        terms = [
            ca.sum1(slack) * pb.POWER_SCALE
            if self.slacks and c.activation == "abs"
            else c.value(here, self.energy, gain)
            for c in costs.COSTS
        ]
        terms_exact = [c.value(here, Energy.EXACT) for c in costs.COSTS]
        terms_smooth = [c.value(here, Energy.SMOOTH) for c in costs.COSTS]
        reg = pb.CONTROL_REGULARISER * ca.sumsqr(u / 1000.0) / (duration * inv_scale)
        running = [t for t in self.extra_terms if t.at is None]
        extra = sum((t.weight * t.value(here) for t in running), ca.SX(0))
        self.point_fn = ca.Function(
            "point",
            [q_s, u_s, a_s, j_s, slack, p],
            [
                f_s,
                ca.vertcat(*terms),
                reg,
                resid,
                ca.vertcat(*terms_exact),
                ca.vertcat(*terms_smooth),
                extra,
            ],
        )
        # Explicit forms, evaluated numerically only (certificate, initial guesses).
        terms_expl = costs.integrands(prm, q, u, Energy.EXACT if self.slacks else self.energy, gain)
        lagr = ca.dot(weights, ca.vertcat(*terms_expl)) + reg
        if running:  # the Hamiltonian check sees the user's running terms too
            pt = explicit_point(prm, q, u)
            lagr += sum(t.weight * t.value(pt) for t in running)
        f_expl = costs.dynamics(prm, q, u)
        self.lagrangian_fn = ca.Function("lagr_point", [q_s, u_s, ca.SX.sym("s", 2), p],
                                         [f_expl, lagr])  # fmt: skip
        self.lagrangian_map = self.lagrangian_fn.map(n * d)
        q_plain = ca.SX.sym("q", pb.N_STATES)
        prm_sym = ca.SX.sym("arm", arm.N_ARM_PARAMS)
        prm_plain = arm.ArmParams(*ca.vertsplit(prm_sym))
        f_plain = costs.dynamics(prm_plain, q_plain, ca.SX.zeros(2))
        self.aj_fn = ca.Function(
            "accel_jerk",
            [q_plain, prm_sym],
            [f_plain[2:4], ca.jtimes(f_plain[2:4], q_plain, f_plain)],
        )

        # Decision variables.
        xs = [ca.SX.sym(f"X{k}", pb.N_STATES) for k in range(n + 1)]
        zs = [[ca.SX.sym(f"Z{k}_{j}", pb.N_STATES) for j in range(1, d)] for k in range(n)]
        us = [[ca.SX.sym(f"U{k}_{j}", pb.N_CONTROLS) for j in range(d)] for k in range(n)]
        acs = [[ca.SX.sym(f"A{k}_{j}", 2) for j in range(d)] for k in range(n)]
        jks = [[ca.SX.sym(f"J{k}_{j}", 2) for j in range(d)] for k in range(n)]
        ss = (
            [[ca.SX.sym(f"S{k}_{j}", 2) for j in range(d)] for k in range(n)]
            if self.slacks
            else None
        )
        blocks: list[ca.SX] = []
        self._index: dict[tuple, np.ndarray] = {}
        offset = 0

        def add(key: tuple, sym: ca.SX) -> None:
            nonlocal offset
            blocks.append(sym)
            self._index[key] = np.arange(offset, offset + sym.numel())
            offset += sym.numel()

        for k in range(n):
            add(("X", k), xs[k])
            for j in range(d - 1):
                add(("Z", k, j + 1), zs[k][j])
            for j in range(d):
                add(("U", k, j + 1), us[k][j])
                add(("A", k, j + 1), acs[k][j])
                add(("J", k, j + 1), jks[k][j])
                if ss is not None:
                    add(("S", k, j + 1), ss[k][j])
        add(("X", n), xs[n])
        self.w = ca.vertcat(*blocks)
        self.n_w = offset
        # Index arrays of whole variable families, so that packing and unpacking a solution
        # is one fancy-indexing operation instead of a Python loop over 4N+1 dict look-ups.
        ix = self._index
        self._rows_q = np.array(
            [ix[("X", k) if j == 0 else ("Z", k, j)] for k in range(n) for j in range(d)]
            + [ix[("X", n)]]
        )  # (3N+1, 8), node_times order
        fam = {
            kind: np.array([[ix[(kind, k, j)] for j in range(1, d + 1)] for k in range(n)])
            for kind in ("U", "A", "J", *(("S",) if self.slacks else ()))
        }  # (N, d, 2) each
        self._rows_u, self._rows_a, self._rows_j = fam["U"], fam["A"], fam["J"]
        self._rows_s = fam.get("S")
        # rows of q_nodes (node_times order) that are collocation points, (N d,)
        self._coll_rows = np.array([k * d + j for k in range(n) for j in range(1, d + 1)])

        g: list[ca.SX] = []
        self.g_coll = np.zeros((n, d, pb.N_STATES), dtype=int)
        self.g_alg = np.zeros((n, d, 4), dtype=int)
        ineq_rows: list[int] = []
        goff = 0
        obj_terms = ca.SX.zeros(costs.N_COSTS)
        obj_reg = 0
        obj_extra = 0
        run_values = ca.SX.zeros(len(running))
        cost_exact = 0
        cost_smooth = 0
        interval_pts = []
        for k in range(n):
            h = duration * self.mesh[k]
            pts = [xs[k], *zs[k], xs[k + 1]]
            interval_pts.append(pts)
            for j in range(1, d + 1):
                sl = ss[k][j - 1] if ss is not None else ca.SX.zeros(2)
                fj, tj, rj, res, ce, csm, ej = self.point_fn(
                    pts[j], us[k][j - 1], acs[k][j - 1], jks[k][j - 1], sl, p
                )
                xp = sum(self.C[r, j] * pts[r] for r in range(d + 1))
                g.append(xp / h - fj)
                self.g_coll[k, j - 1] = np.arange(goff, goff + pb.N_STATES)
                goff += pb.N_STATES
                g.append(res)
                self.g_alg[k, j - 1] = np.arange(goff, goff + 4)
                goff += 4
                obj_terms += self.B[j] * h * tj
                obj_reg += self.B[j] * h * rj
                if running:  # (no term: the NLP stays exactly the one of the eight costs)
                    obj_extra += self.B[j] * h * ej
                    # per-term integrals, for the report (not in the NLP)
                    pt_sym = Point(q=pts[j] * pb.Q_SCALE, prm=prm, u=us[k][j - 1] * pb.U_SCALE,
                                   accel=acs[k][j - 1] * pb.A_SCALE,
                                   jerk=jks[k][j - 1] * pb.J_SCALE)  # fmt: skip
                    run_values += self.B[j] * h * ca.vertcat(*(t.value(pt_sym) for t in running))
                cost_exact += self.B[j] * h * ce
                cost_smooth += self.B[j] * h * csm
                if ss is not None:
                    # s ≥ |z| as s - z ≥ 0 and s + z ≥ 0 (scaled by POWER_SCALE)
                    z = power.residual(Point(q=pts[j] * pb.Q_SCALE, prm=prm)) / pb.POWER_SCALE
                    g.append(ca.vertcat(sl - z, sl + z))
                    ineq_rows.extend(range(goff, goff + 4))
                    goff += 4
        # Point terms: the state at t = at · T from that interval's collocation polynomial
        # (linear in the NLP variables), so no extra variable and no change to the grid.
        point_values = []
        for t in self.extra_terms:
            if t.at is None:
                continue
            k = int(np.clip(np.searchsorted(self.edges, t.at, side="right") - 1, 0, n - 1))
            basis = lagrange_basis(self.tau, np.array([(t.at - self.edges[k]) / self.mesh[k]]))[0]
            q_at = sum(basis[r] * interval_pts[k][r] for r in range(d + 1)) * pb.Q_SCALE
            point_values.append(t.value(Point(q=q_at, prm=prm)))
            obj_extra += t.weight * point_values[-1]
        values = {}
        it_run, it_pt = iter(ca.vertsplit(run_values)), iter(point_values)
        for t in self.extra_terms:
            values[t.name] = next(it_run) if t.at is None else next(it_pt)
        self.extra_values_fn = ca.Function(
            "extra_terms", [self.w, p], [ca.vertcat(ca.SX(0), *values.values())]
        )
        self._obj_extra = obj_extra
        x_end = xs[n] * pb.Q_SCALE
        term = self.manifold.rows(prm, x_end, point)
        g.append(term / self.manifold.row_scale)
        self.g_term = np.arange(goff, goff + term.numel())
        goff += term.numel()
        self.g = ca.vertcat(*g)
        self.n_g = goff
        lbg = np.zeros(goff)
        ubg = np.zeros(goff)
        ubg[ineq_rows] = np.inf  # the slack rows: s − z ≥ 0, s + z ≥ 0
        self.lbg, self.ubg = lbg, ubg
        self._obj_terms, self._obj_reg, self._inv_scale = obj_terms, obj_reg, inv_scale
        self._weights = weights
        self.f = self.objective(np.ones(costs.N_COSTS, dtype=bool))
        self.costs_fn = ca.Function("costs", [self.w, p], [cost_exact, cost_smooth])
        self.manifold_fn = ca.Function(
            "manifold",
            [q_s, p],
            [
                ca.mtimes(
                    ca.jacobian(pb.manifold(self.manifold, prm, q, point), q_s),
                    np.diag(1 / pb.Q_SCALE),
                )
            ],
        )

    def objective(self, active: np.ndarray) -> ca.SX:
        """The NLP objective with only the ``active`` costs (the others' weights must be 0).

        Dropping inactive terms removes their second derivatives from the Hessian of the
        Lagrangian: the jerk costs make up most of its ~4e5 instructions.
        """
        obj = self._obj_reg if self.extra_terms == () else self._obj_reg + self._obj_extra
        for i in np.flatnonzero(active):
            obj = obj + self._weights[i] * self._obj_terms[i]
        return obj * self._inv_scale

    def nlp(self, active: np.ndarray) -> dict[str, ca.SX]:
        """The NLP dict for nlpsol, after common-subexpression elimination (~35 % fewer
        Hessian instructions)."""
        f, g = ca.vertsplit(
            ca.cse(ca.vertcat(self.objective(active), self.g)), [0, 1, 1 + self.n_g]
        )
        return {"x": self.w, "p": self.p, "f": f, "g": g}

    # --- index helpers -------------------------------------------------------------------

    def index(self, kind: str, k: int, j: int | None = None) -> np.ndarray:
        return self._index[(kind, k) if j is None else (kind, k, j)]

    def bounds(self, x_start: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Scaled variable bounds, with the start state fixed and the end at rest."""
        if getattr(self, "_bounds", None) is None:
            self._bounds = self._base_bounds()
        lbx, ubx = self._bounds[0].copy(), self._bounds[1].copy()
        i0 = self.index("X", 0)
        lbx[i0] = ubx[i0] = x_start / pb.Q_SCALE
        return lbx, ubx

    def _base_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        lbx = np.full(self.n_w, -np.inf)
        ubx = np.full(self.n_w, np.inf)
        n, d = self.nodes, DEGREE
        ql, qu = pb.Q_LOWER / pb.Q_SCALE, pb.Q_UPPER / pb.Q_SCALE
        ul, uu = pb.U_LOWER / pb.U_SCALE, pb.U_UPPER / pb.U_SCALE
        for k in range(n + 1):
            lbx[self.index("X", k)], ubx[self.index("X", k)] = ql, qu
        for k in range(n):
            for j in range(1, d):
                lbx[self.index("Z", k, j)], ubx[self.index("Z", k, j)] = ql, qu
            for j in range(1, d + 1):
                lbx[self.index("U", k, j)], ubx[self.index("U", k, j)] = ul, uu
                if self.slacks:
                    lbx[self.index("S", k, j)], ubx[self.index("S", k, j)] = 0.0, np.inf
        i_end = self.index("X", n)
        for c in (2, 3, 6, 7):  # θ̇(T) = 0, τ̇(T) = 0
            lbx[i_end[c]] = ubx[i_end[c]] = 0.0
        return lbx, ubx

    # --- unpacking -----------------------------------------------------------------------

    def node_times(self, duration: float) -> np.ndarray:
        """Times of all state points: mesh points and interior collocation points, (3N+1,)."""
        n, d = self.nodes, DEGREE
        t = [
            (self.edges[k] + self.tau[j] * self.mesh[k]) * duration
            for k in range(n)
            for j in range(d)
        ]
        return np.array([*t, duration])

    def collocation_times(self, duration: float) -> np.ndarray:
        """Times of the collocation points (where the controls live), (N, d)."""
        return duration * (self.edges[:-1, None] + self.tau[None, 1:] * self.mesh[:, None])

    def states(self, w: np.ndarray) -> np.ndarray:
        """Unscaled states at node_times order, (3N+1, 8)."""
        return w[self._rows_q] * pb.Q_SCALE

    def controls(self, w: np.ndarray) -> np.ndarray:
        """Unscaled controls at the collocation points, (N, d, 2)."""
        return w[self._rows_u] * pb.U_SCALE

    def slack_values(self, w: np.ndarray) -> np.ndarray | None:
        if not self.slacks:
            return None
        return w[self._rows_s] * pb.POWER_SCALE

    def sample(
        self, w: np.ndarray, duration: float, t: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """States (interpolated by each interval's collocation polynomial) and controls at ``t``."""
        n, d = self.nodes, DEGREE
        qn = self.states(w)
        un = self.controls(w)
        s = np.clip(np.asarray(t, dtype=float) / duration, 0.0, 1.0)
        k = np.clip(np.searchsorted(self.edges, s, side="right") - 1, 0, n - 1)
        loc = (s - self.edges[k]) / self.mesh[k]
        lq = lagrange_basis(self.tau, loc)
        rows = k[:, None] * d + np.arange(d + 1)[None, :]  # (len(t), d + 1) state rows
        q = np.einsum("tr,trs->ts", lq, qn[rows])
        # controls: linear between collocation points (a polynomial would overshoot the bounds
        # on the short bang arcs); held constant before the first one
        t_u = self.collocation_times(duration).ravel()
        flat = un.reshape(-1, pb.N_CONTROLS)
        u = np.column_stack([np.interp(t, t_u, flat[:, c]) for c in range(pb.N_CONTROLS)])
        return q, u

    def pack_guess(
        self, q_nodes: np.ndarray, u_nodes: np.ndarray, arm_params: np.ndarray
    ) -> np.ndarray:
        """Scaled decision vector from states (3N+1, 8) at node_times and controls (N, d, 2);
        θ̈ and θ⃛ from the forward dynamics of the subject's ``arm_params``."""
        n, d = self.nodes, DEGREE
        w = np.zeros(self.n_w)
        q_coll = q_nodes[self._coll_rows]
        if getattr(self, "_aj_map", None) is None:
            self._aj_map = self.aj_fn.map(n * d)
        acc, jrk = (np.asarray(v).T for v in self._aj_map(q_coll.T, arm_params))
        w[self._rows_q] = q_nodes / pb.Q_SCALE
        w[self._rows_u] = u_nodes / pb.U_SCALE
        w[self._rows_a] = acc.reshape(n, d, 2) / pb.A_SCALE
        w[self._rows_j] = jrk.reshape(n, d, 2) / pb.J_SCALE
        if self.slacks:
            z = q_coll[:, 2:4] * q_coll[:, 4:6]  # joint powers θ̇i τi
            w[self._rows_s] = (np.abs(z).reshape(n, d, 2) + 1e-3) / pb.POWER_SCALE
        return w


def transfer(
    src: Transcription, dst: Transcription, w: np.ndarray, lam_x: np.ndarray, lam_g: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Primal and dual values of one structure mapped onto another of the same grid
    (e.g. exact absolute work → smoothed): shared variables and rows are copied, slacks are
    initialised from the powers."""
    if src.nodes != dst.nodes or src.target != dst.target:
        raise ValueError("transfer needs the same grid and target")
    w2 = np.zeros(dst.n_w)
    lx2 = np.zeros(dst.n_w)
    for key, idx in dst._index.items():
        if key in src._index:
            w2[idx] = w[src._index[key]]
            lx2[idx] = lam_x[src._index[key]]
    lg2 = np.zeros(dst.n_g)
    lg2[dst.g_coll] = lam_g[src.g_coll]
    lg2[dst.g_alg] = lam_g[src.g_alg]
    if dst.slacks:
        for key, idx in dst._index.items():
            if key[0] == "S" and key not in src._index:
                k, j = key[1], key[2]
                z = costs.joint_powers(src.states(w)[k * DEGREE + j])
                w2[idx] = (np.abs(z) + 1e-3) / pb.POWER_SCALE
    lg2[dst.g_term] = lam_g[src.g_term]
    return w2, lx2, lg2
