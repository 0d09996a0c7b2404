"""The inner loop: direct OCPs of every condition for one weight vector α.

An ``InnerEvaluator`` owns one OCP solver (``reachlab.ocp.get_solver``, built once per process)
and the warm starts of its conditions; ``reachlab.ioc.pool`` runs evaluators in worker processes.

Each condition is warm-started from the archived solution whose weight direction is nearest to
the new α (the outer search jumps between the points of its model, so the last solve is often
not the nearest).  The inner solve must behave as a function of α: energy has local optima, so a
warm start can land in another basin and make Φ jump.  When the condition's Φ moves by more than
a tolerance from that neighbour's (or the warm solve fails), the condition is solved again from
the solver's standard start and the solution with the lower OCP cost C(α) is kept.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from reachlab.arm import Subject
from reachlab.ioc.conditions import Condition, plan_alike
from reachlab.ioc.measured import Matched, Nuisance, prediction
from reachlab.ioc.metrics import Phi1
from reachlab.modes import Energy, Target


@dataclass(frozen=True)
class InnerConfig:
    target: Target = Target.BAR  # POINT: every condition needs an end point
    nodes: int | None = None
    energy: Energy = Energy.SMOOTH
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

    def __post_init__(self) -> None:  # the words of the CLI and the API, as their types
        object.__setattr__(self, "target", Target.of(self.target))
        object.__setattr__(self, "energy", Energy.of(self.energy))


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


def _fitted(sol: Any, matched: Matched | None = None) -> dict[str, Any]:
    """The planned movement, and with a measured condition, what its measurement gives: the
    features (RP, MV, sIPC, r²) of the measured path, as the recordings' are."""
    f = sol.features if matched is None else matched.measured.features
    out = {
        "t": np.asarray(sol.t).tolist(),
        "hand": np.asarray(sol.hand).tolist(),
        "theta": np.asarray(sol.theta).tolist(),
        "rp": f.rp,
        "mv_deg": f.mv_deg,
        "sipc": f.sipc,
        "joint_coupling_r2": f.joint_coupling_r2,
        "endpoint": {"x": f.end_x, "y": f.end_y},
    }
    if matched is not None:
        m = matched.measured
        out["measured"] = {
            "hand": m.path.tolist(),
            "theta": m.theta.tolist(),
            "duration": m.duration,
            "theta0": m.theta0.tolist(),
            "onset_s": m.onset_s,
            "offset_s": m.offset_s,
            "matched": matched.matched,
            "mismatch": matched.mismatch,
            **matched.nuisance.to_dict(),
        }
    return out


@dataclass
class Archived:
    """A converged inner solve kept for warm starts: its weight direction, solution, Φc, the
    path Φc was scored on, and the nuisance of a measured condition."""

    direction: np.ndarray
    solution: Any
    phi: float
    hand: np.ndarray
    nuisance: Nuisance | None = None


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
        # per condition: the recent converged solves
        self.warm: dict[str, list[Archived]] = {}

    def reset(self) -> None:
        self.warm.clear()

    def archive(self) -> dict[str, list[Archived]]:
        """A copy of the warm-start archive, to start other searches from the same state."""
        return {name: list(entries) for name, entries in self.warm.items()}

    def use_recordings(
        self,
        conditions: Sequence[Condition],
        metrics: Sequence[Phi1],
        archive: dict[str, list[Archived]] | None = None,
        *,
        same_ocps: bool = True,
    ) -> None:
        """Compare with other recordings of the same conditions (e.g. a bootstrap resample of
        the trials), in order.  With ``same_ocps`` their OCPs (start posture, duration, end
        point) must be the current ones, so earlier solutions stay valid; otherwise the
        archive's solves are only warm starts.  The warm-start archive (``archive``, by default
        the current one) is re-scored against the new metrics, so the basin check compares Φ of
        one recording set with Φ of the same set."""
        if [c.name for c in conditions] != [c.name for c in self.conditions]:
            raise ValueError("use_recordings: the conditions must be the same ones, in order")
        if same_ocps and not plan_alike(conditions, self.conditions):
            raise ValueError("use_recordings: the conditions' OCPs changed (same_ocps=False)")
        self.conditions, self.metrics = list(conditions), list(metrics)
        source = self.warm if archive is None else archive
        by_name = {c.name: m for c, m in zip(self.conditions, self.metrics, strict=True)}
        self.warm = {
            name: [dataclasses.replace(e, phi=by_name[name].errors(e.hand).phi) for e in entries]
            for name, entries in source.items()
        }

    def _scale(self, alpha: np.ndarray) -> np.ndarray:
        return np.ones_like(alpha) if self.config.scale is None else np.asarray(self.config.scale)

    def _direction(self, alpha: np.ndarray) -> np.ndarray:
        u = alpha / self._scale(alpha)
        return u / max(float(u.sum()), 1e-300)

    def _nearest(self, name: str, alpha: np.ndarray) -> Archived | None:
        """The archived solve whose weight direction is closest to α (warm start)."""
        entries = self.warm.get(name)
        if not entries:
            return None
        u = self._direction(alpha)
        return min(entries, key=lambda e: float(np.abs(e.direction - u).sum()))

    def _ocp(
        self, alpha: np.ndarray, theta0: np.ndarray, duration: float, end: Any, warm: Any
    ) -> Any:
        sol = self.solver.solve(
            self._floored(alpha), self.subject, theta0, duration, end_point=end, warm_start=warm
        )
        # contributions as of the searched α itself (the floor's share is ~1e-9)
        total = float(np.dot(alpha, sol.costs))
        sol.contributions = alpha * sol.costs / total if total > 0 else sol.contributions
        return sol

    def _solve(
        self, alpha: np.ndarray, cond: Condition, warm: Archived | None
    ) -> tuple[Any, np.ndarray, Matched | None]:
        """The condition's prediction at α: (solution, path to score, match).  A measured
        condition's path is the prediction's measurement, its nuisance matched (``measured``)."""
        from reachlab.ocp import angles_at

        return prediction(
            lambda rest, planned, end, w: self._ocp(alpha, rest, planned, end, w),
            lambda sol, planned, t: angles_at(self.solver, sol, planned, t),
            self.subject, cond, point_target=self.config.target is Target.POINT,
            start=None if warm is None else warm.nuisance,
            warm=None if warm is None else warm.solution,
        )  # fmt: skip

    def solve_condition(
        self, alpha: np.ndarray, cond: Condition
    ) -> tuple[Any, np.ndarray, Matched | None]:
        """A condition's prediction at α outside the search (cold: no archive), as the search
        scores it: (solution, scored path, match)."""
        return self._solve(np.asarray(alpha, dtype=float), cond, None)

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

    def solve_one(self, alpha: np.ndarray, index: int, sensitivity: bool = False) -> SolveRecord:
        cond, metric = self.conditions[index], self.metrics[index]
        start = time.perf_counter()
        warm = self._nearest(cond.name, alpha)
        sol, hand, matched = self._solve(alpha, cond, warm)
        n_solves = int(getattr(sol, "n_solves", 1))
        iterations = int(sol.iterations)
        err = metric.errors(hand)
        checked = jumped = False
        suspicious = warm is not None and abs(err.phi - warm.phi) > max(
            self.config.jump_abs, self.config.jump_rel * abs(warm.phi)
        )
        if warm is not None and self.config.basin_check and (not sol.converged or suspicious):
            checked = True
            cold, cold_hand, cold_match = self._solve(alpha, cond, None)
            n_solves += int(getattr(cold, "n_solves", 1))
            iterations += int(cold.iterations)
            if cold.converged and (not sol.converged or cold.cost < sol.cost * (1 - 1e-6)):
                jumped = sol.converged  # the warm start sat in a worse basin
                sol, hand, matched = cold, cold_hand, cold_match
                err = metric.errors(hand)
        jac = None
        if sol.converged:
            entries = self.warm.setdefault(cond.name, [])
            nuisance = None if matched is None else matched.nuisance
            entries.append(Archived(self._direction(alpha), sol, err.phi, hand, nuisance))
            del entries[: max(0, len(entries) - self.config.archive)]
            if sensitivity:
                jac = self._jacobian(sol, cond, matched)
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
            fitted=_fitted(sol, matched),
            jacobian=jac,
        )

    def _jacobian(self, sol: Any, cond: Condition, matched: Matched | None) -> np.ndarray:
        """d(scored path)/dα.  A measured path is the planned one between its onset and offset:
        its Jacobian is the planned path's at those times, the onset, offset and nuisance held
        (first order in the path; the trust region's ratio test is on the real, measured Φ)."""
        from reachlab.ocp import path_jacobian

        point = self.config.target is Target.POINT
        if matched is None:
            end = cond.end_point if point else None
            return path_jacobian(self.solver, sol, self.subject, cond.theta0, cond.duration, end)
        nu, m = matched.nuisance, matched.measured
        times = np.clip(np.linspace(m.onset_s, m.offset_s, len(m.path)), 0.0, nu.planned)
        return path_jacobian(
            self.solver, sol, self.subject, nu.rest, nu.planned,
            nu.end_point if point else None, times=times,
        )  # fmt: skip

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
