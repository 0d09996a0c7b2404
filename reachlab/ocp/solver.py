"""Solving the OCP: one solver instance per problem structure, re-used for every solve.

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

A failed solve has ``converged=False`` and the solver's status; numerical failures never raise.
Transcriptions and backends (``transcription=``, ``backend=``): Radau collocation
(reachlab.ocp.collocation) with IPOPT, or multiple shooting (reachlab.ocp.shooting) with IPOPT
or FATROP; shooting runs FATROP by default (the 45 solves cold + warm: 4.1 s against IPOPT's 5.4).
A FATROP run has no wall-clock cap, only ``FATROP_MAX_ITER`` (~1 ms each); a failed FATROP run
is repeated by IPOPT.  How these and IPOPT's options were chosen, with the measurements:
bench/results/ocp_notes.md.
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
from reachlab.modes import Energy, Target
from reachlab.ocp import compiled, shooting
from reachlab.ocp import problem as pb
from reachlab.ocp.collocation import DEGREE, Transcription, transfer
from reachlab.ocp.solution import OcpSolution, build_solution
from reachlab.ocp.terms import CostTerm

DEFAULT_NODES = 20
TRANSCRIPTIONS = ("collocation", "shooting")
DEFAULT_TRANSCRIPTION = "collocation"
BACKENDS = ("ipopt", "fatrop")
# per kind of start, the backend of a shooting solve unless one is given (module doc)
SHOOTING_BACKENDS = {"cold": "fatrop", "warm": "fatrop"}
FATROP_MAX_ITER = 500
_FATROP_BASE: dict[str, Any] = {"print_level": 0, "tol": 1e-8, "max_iter": FATROP_MAX_ITER}
# Absolute work: the angle-acceleration seed only where the absolute work carries more than this
# share of α · typical cost (module doc, strategy 2)
SEEDLESS_SHARE = 0.5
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
        transcription: str | None = None,
        backend: str | None = None,
    ):
        transcription = transcription or DEFAULT_TRANSCRIPTION
        if transcription not in TRANSCRIPTIONS:
            raise ParameterError(f"transcription {transcription!r} is none of {TRANSCRIPTIONS}")
        fatrop_ok = transcription == "shooting"
        if backend not in (None, *BACKENDS) or (backend == "fatrop" and not fatrop_ok):
            raise ParameterError(f"backend must be 'ipopt' or (shooting) 'fatrop', not {backend!r}")
        target, energy = Target.of(target), Energy.of(energy)
        nodes = DEFAULT_NODES if nodes is None else int(nodes)
        if not 4 <= nodes <= 400:
            raise ParameterError(f"nodes must be between 4 and 400, not {nodes}")
        wall = MAX_WALL_TIME if max_wall_time is None else float(max_wall_time)
        if not (math.isfinite(wall) and wall > 0):
            raise ParameterError(f"max_wall_time must be a positive number of seconds, not {wall}")
        self.target, self.nodes, self.energy = target, nodes, energy
        self.transcription, self.backend = transcription, backend
        self.max_wall_time = wall
        extra_terms = tuple(extra_terms)
        names = [t.name for t in extra_terms]
        if len(set(names)) != len(names):
            raise ParameterError(f"extra cost terms need distinct names, got {names}")
        self.extra_terms = extra_terms
        # a solution warm-starts only a solver of the same structure, user terms included
        self.structure = (target, nodes, energy) + ((extra_terms,) if extra_terms else ())
        if transcription != "collocation":
            self.structure += (transcription,)
        self._siblings: dict[str, OcpSolver] = {energy: self}
        self.shooting = transcription == "shooting"
        make = shooting.Shooting if self.shooting else Transcription
        tr = make(target, nodes, energy, extra_terms)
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
                OcpSolver(self.target, self.nodes, energy, self._user_ipopt, self.extra_terms,
                          self.max_wall_time, self.transcription, self.backend)
                if self.extra_terms or self._user_ipopt
                else get_solver(self.target, self.nodes, energy, max_wall_time=self.max_wall_time,
                                transcription=self.transcription, backend=self.backend)
            )  # fmt: skip
        return self._siblings[energy]

    def backend_for(self, kind: str) -> str:
        """The backend of a cold or warm run ("fatrop" for shooting only)."""
        if not self.shooting:
            return "ipopt"
        return self.backend or SHOOTING_BACKENDS[kind]

    def _instance(self, kind: str, weights: np.ndarray | None = None, backend: str | None = None
                  ) -> Any:  # fmt: skip
        """The solver instance for cold or warm starts and the set of costs with non-zero
        weight (the weights stay parameters), created on first use (~0.2-1 s each)."""
        active = np.ones(costs.N_COSTS, dtype=bool) if weights is None else weights > 0
        backend = backend or self.backend_for(kind)
        key = (kind, tuple(active.tolist()), backend)
        if key not in self._instances:
            name = f"ocp_{kind}_{backend}_{''.join('1' if a else '0' for a in active)}"
            if key[1] not in self._libs:  # cold and warm instances share NLP and library
                # not shooting's: its inlined RK4 Hessian is ~23 MB of C (notes file)
                self._libs[key[1]] = None if self.shooting else compiled.library(
                    lambda: self._nlp(active))  # fmt: skip
            lib = self._libs[key[1]]
            source = str(lib) if lib is not None else self._nlp(active)
            if backend == "fatrop":
                fatrop = {**_FATROP_BASE, **({} if kind == "cold" else {"mu_init": 1e-6})}
                opts = {**self.tr.fatrop_options(), "print_time": False, "fatrop": fatrop}
            else:
                ipopt = self._ipopt if kind == "cold" else {**self._ipopt, **_IPOPT_WARM}
                opts = {"print_time": False, "ipopt": ipopt}
            self._instances[key] = ca.nlpsol(name, backend, source, opts)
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
        theta0, duration, end_point = pb.validated_inputs(
            self.manifold, subject, theta0, duration, end_point
        )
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
            if self.energy == Energy.EXACT:  # nothing to make exact: solve the smooth structure
                smooth = self._sibling(Energy.SMOOTH)
                first = smooth._solve_cold(weights, args, multistart)
                w, lx, lg = self._transfer(smooth.tr, self.tr, first._w, first._lam_x, first._lam_g)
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
        smooth = self._sibling(Energy.SMOOTH)
        exact = self._sibling(Energy.EXACT)
        iters = 0
        if x0 is None:
            seed = smooth._run(costs.MODELS["angle_acceleration"], *args, light=True)
            iters += seed.iterations
            x0 = seed._w
        extra = args[2] if self.shooting else args[0].params_vector()  # T, or the arm
        x_ex = exact.tr.pack_guess(smooth.tr.states(x0), smooth.tr.controls(x0), extra)
        if self.shooting:
            x_ex[exact.tr._rows_u] = x0[smooth.tr._rows_u]
        ex = exact._run(weights, *args, x0=x_ex, light=self.energy != Energy.EXACT)
        iters += ex.iterations
        w, lx, lg = self._transfer(exact.tr, smooth.tr, ex._w, ex._lam_x, ex._lam_g)
        sm = smooth._run(weights, *args, warm=_Warm(w, lx, lg))
        iters += sm.iterations
        if not sm.converged:  # polishing failed: the smoothed problem from the seed itself
            retry = smooth._run(weights, *args, x0=x0)
            iters += retry.iterations
            sm = _best(sm, retry)
        sol = sm if self.energy == Energy.SMOOTH else ex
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
        if self.shooting:
            return tr.guess(subject, theta0, duration, theta_end)
        # every collocation point is a node (the last Radau point is the interval's end), so
        # one evaluation at the nodes gives both the states and the controls
        q, u = pb.guess_trajectory(subject, theta0, theta_end, duration, tr.node_times(duration))
        u = u[tr._coll_rows].reshape(tr.nodes, DEGREE, 2)
        return tr.pack_guess(q, u, subject.params_vector())

    def _transfer(self, src, dst, w, lam_x, lam_g):
        return (shooting.transfer if self.shooting else transfer)(src, dst, w, lam_x, lam_g)

    # --- one solver run -------------------------------------------------------------------

    def _run(self, weights: np.ndarray, subject: Subject, theta0: np.ndarray, duration: float,
             end_point, *, x0: np.ndarray | None = None, warm: OcpSolution | _Warm | None = None,
             gain: float = costs.TANH_GAIN, light: bool = False) -> OcpSolution:  # fmt: skip
        """One solver run; ``light``: an intermediate result of a strategy (no certificate, no
        path features: only the NLP values, costs and path are used)."""
        tr = self.tr
        p = pb.parameter_vector(weights, subject, duration, end_point, gain)
        x_start = pb.equilibrium_state(subject, theta0)
        if self.shooting:  # the start is a parameter, the bounds fix nothing
            p_nlp, (lbx, ubx) = tr.nlp_parameters(p, x_start), tr.bounds()
        else:
            p_nlp, (lbx, ubx) = p, tr.bounds(x_start)
        args = {"p": p_nlp, "lbx": lbx, "ubx": ubx, "lbg": tr.lbg, "ubg": tr.ubg}
        kind = "cold" if warm is None else "warm"
        if warm is not None:
            args.update(x0=warm._w, lam_x0=warm._lam_x, lam_g0=warm._lam_g)
        else:
            if x0 is None:
                th_end = pb.default_end_angles(subject, theta0, self.target, end_point)
                x0 = self._guess(subject, theta0, duration, th_end)
            args["x0"] = x0
        args["x0"] = np.clip(args["x0"], lbx, ubx)
        t0 = time.perf_counter()
        self.last_instances = [self._instance(kind, weights)]
        res, status, converged, iterations = _call(self.last_instances[0], args, tr)
        if not converged and self.backend_for(kind) == "fatrop" and self.backend is None:
            self.last_instances.append(self._instance(kind, weights, "ipopt"))
            res, status, converged, more = _call(self.last_instances[-1], args, tr)
            iterations += more
        elapsed = time.perf_counter() - t0
        w = np.asarray(res["x"]).ravel()
        lam_x = np.asarray(res["lam_x"]).ravel()
        lam_g = np.asarray(res["lam_g"]).ravel()
        g_val = np.asarray(res["g"]).ravel() if "g" in res else None  # g(x*), from the solver
        return self._solution(w, lam_x, lam_g, p_nlp, lbx, ubx, weights, subject, duration,
                              converged, status, iterations, elapsed, light=light,
                              g_val=g_val)  # fmt: skip

    def _solution(self, *args, **kw) -> OcpSolution:
        return build_solution(self, *args, **kw)


def _call(solver: Any, args: dict, tr: Any) -> tuple[dict, str, bool, int]:
    """(result, status, converged, iterations) of one nlpsol call; never raises."""
    try:
        res = solver(**args)
        stats = solver.stats()
        status = str(stats.get("return_status", "unknown"))
        return res, status, bool(stats.get("success", False)), int(stats.get("iter_count", 0))
    except RuntimeError as exc:  # CasADi raises on NaN evaluations etc.
        res = {"x": args["x0"], "lam_x": np.zeros(tr.n_w), "lam_g": np.zeros(tr.n_g)}
        return res, f"error: {exc}".splitlines()[0][:200], False, 0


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


def get_solver(target: str = "bar", nodes: int | None = None, energy: str = "smooth", *,
               max_wall_time: float | None = None, transcription: str | None = None,
               backend: str | None = None) -> OcpSolver:  # fmt: skip
    """A per-process cache of solvers, one per structure, wall-clock cap of an IPOPT run (s),
    transcription (default ``DEFAULT_TRANSCRIPTION``) and backend (None: per kind of start)."""
    wall = MAX_WALL_TIME if max_wall_time is None else float(max_wall_time)
    nodes = DEFAULT_NODES if nodes is None else int(nodes)
    key = (target, nodes, energy, wall, transcription or DEFAULT_TRANSCRIPTION, backend)
    if key not in _SOLVERS:
        _SOLVERS[key] = OcpSolver(target, nodes, energy, max_wall_time=wall,
                                  transcription=key[4], backend=backend)  # fmt: skip
    return _SOLVERS[key]
