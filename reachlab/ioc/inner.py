"""The inner loop: direct OCPs of every condition for one weight vector α.

An ``InnerEvaluator`` owns one OCP solver (``reachlab.ocp.get_solver``, built once per process)
and the warm starts of its conditions.  ``InnerPool`` spreads the conditions over worker
processes (CasADi/IPOPT is not thread-safe), each keeping its conditions' warm starts, so a
call sends only α and gets back small per-condition records.

Each condition is warm-started from the archived solution whose weight direction is nearest to
the new α (the outer search jumps between the points of its model, so the last solve is often
not the nearest).  The inner solve must behave as a function of α: energy has local optima, so a
warm start can land in another basin and make Φ jump.  When the condition's Φ moves by more than
a tolerance from that neighbour's (or the warm solve fails), the condition is solved again from
the solver's standard start and the solution with the lower OCP cost C(α) is kept.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from reachlab.arm import Subject
from reachlab.ioc.conditions import Condition
from reachlab.ioc.metrics import PathErrors, Phi1, time_normalised


@dataclass(frozen=True)
class InnerConfig:
    target: str = "bar"  # "bar" or "point" (then every condition needs an end point)
    nodes: int | None = None
    energy: str = "smooth"
    # A basin check runs when |ΔΦc| > max(jump_abs, jump_rel |Φc|) between consecutive solves.
    jump_abs: float = 0.015
    jump_rel: float = 0.5
    basin_check: bool = True
    archive: int = 24  # converged solutions kept per condition for nearest-α warm starts
    scale: tuple[float, ...] | None = None  # α is compared as α / scale, normalised to sum 1
    # Searched costs: a zero weight among them is solved as a negligible positive one
    # (1e-9 of the largest scaled weight), so the OCP keeps one NLP instance (its active-cost
    # set) for the whole search instead of building one per pattern of zeros.
    searched: tuple[int, ...] = ()
    max_wall_time: float | None = None  # s per IPOPT run (None: the solver's default)


@dataclass
class SolveRecord:
    """One condition's inner solve at one α (all that the outer loop needs)."""

    name: str
    converged: bool
    status: str
    iterations: int
    solve_time_s: float
    n_solves: int
    cost: float
    costs: np.ndarray
    contributions: np.ndarray
    e_cart: float
    e_curv: float
    phi: float
    hand: np.ndarray  # (200, 2) time-normalised simulated path
    basin_checked: bool = False
    basin_jump: bool = False
    fitted: dict[str, Any] = field(default_factory=dict)
    jacobian: np.ndarray | None = None  # d hand / d α, (200, 2, 8), when asked for


def _fitted(sol: Any) -> dict[str, Any]:
    f = sol.features
    return {
        "t": np.asarray(sol.t).tolist(),
        "hand": np.asarray(sol.hand).tolist(),
        "theta": np.asarray(sol.theta).tolist(),
        "rp": f.rp,
        "mv_deg": f.mv_deg,
        "sipc": f.sipc,
        "joint_coupling_r2": f.joint_coupling_r2,
        "endpoint": {"x": f.end_x, "y": f.end_y},
    }


class InnerEvaluator:
    """Solves a fixed set of conditions, in one process, remembering their warm starts."""

    def __init__(
        self,
        subject: Subject,
        conditions: Sequence[Condition],
        metrics: Sequence[Phi1],
        config: InnerConfig,
    ) -> None:
        from reachlab.ocp import get_solver  # deferred: worker processes import it themselves

        self.subject = subject
        self.conditions = list(conditions)
        self.metrics = list(metrics)
        self.config = config
        self.solver = get_solver(
            config.target, config.nodes, config.energy, max_wall_time=config.max_wall_time
        )
        # per condition: (normalised α, solution, Φc) of recent converged solves
        self.warm: dict[str, list[tuple[np.ndarray, Any, float]]] = {}

    def reset(self) -> None:
        self.warm.clear()

    def archive(self) -> dict[str, list[tuple[np.ndarray, Any, float]]]:
        """A copy of the warm-start archive, to start other searches from the same state."""
        return {name: list(entries) for name, entries in self.warm.items()}

    def use_recordings(
        self,
        conditions: Sequence[Condition],
        metrics: Sequence[Phi1],
        archive: dict[str, list[tuple[np.ndarray, Any, float]]] | None = None,
    ) -> None:
        """Compare with other recordings of the same OCPs (e.g. a bootstrap resample of the
        trials): the OCPs (start posture, duration, end point) must be those of the current
        conditions, so the solutions and warm starts stay valid.  The warm-start archive
        (``archive``, by default the current one) is re-scored against the new metrics, so the
        basin check compares Φ of one recording set with Φ of the same set."""
        if [c.name for c in conditions] != [c.name for c in self.conditions]:
            raise ValueError("use_recordings: the conditions must be the same OCPs, in order")
        self.conditions, self.metrics = list(conditions), list(metrics)
        source = self.warm if archive is None else archive
        by_name = {c.name: m for c, m in zip(self.conditions, self.metrics, strict=True)}
        self.warm = {
            name: [(u, sol, self._record(by_name[name], sol)[0].phi) for (u, sol, _) in entries]
            for name, entries in source.items()
        }

    def _scale(self, alpha: np.ndarray) -> np.ndarray:
        return np.ones_like(alpha) if self.config.scale is None else np.asarray(self.config.scale)

    def _direction(self, alpha: np.ndarray) -> np.ndarray:
        u = alpha / self._scale(alpha)
        return u / max(float(u.sum()), 1e-300)

    def _nearest(self, name: str, alpha: np.ndarray) -> tuple[Any, float | None]:
        """The archived solution whose weight direction is closest to α (warm start)."""
        entries = self.warm.get(name)
        if not entries:
            return None, None
        u = self._direction(alpha)
        _, sol, phi = min(entries, key=lambda e: float(np.abs(e[0] - u).sum()))
        return sol, phi

    def _solve(self, alpha: np.ndarray, cond: Condition, warm: Any) -> Any:
        end = cond.end_point if self.config.target == "point" else None
        sol = self.solver.solve(
            self._floored(alpha), self.subject, cond.theta0, cond.duration, end_point=end,
            warm_start=warm,
        )  # fmt: skip
        # contributions as of the searched α itself (the floor's share is ~1e-9)
        total = float(np.dot(alpha, sol.costs))
        sol.contributions = alpha * sol.costs / total if total > 0 else sol.contributions
        return sol

    def solve_ocp(
        self, alpha: np.ndarray, theta0: np.ndarray, duration: float, warm: Any = None
    ) -> Any:
        """One OCP of this evaluator's solver outside its conditions (e.g. another start
        posture), with the same flooring of zero searched weights (the same NLP instance)."""
        return self.solver.solve(
            self._floored(np.asarray(alpha, dtype=float)), self.subject, theta0, duration,
            warm_start=warm,
        )  # fmt: skip

    def _floored(self, alpha: np.ndarray) -> np.ndarray:
        idx = [i for i in self.config.searched if alpha[i] <= 0]
        if not idx:
            return alpha
        scale = self._scale(alpha)
        out = alpha.copy()
        out[idx] = 1e-9 * scale[idx] * float(np.max(alpha / scale))
        return out

    @staticmethod
    def _record(metric: Phi1, sol: Any) -> tuple[PathErrors, np.ndarray]:
        hand = time_normalised(sol.t, sol.hand)
        return metric.errors(hand), hand

    def solve_one(self, alpha: np.ndarray, index: int, sensitivity: bool = False) -> SolveRecord:
        cond, metric = self.conditions[index], self.metrics[index]
        start = time.perf_counter()
        warm, prev = self._nearest(cond.name, alpha)
        sol = self._solve(alpha, cond, warm)
        n_solves, iterations = 1, int(sol.iterations)
        err, hand = self._record(metric, sol)
        checked = jumped = False
        suspicious = prev is not None and abs(err.phi - prev) > max(
            self.config.jump_abs, self.config.jump_rel * abs(prev)
        )
        if warm is not None and self.config.basin_check and (not sol.converged or suspicious):
            checked = True
            cold = self._solve(alpha, cond, None)
            n_solves += 1
            iterations += int(cold.iterations)
            if cold.converged and (not sol.converged or cold.cost < sol.cost * (1 - 1e-6)):
                jumped = sol.converged  # the warm start sat in a worse basin
                sol = cold
                err, hand = self._record(metric, sol)
        jac = None
        if sol.converged:
            entries = self.warm.setdefault(cond.name, [])
            entries.append((self._direction(alpha), sol, err.phi))
            del entries[: max(0, len(entries) - self.config.archive)]
            if sensitivity:
                from reachlab.ocp import path_jacobian

                end = cond.end_point if self.config.target == "point" else None
                jac = path_jacobian(self.solver, sol, self.subject, cond.theta0, cond.duration, end)
        return SolveRecord(
            name=cond.name,
            converged=bool(sol.converged),
            status=str(sol.status),
            iterations=iterations,
            solve_time_s=time.perf_counter() - start,
            n_solves=n_solves,
            cost=float(sol.cost),
            costs=np.asarray(sol.costs, dtype=float),
            contributions=np.asarray(sol.contributions, dtype=float),
            e_cart=err.e_cart,
            e_curv=err.e_curv,
            phi=err.phi,
            hand=hand,
            basin_checked=checked,
            basin_jump=jumped,
            fitted=_fitted(sol),
            jacobian=jac,
        )

    def solve_all(
        self,
        alpha: np.ndarray,
        should_stop: Callable[[], bool] | None = None,
        sensitivity: bool = False,
    ) -> list[SolveRecord] | None:
        out = []
        for i in range(len(self.conditions)):
            if should_stop is not None and should_stop():
                return None
            out.append(self.solve_one(alpha, i, sensitivity))
        return out


def _worker(conn: Any, subject: Subject, conditions, metrics, config: InnerConfig) -> None:
    try:
        ev = InnerEvaluator(subject, conditions, metrics, config)
        conn.send(("ready", None))
    except Exception as exc:  # report instead of dying silently
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
        return
    while True:
        msg, payload = conn.recv()
        if msg == "stop":
            return
        try:
            if msg == "reset":
                ev.reset()
                conn.send(("ok", None))
            elif msg == "solve":
                alpha, sens = payload
                conn.send(("ok", ev.solve_all(alpha, None, sens)))
        except Exception as exc:
            conn.send(("error", f"{type(exc).__name__}: {exc}"))


class InnerPool:
    """All conditions of a subject, solved in ``processes`` worker processes (1: in-process)."""

    def __init__(
        self,
        subject: Subject,
        conditions: Sequence[Condition],
        metrics: Sequence[Phi1],
        config: InnerConfig,
        processes: int = 1,
        *,
        local: InnerEvaluator | None = None,
        seed: tuple[np.ndarray, list[SolveRecord]] | None = None,
    ) -> None:
        """``local``: solve in-process with this evaluator (its warm starts) instead of new
        ones; ``seed``: (α, records) already solved at α, returned by the first evaluations at
        that α instead of solving again (a search restarted from a known point)."""
        self.conditions = list(conditions)
        self.n_solves = 0
        self.seed = seed
        self.processes = max(1, min(int(processes), len(self.conditions)))
        self.note = ""
        if self.processes > 1 and mp.current_process().daemon:
            # e.g. inside a Celery prefork child: daemonic processes cannot have children
            self.note = "running in a daemonic process: conditions solved in-process"
            self.processes = 1
        self.local: InnerEvaluator | None = local
        self.workers: list[tuple[Any, Any, list[int]]] = []
        if local is not None:
            self.processes = 1
            return
        if self.processes == 1:
            self.local = InnerEvaluator(subject, conditions, metrics, config)
            return
        # fork (Linux): the workers inherit the imports and the parent's solver cache, so they
        # start at once; each then uses its own copy of the solver (processes, never threads)
        method = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
        ctx = mp.get_context(method)
        if method == "fork":
            from reachlab.ocp import get_solver

            get_solver(
                config.target, config.nodes, config.energy, max_wall_time=config.max_wall_time
            )
        for k in range(self.processes):
            idx = list(range(k, len(self.conditions), self.processes))
            parent, child = ctx.Pipe()
            proc = ctx.Process(
                target=_worker,
                args=(
                    child,
                    subject,
                    [conditions[i] for i in idx],
                    [metrics[i] for i in idx],
                    config,
                ),
                daemon=True,
            )
            proc.start()
            self.workers.append((proc, parent, idx))
        for _, conn, _ in self.workers:
            self._expect(conn)

    @staticmethod
    def _expect(conn: Any) -> Any:
        try:
            kind, payload = conn.recv()
        except EOFError:  # the worker died (e.g. could not import the main module)
            raise RuntimeError("an inner-loop worker process exited unexpectedly") from None
        if kind == "error":
            raise RuntimeError(f"inner-loop worker failed: {payload}")
        return payload

    def reset(self) -> None:
        if self.local is not None:
            self.local.reset()
        for _, conn, _ in self.workers:
            conn.send(("reset", None))
        for _, conn, _ in self.workers:
            self._expect(conn)

    def evaluate(
        self,
        alpha: np.ndarray,
        should_stop: Callable[[], bool] | None = None,
        sensitivity: bool = False,
    ) -> list[SolveRecord] | None:
        """Records in condition order, or None when ``should_stop`` interrupted the solves."""
        alpha = np.asarray(alpha, dtype=float)
        if self.seed is not None and np.allclose(alpha, self.seed[0], rtol=1e-12, atol=0):
            return list(self.seed[1])
        if self.local is not None:
            records = self.local.solve_all(alpha, should_stop, sensitivity)
        else:
            for _, conn, _ in self.workers:
                conn.send(("solve", (alpha, sensitivity)))
            slots: list[SolveRecord | None] = [None] * len(self.conditions)
            for _, conn, idx in self.workers:
                for i, rec in zip(idx, self._expect(conn), strict=True):
                    slots[i] = rec
            records = [r for r in slots if r is not None]
        if records is not None:
            self.n_solves += sum(r.n_solves for r in records)
        return records

    def close(self) -> None:
        for proc, conn, _ in self.workers:
            with contextlib.suppress(BrokenPipeError, OSError):
                conn.send(("stop", None))
            proc.join(timeout=5)
            if proc.is_alive():
                proc.terminate()
        self.workers.clear()

    def __enter__(self) -> InnerPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
