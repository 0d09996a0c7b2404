"""Solving the OCP: one IPOPT instance per problem structure, re-used for every solve.

Solve strategy (deterministic):

1. Smooth costs (no absolute work): IPOPT from the default guess, a joint-space straight reach
   with a 7th-order profile to the bar point at the start's height (it satisfies the dynamics
   and both equilibria exactly), or from ``warm_start``; ``multistart = m`` adds m guesses
   ending at other bar heights and keeps the converged solution of least cost.
2. Costs with absolute work (energy, hybrid, any α7 > 0).  The paper's smoothed problem
   (tanh(10 z) z) is non-convex and IPOPT needs 200-1000 iterations on it from any start.  The
   exact problem with power slacks (s ≥ ±θ̇i τi, integrand Σ s) is much better conditioned, so:
   (a) seed: the minimum angle-acceleration solution of the same condition (joint-space
   straight, well inside the bounds) where the absolute work carries more than half of
   α · typical cost, otherwise the default guess (measured on the 5 postures: hybrid and 11
   mixes with energy shares 0.17-0.5, with and without hand jerk or torque, the same optima
   within 0.001 % and 25-35 % fewer iterations; pure energy from the default guess lands in
   other local optima, P3 and P5); (b) the exact problem from that start; (c) the smoothed
   problem warm-started (primal and dual) from the exact optimum, typically 10-40 iterations.
   The result is (c) for ``energy="smooth"`` (the default, comparable with the paper) and (b)
   for ``energy="exact"``; both are reported in ``certificate["energy_smoothing"]`` (costs, end
   points and their distance).  Energy is non-convex (different starts can end at different
   local optima): ``multistart = m > 0`` runs the pipeline also from the default guess and from
   m − 1 guesses ending at other bar heights, keeping the converged solution of least cost.

A failed solve is returned with ``converged=False`` and IPOPT's status; numerical failures
never raise.

Backend and options, chosen from measurements (CPU time, interleaved in one run on a shared
2-core machine; bench/ocp_compare.py unless said otherwise; hand jerk, 20 intervals):

- IPOPT + MUMPS for every use.  Before this tuning a cold solve took ~2.7 ms per iteration:
  ~0.7 ms function evaluations (CasADi's SX virtual machine), ~1.2 ms MUMPS + BLAS, ~0.4 ms
  IPOPT itself, ~0.2 ms malloc (perf), plus ~2 ms of Python per solve.  The KKT matrix (1559
  rows; 4278 Jacobian and 2265 Hessian nonzeros) has no dense row (the duration is a parameter,
  no variable couples the stages); an interval couples ~78 KKT rows (8 mesh and 16 interior
  states, 18 of μ/θ̈/θ⃛, 36 equations).  Per iteration MUMPS factorises once and back-solves
  twice (the adaptive μ oracle's affine and centring directions; monotone: once; residual
  checks: +1), one analysis per solve (perf uprobes).  The per-iteration cost is mostly
  fixed: IPOPT + MUMPS time per iteration 1.3 / 1.9 / 2.4 / 4.3 ms for 5 / 10 / 20 / 40
  intervals (401-3131 KKT rows), and the same NLP with θ̈, θ⃛ eliminated (explicit
  dynamics, 1091 instead of 1571 rows; bench/ocp_explicit.py) spends 1.8-2.2 against
  2.0-2.3 ms per iteration there (two runs), at 2.6x the evaluation time: slower overall.
- ``fast_step_computation``: -12 % per iteration, same iterations and optima.  Compiled C for
  the evaluations (reachlab.ocp.compiled): 1.14x -> 1.34x against the old engine, used when
  the library is cached (compile time).
- μ strategy: adaptive cold (monotone is -15 % per iteration but +18 % iterations); monotone
  with μ0 = 1e-6 warm (μ0 = 1e-4 halves torque and energy warm re-solves but costs the smooth
  models 30-50 %; μ0 = 1e-5 or adaptive warm land energy in other local optima, 0.2 % cost).
- No gain (within ±3 %): MUMPS pivtol 1e-8, mem_percent 5, pivot orders, no NLP scaling, the
  loqo oracle, fewer quality-function section steps, glibc malloc thresholds.
- FATROP (bench/ocp_fatrop.py; a stage = an interval: nx = 8, nu = 42, 36 stage equalities):
  18 iterations at ~2.9 ms of its own per iteration vs IPOPT's 13 at ~2 ms: its Riccati
  recursion pays (nx + nu)³ per stage with the collocation states as controls.
- SQP (sqpmethod) warm re-solves: with qrqp 69 s for one (a sparse QR per active-set change);
  osqp does not reach 1e-8.  Not usable.
- Cold μ: the adaptive strategy ignores ``mu_init``; monotone from μ0 = 1e-2 to 1e-4 takes
  5-30 % more iterations on the 9 models (5 postures, one run).  SPRAL, the other linear
  solver in CasADi's IPOPT: hand jerk cold 189 ms against MUMPS' 39 ms.
- A first-order predictor for warm starts (w + dw/dα Δα from reachlab.ocp.sensitivity, free in
  the fast IOC, which computes dw/dα anyway): more IPOPT iterations, not fewer (the IOC's
  warm re-solves 601 → 739 in all; primal and dual predicted 714): an interior-point warm
  start re-centres from a shifted point as from the old optimum.  Not used.
- A looser seed for absolute work (tol 1e-4: -5 iterations per seed) keeps hybrid's optimum but
  moves energy to other local optima (P3: 5.673 vs 5.702): not taken.  A looser exact stage
  (tol 1e-4: -20 % of the pipeline's iterations, same smoothed optima) would blur the
  ``energy_smoothing`` report: not taken.

Result (bench/ocp_compare.py against 8f1e37d, the 45 model x posture pairs, cold + warm, one
interleaved run each at load ≈ 2.8): virtual machine only 5.09 -> 4.49 s CPU (1.14x), 2.73 ->
2.39 ms per iteration; with the bench's 17 compiled libraries cached (compiled.py) 4.96 ->
3.70 s (1.34x), 2.65 -> 1.97 ms per iteration (hand jerk cold 42 -> 28 ms, energy cold 250 ->
191 ms, hybrid cold 124 -> 90 ms); both at the same iterations (1868 / 1876), end points
within 1e-4 mm, costs within 3e-8 %, every solve converged cold and warm.  The remaining
time is IPOPT + MUMPS (80-88 %), mostly a fixed cost per iteration (above): fewer iterations
(better warm starts, e.g. a sensitivity predictor step) or a solver with less per-iteration
overhead would be the next step, not a smaller KKT system.  Then (issue 16, one interleaved run
at load ≈ 3, virtual machine only) the seedless start of mixed absolute work: 4.78 -> 4.10 s
against 8f1e37d (1.16x), hybrid cold 113 -> 72 ms (28 instead of 40 iterations); with the 17
compiled libraries cached (load ≈ 1): 5.02 -> 3.66 s (1.37x), 2.68 -> 2.02 ms per iteration,
cold hand jerk 28 ms, smooth models 21-34 ms, hybrid 66 ms, energy 200 ms, warm 12-68 ms
(bench/results/ocp_compare_8f1e37d_*_s5.json).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from reachlab import arm, costs
from reachlab.arm import Subject
from reachlab.errors import ParameterError
from reachlab.features import path_features
from reachlab.ocp import compiled
from reachlab.ocp import problem as pb
from reachlab.ocp.certificate import certificate
from reachlab.ocp.collocation import DEGREE, Transcription, transfer
from reachlab.ocp.solution import OcpSolution
from reachlab.ocp.terms import CostTerm

DEFAULT_NODES = 20
# Absolute work: the angle-acceleration seed only where the absolute work carries more than this
# share of α · typical cost (module doc, strategy 2)
SEEDLESS_SHARE = 0.5
N_SAMPLES = 201
# s; the default wall-clock cap of one IPOPT run (native code cannot be interrupted, so this is
# the only bound on a solve); ``get_solver(max_wall_time=...)`` sets another (the service's
# REACHLAB_SOLVE_MAX_WALL_TIME).  A run stopped by it is a failed solve (converged=False).
MAX_WALL_TIME = 60.0

_IPOPT_BASE: dict[str, Any] = {
    "print_level": 0,
    "sb": "yes",
    "tol": 1e-8,
    "acceptable_tol": 1e-6,
    "acceptable_iter": 10,
    "max_iter": 3000,
    "mu_strategy": "adaptive",
    # MUMPS' own row/column scaling and maximum-transversal permutation of the KKT matrix: the
    # NLP is already scaled to O(1) (problem.Q_SCALE etc.), so they only cost time.  Measured
    # (bench/ocp_compare.py, 4 models x 5 postures, one run): same iterations and optima,
    # cold -5 %, warm -10 % CPU.
    "mumps_scaling": 0,
    "mumps_permuting_scaling": 0,
    # No residual check of each linear solve (MUMPS' accuracy is ample on this well-scaled
    # KKT system): measured (3 smooth models x 5 postures, one run) the same iterations and
    # optima, -12 % CPU per iteration.
    "fast_step_computation": "yes",
}
# Warm re-solves start near the optimum with a small barrier parameter; there the monotone
# strategy is faster than the adaptive one, whose quality-function oracle costs several extra
# linear solves per iteration (measured: warm re-solve medians 0.03 vs 0.06 s).
_IPOPT_WARM: dict[str, Any] = {
    "mu_strategy": "monotone",
    "warm_start_init_point": "yes",
    "warm_start_bound_push": 1e-9,
    "warm_start_bound_frac": 1e-9,
    "warm_start_slack_bound_push": 1e-9,
    "warm_start_slack_bound_frac": 1e-9,
    "warm_start_mult_bound_push": 1e-9,
    "mu_init": 1e-6,
}


class OcpSolver:
    """The OCP of one structure (target kind, nodes, energy mode), built once.

    Weights, subject, start posture, duration and end point are inputs of :meth:`solve`.
    Not thread-safe: parallelise with processes.
    """

    def __init__(
        self,
        target: str = "bar",
        nodes: int | None = None,
        energy: str = "smooth",
        ipopt_options: dict[str, Any] | None = None,
        extra_terms: tuple[CostTerm, ...] = (),
        max_wall_time: float | None = None,
    ):
        if target not in pb.TARGETS:
            raise ParameterError(f"target must be 'bar' or 'point', not {target!r}")
        if energy not in ("smooth", "exact"):
            raise ParameterError(f"energy must be 'smooth' or 'exact', not {energy!r}")
        nodes = DEFAULT_NODES if nodes is None else int(nodes)
        if not 4 <= nodes <= 400:
            raise ParameterError(f"nodes must be between 4 and 400, not {nodes}")
        wall = MAX_WALL_TIME if max_wall_time is None else float(max_wall_time)
        if not (math.isfinite(wall) and wall > 0):
            raise ParameterError(f"max_wall_time must be a positive number of seconds, not {wall}")
        self.target, self.nodes, self.energy = target, nodes, energy
        self.max_wall_time = wall
        extra_terms = tuple(extra_terms)
        names = [t.name for t in extra_terms]
        if len(set(names)) != len(names):
            raise ParameterError(f"extra cost terms need distinct names, got {names}")
        self.extra_terms = extra_terms
        # a solution warm-starts only a solver of the same structure, user terms included
        self.structure = (target, nodes, energy) + ((extra_terms,) if extra_terms else ())
        self._siblings: dict[str, OcpSolver] = {energy: self}
        tr = Transcription(target, nodes, energy, extra_terms)
        self.tr = tr
        self.manifold = tr.manifold
        self._user_ipopt = ipopt_options
        self._ipopt = {**_IPOPT_BASE, "max_wall_time": wall, **(ipopt_options or {})}
        self._instances: dict[tuple, Any] = {}
        self._nlps: dict[tuple, dict] = {}  # per set of active costs: the NLP
        self._libs: dict[tuple, Any] = {}  # and its compiled library (a Path) or None
        # per instance key: whether IPOPT calls compiled C (reachlab.ocp.compiled) or the VM
        self.compiled: dict[tuple, bool] = {}
        self._g_fn = ca.Function("g", [tr.w, tr.p], [tr.g])

    def _sibling(self, energy: str) -> OcpSolver:
        """The solver of the same problem with the other absolute-work realisation (the
        energy pipeline moves between them) and the same wall-clock cap; the process cache
        unless there are user terms."""
        if energy not in self._siblings:
            self._siblings[energy] = (
                OcpSolver(
                    self.target,
                    self.nodes,
                    energy,
                    self._user_ipopt,
                    self.extra_terms,
                    max_wall_time=self.max_wall_time,
                )
                if self.extra_terms
                else get_solver(self.target, self.nodes, energy, max_wall_time=self.max_wall_time)
            )
        return self._siblings[energy]

    def _instance(self, kind: str, weights: np.ndarray | None = None) -> Any:
        """The IPOPT instance for cold or warm starts and the set of costs with non-zero
        weight (the weights stay parameters), created on first use (~0.2-1 s each)."""
        active = np.ones(costs.N_COSTS, dtype=bool) if weights is None else weights > 0
        key = (kind, tuple(active.tolist()))
        if key not in self._instances:
            ipopt = self._ipopt if kind == "cold" else {**self._ipopt, **_IPOPT_WARM}
            opts = {"print_time": False, "ipopt": ipopt}
            name = f"ocp_{kind}_{''.join('1' if a else '0' for a in active)}"
            if key[1] not in self._libs:  # cold and warm instances share NLP and library
                self._libs[key[1]] = compiled.library(lambda: self._nlp(active))
            lib = self._libs[key[1]]
            source = str(lib) if lib is not None else self._nlp(active)
            self._instances[key] = ca.nlpsol(name, "ipopt", source, opts)
            self.compiled[key] = lib is not None
        return self._instances[key]

    def _nlp(self, active: np.ndarray) -> dict:
        key = tuple(active.tolist())
        if key not in self._nlps:
            self._nlps[key] = self.tr.nlp(active)
        return self._nlps[key]

    # ------------------------------------------------------------------------------------

    def solve(
        self,
        weights: np.ndarray,
        subject: Subject,
        theta0: np.ndarray,
        duration: float,
        *,
        end_point: tuple[float, float] | None = None,
        warm_start: OcpSolution | None = None,
        multistart: int = 0,
    ) -> OcpSolution:
        """Solve for weights α (8,), a subject, the start angles θ0 (rad, equilibrium start)
        and the duration T (s); ``end_point`` (x, y) for a point target.  ``warm_start``: a
        solution of this structure (any weights/subject/posture) to start from, primal and
        dual; ``multistart``: extra starts for non-convex costs (module doc).  Raises
        ParameterError for invalid inputs only; a failed solve has ``converged=False``."""
        weights = costs.weights_vector(weights=weights)
        theta0 = np.asarray(theta0, dtype=float).ravel()
        if theta0.shape != (2,) or not np.all(np.isfinite(theta0)):
            raise ParameterError("theta0 must be two finite angles (rad)")
        if not (pb.Q_LOWER[0] <= theta0[0] <= pb.Q_UPPER[0]) or not (
            pb.Q_LOWER[1] <= theta0[1] <= pb.Q_UPPER[1]
        ):
            raise ParameterError("theta0 is outside the joint bounds (Text S1 Eq. 3)")
        duration = float(duration)
        if not (math.isfinite(duration) and 0.1 <= duration <= 5.0):
            raise ParameterError(f"duration {duration} s is outside 0.1-5 s")
        if self.manifold.needs_point:
            if end_point is None:
                raise ParameterError("a point target needs end_point=(x, y)")
            end_point = (float(end_point[0]), float(end_point[1]))
            if math.hypot(*end_point) > subject.L * 0.999:
                raise ParameterError(f"end point {end_point} is out of the arm's reach")
        else:
            end_point = None
        if multistart < 0:
            raise ParameterError("multistart must be >= 0")

        t0 = time.perf_counter()
        args = (subject, theta0, duration, end_point)
        if warm_start is not None and warm_start._structure == self.structure:
            sol = self._run(weights, *args, warm=warm_start)
            if not sol.converged:  # a warm start far from the new optimum: fall back
                sol = _best(sol, self._solve_cold(weights, args, multistart))
        else:
            sol = self._solve_cold(weights, args, multistart)
        sol.solve_time_s = time.perf_counter() - t0
        return sol

    # --- strategies ----------------------------------------------------------------------

    def _starts(self, args, multistart: int) -> list[np.ndarray | None]:
        """Initial guesses: the default (None) and, with multistart, others spread on the bar."""
        return [None, *self._extra_guesses(*args, multistart)]

    def _solve_cold(self, weights, args, multistart: int) -> OcpSolution:
        if weights[costs.ENERGY] == 0:
            if self.energy == "exact":  # nothing to make exact: solve the smooth structure
                smooth = self._sibling("smooth")
                first = smooth._solve_cold(weights, args, multistart)
                w, lx, lg = transfer(smooth.tr, self.tr, first._w, first._lam_x, first._lam_g)
                sol = self._run(weights, *args, warm=_Warm(w, lx, lg))
                sol.iterations += first.iterations
                return sol
            sol, iters = None, 0
            for x0 in self._starts(args, multistart):
                other = self._run(weights, *args, x0=x0)
                iters += other.iterations
                sol = other if sol is None else _best(sol, other)
            sol.iterations = iters
            return sol
        # Absolute work: seed -> exact (power slacks) -> smoothed tanh(10 z) z, see module doc.
        # Starts, in the smooth structure's layout: None is the angle-acceleration seed.
        smooth = self._sibling("smooth")
        # the seed is for the non-convex absolute work; where smooth costs carry at least half
        # of the typical cost, the default guess is as good a start (see the module doc)
        share = (
            weights[costs.ENERGY]
            * costs.TYPICAL_COST[costs.ENERGY]
            / float(weights @ costs.TYPICAL_COST)
        )
        seeded = share > SEEDLESS_SHARE
        seeds: list[np.ndarray | None] = [None] if seeded else []
        if multistart > 0 or not seeded:
            end = pb.default_end_angles(args[0], args[1], self.target, args[3])
            seeds.append(smooth._guess(*args[:3], end))
        if multistart > 0:
            if not seeded:
                seeds.append(None)
            seeds += smooth._extra_guesses(*args, multistart - 1)
        best, iters = None, 0
        for x0 in seeds:
            sol = self._energy_pipeline(weights, args, x0)
            iters += sol.iterations
            best = sol if best is None else _best(best, sol)
        best.iterations = iters
        return best

    def _energy_pipeline(self, weights, args, x0: np.ndarray | None) -> OcpSolution:
        """Seed (or ``x0``, smooth layout) -> exact problem -> smoothed polish."""
        smooth = self._sibling("smooth")
        exact = self._sibling("exact")
        iters = 0
        if x0 is None:
            seed = smooth._run(costs.MODELS["angle_acceleration"], *args, light=True)
            iters += seed.iterations
            x0 = seed._w
        x_ex = exact.tr.pack_guess(
            smooth.tr.states(x0), smooth.tr.controls(x0), args[0].params_vector()
        )
        ex = exact._run(weights, *args, x0=x_ex, light=self.energy != "exact")
        iters += ex.iterations
        w, lx, lg = transfer(exact.tr, smooth.tr, ex._w, ex._lam_x, ex._lam_g)
        sm = smooth._run(weights, *args, warm=_Warm(w, lx, lg))
        iters += sm.iterations
        if not sm.converged:  # polishing failed: the smoothed problem from the seed itself
            retry = smooth._run(weights, *args, x0=x0)
            iters += retry.iterations
            sm = _best(sm, retry)
        sol = sm if self.energy == "smooth" else ex
        d_end = float(np.hypot(*(ex.hand[-1] - sm.hand[-1])))
        sol.certificate["energy_smoothing"] = {
            "exact_converged": ex.converged,
            "smoothed_converged": sm.converged,
            "exact_cost": ex.cost,
            "smoothed_cost": sm.cost,
            "exact_endpoint": list(ex.endpoint),
            "smoothed_endpoint": list(sm.endpoint),
            "endpoint_shift_m": d_end,
            "cost_relative_difference": float((ex.cost - sm.cost) / max(abs(sm.cost), 1e-12)),
        }
        sol.iterations = iters
        return sol

    def _extra_guesses(self, subject, theta0, duration, end_point, count):
        """Guesses ending at other bar heights (deterministic, spread over the bar)."""
        if not isinstance(self.manifold, pb.Bar) or count <= 0:
            return []
        heights = np.linspace(-0.7, 0.7, count + 2)[1:-1] if count > 1 else np.array([0.0])
        out = []
        for frac in heights:
            th_end = np.array(
                arm.inverse_kinematics(subject, subject.bar_x, frac * subject.bar_reach),
                dtype=float,
            )
            out.append(self._guess(subject, theta0, duration, th_end))
        return out

    def _guess(self, subject, theta0, duration, theta_end) -> np.ndarray:
        tr = self.tr
        # every collocation point is a node (the last Radau point is the interval's end), so
        # one evaluation at the nodes gives both the states and the controls
        q, u = pb.guess_trajectory(subject, theta0, theta_end, duration, tr.node_times(duration))
        u = u[tr._coll_rows].reshape(tr.nodes, DEGREE, 2)
        return tr.pack_guess(q, u, subject.params_vector())

    # --- one IPOPT run -------------------------------------------------------------------

    def _run(
        self,
        weights: np.ndarray,
        subject: Subject,
        theta0: np.ndarray,
        duration: float,
        end_point,
        *,
        x0: np.ndarray | None = None,
        warm: OcpSolution | _Warm | None = None,
        gain: float = costs.TANH_GAIN,
        light: bool = False,
    ) -> OcpSolution:
        """One IPOPT run; ``light``: an intermediate result of a strategy (no certificate, no
        path features: only the NLP values, costs and path are used)."""
        tr = self.tr
        p = pb.parameter_vector(weights, subject, duration, end_point, gain)
        lbx, ubx = tr.bounds(pb.equilibrium_state(subject, theta0))
        args = {"p": p, "lbx": lbx, "ubx": ubx, "lbg": tr.lbg, "ubg": tr.ubg}
        if warm is not None:
            solver = self._instance("warm", weights)
            args.update(x0=warm._w, lam_x0=warm._lam_x, lam_g0=warm._lam_g)
        else:
            solver = self._instance("cold", weights)
            if x0 is None:
                th_end = pb.default_end_angles(subject, theta0, self.target, end_point)
                x0 = self._guess(subject, theta0, duration, th_end)
            args["x0"] = x0
        args["x0"] = np.clip(args["x0"], lbx, ubx)
        t0 = time.perf_counter()
        try:
            res = solver(**args)
            stats = solver.stats()
            status = str(stats.get("return_status", "unknown"))
            converged = bool(stats.get("success", False))
            iterations = int(stats.get("iter_count", 0))
        except RuntimeError as exc:  # CasADi raises on NaN evaluations etc.
            status, converged, iterations = f"error: {exc}".splitlines()[0][:200], False, 0
            res = {"x": args["x0"], "lam_x": np.zeros(tr.n_w), "lam_g": np.zeros(tr.n_g)}
        elapsed = time.perf_counter() - t0
        w = np.asarray(res["x"]).ravel()
        lam_x = np.asarray(res["lam_x"]).ravel()
        lam_g = np.asarray(res["lam_g"]).ravel()
        g_val = np.asarray(res["g"]).ravel() if "g" in res else None  # g(x*), from IPOPT
        return self._solution(
            w,
            lam_x,
            lam_g,
            p,
            lbx,
            ubx,
            weights,
            subject,
            duration,
            converged,
            status,
            iterations,
            elapsed,
            light=light,
            g_val=g_val,
        )

    def _solution(
        self,
        w,
        lam_x,
        lam_g,
        p,
        lbx,
        ubx,
        weights,
        subject,
        duration,
        converged,
        status,
        iterations,
        elapsed,
        light: bool = False,
        g_val: np.ndarray | None = None,
    ) -> OcpSolution:
        tr = self.tr
        c_exact, c_smooth = (np.asarray(v).ravel() for v in tr.costs_fn(w, p))
        c = c_exact if self.energy == "exact" else c_smooth
        total = float(np.dot(weights, c))
        contrib = weights * c / total if total > 0 else np.zeros_like(c)
        t = np.linspace(0.0, duration, N_SAMPLES)
        q, u = tr.sample(w, duration, t)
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
                bar_x=self.manifold.bar_x(subject),
            )
            if g_val is None:
                g_val = np.asarray(self._g_fn(w, p)).ravel()
            try:
                cert = certificate(tr, w, lam_g, p, g_val, lbx, ubx)
            except Exception as exc:  # a certificate must never kill a solve
                cert = {"error": str(exc)}
        cert["energy_c7_exact"] = float(c_exact[costs.ENERGY])
        cert["energy_c7_smoothed"] = float(c_smooth[costs.ENERGY])
        if self.extra_terms:  # unweighted values of the user's terms; not part of ``cost``
            vals = np.asarray(tr.extra_values_fn(w, p)).ravel()[1:]
            cert["extra_terms"] = {
                t.name: float(v) for t, v in zip(self.extra_terms, vals, strict=True)
            }
        return OcpSolution(
            converged=converged, status=status, iterations=iterations, solve_time_s=elapsed,
            weights=np.asarray(weights, dtype=float).copy(), cost=total, costs=c,
            contributions=contrib, t=t, theta=th, dtheta=dth, tau=q[:, 4:6], dtau=q[:, 6:8],
            mu=u, hand=hand, features=feats, certificate=cert, target=self.target,
            energy=self.energy, _w=w, _lam_x=lam_x, _lam_g=lam_g, _structure=self.structure,
        )  # fmt: skip


@dataclass
class _Warm:
    """Primal/dual values to warm-start from (a solution of this structure or a transfer)."""

    _w: np.ndarray
    _lam_x: np.ndarray
    _lam_g: np.ndarray


def _best(a: OcpSolution, b: OcpSolution) -> OcpSolution:
    """The converged solution of least cost (a converged one beats a failed one)."""
    if a.converged != b.converged:
        return a if a.converged else b
    return a if a.cost <= b.cost else b


_SOLVERS: dict[tuple, OcpSolver] = {}


def get_solver(
    target: str = "bar",
    nodes: int | None = None,
    energy: str = "smooth",
    *,
    max_wall_time: float | None = None,
) -> OcpSolver:
    """A per-process cache of solvers, one per structure and wall-clock cap of an IPOPT run
    (``max_wall_time`` s, default ``MAX_WALL_TIME``)."""
    wall = MAX_WALL_TIME if max_wall_time is None else float(max_wall_time)
    key = (target, DEFAULT_NODES if nodes is None else int(nodes), energy, wall)
    if key not in _SOLVERS:
        _SOLVERS[key] = OcpSolver(target, key[1], energy, max_wall_time=wall)
    return _SOLVERS[key]


def simulate(
    model: str = "hybrid",
    posture: str = "P1",
    *,
    subject: Subject | None = None,
    duration: float | None = None,
    weights=None,
    target: str | tuple[float, float] = "bar",
    nodes: int | None = None,
    plane: str = "vertical",
    energy: str = "smooth",
    theta0: np.ndarray | None = None,
    multistart: int = 0,
    max_wall_time: float | None = None,
) -> OcpSolution:
    """Predict one movement: a named model (or weights) from a posture of Table 2.
    ``max_wall_time``: the wall-clock cap of each IPOPT run (s, default ``MAX_WALL_TIME``)."""
    alpha = costs.weights_vector(model, weights)
    post = arm.get_posture(posture)
    if subject is None:
        subject = Subject.from_anthropometry(70.0, 1.76, plane=plane)
    elif plane != subject.plane and plane == "horizontal":
        subject = Subject.from_anthropometry(
            subject.mass, subject.height, upper_arm_length=subject.l1,
            forearm_hand_length=subject.l2, plane="horizontal", viscosity=subject.viscosity,
        )  # fmt: skip
    if isinstance(target, str):
        if target != "bar":
            raise ParameterError(f"target must be 'bar' or a point (x, y), not {target!r}")
        kind, end_point = "bar", None
    else:
        kind, end_point = "point", (float(target[0]), float(target[1]))
    th0 = post.theta if theta0 is None else np.asarray(theta0, dtype=float)
    T = post.duration if duration is None else float(duration)
    sol = get_solver(kind, nodes, energy, max_wall_time=max_wall_time).solve(
        alpha, subject, th0, T, end_point=end_point, multistart=multistart
    )
    sol.model = model if weights is None else (model if model else "custom")
    sol.posture = post.name
    return sol
