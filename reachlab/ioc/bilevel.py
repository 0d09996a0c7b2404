"""The paper's bi-level inverse optimal control (Eq. 5, science.md §6).

Outer loop: Py-BOBYQA (a derivative-free trust-region method, the modern CONDOR) over the free
weights; inner loop: the direct OCP of every condition (``reachlab.ioc.inner``).

Parametrisation: α = r ⊙ x with r a re-scaling vector (the paper's, or the sensitivity-based one
of Text S2 §4.2) and x_fixed = 1 for one cost, which removes the scale invariance of C(α).  With
r_i ∝ 1/Ci, x = 1 gives every cost a similar share (the paper's "r-start"), and x is O(1) where
the shares are.  When the fixed cost turns out to have (almost) no share — the free weights run
to the upper bound — it is released and the cost with the largest share is fixed instead, as
the paper prescribes; the search then continues from the point reached.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from reachlab.costs import COST_NAMES, N_COSTS, PAPER_RESCALING
from reachlab.errors import ParameterError
from reachlab.ioc.inner import SolveRecord
from reachlab.ioc.pool import InnerPool

X_MAX = 50.0  # upper bound of the scaled free weights (fixed one = 1): shares down to ~1/X_MAX
RELEASE_SHARE = 0.02  # a fixed cost below this mean share is released (paper: "set it to zero")


class Stopped(Exception):
    """Raised inside the objective when ``should_stop`` asks to end the run."""


@dataclass
class Search:
    """α(x) over the searched costs, one of them fixed at x = 1."""

    searched: list[int]
    fixed: int
    r: np.ndarray  # (8,) re-scaling

    @property
    def free(self) -> list[int]:
        return [i for i in self.searched if i != self.fixed]

    def alpha(self, x: np.ndarray) -> np.ndarray:
        a = np.zeros(N_COSTS)
        a[self.fixed] = self.r[self.fixed]
        a[self.free] = self.r[self.free] * np.asarray(x, dtype=float)
        return a

    def x_of(self, alpha: np.ndarray) -> np.ndarray:
        alpha = np.asarray(alpha, dtype=float)
        ref = alpha[self.fixed] / self.r[self.fixed]
        if ref <= 0:
            raise ParameterError("the fixed cost needs a positive weight")
        return np.clip(alpha[self.free] / self.r[self.free] / ref, 0.0, X_MAX)


@dataclass
class Evaluation:
    alpha: np.ndarray
    phi: float
    records: list[SolveRecord]
    failed: int


@dataclass
class Tracker:
    """Counts, history and the best point over every objective evaluation of a run."""

    pool: InnerPool
    metric: str
    progress: Callable[[dict], None] | None = None
    should_stop: Callable[[], bool] | None = None
    budget: int = 100  # expected evaluations, for the progress fraction
    t0: float = field(default_factory=time.perf_counter)
    history: list[dict[str, Any]] = field(default_factory=list)
    best: Evaluation | None = None
    start_best: Evaluation | None = None  # best of the current start (reset per start)
    evaluations: int = 0
    failed_solves: int = 0
    basin_checks: int = 0
    basin_jumps: int = 0
    worst: dict[str, float] = field(default_factory=dict)
    failures: dict[str, int] = field(default_factory=dict)  # failed inner solves per condition
    label: str = ""

    def penalty(self, name: str) -> float:
        """Φc of a failed solve: clearly worse than anything seen, but finite for BOBYQA."""
        floor = 0.05 if self.metric == "phi1" else 50.0
        if name not in self.worst:
            return 1.0 if self.metric == "phi1" else 1e4
        w = self.worst[name]
        return w + max(abs(w), floor)

    def __call__(self, alpha: np.ndarray, sensitivity: bool = False) -> Evaluation:
        if self.should_stop is not None and self.should_stop():
            raise Stopped
        records = self.pool.evaluate(alpha, self.should_stop, sensitivity)
        if records is None:
            raise Stopped
        phis, failed = [], 0
        for rec in records:
            self.basin_checks += rec.basin_checked
            self.basin_jumps += rec.basin_jump
            if rec.converged and math.isfinite(rec.phi):
                self.worst[rec.name] = max(self.worst.get(rec.name, -math.inf), rec.phi)
                phis.append(rec.phi)
            else:
                failed += 1
                phis.append(max(self.penalty(rec.name), rec.phi if math.isfinite(rec.phi) else 0))
        self.failed_solves += failed
        phi = float(np.mean(phis))
        ev = Evaluation(np.asarray(alpha, dtype=float).copy(), phi, records, failed)
        self.evaluations += 1
        # fewer failed conditions first, then lower Φ: a run where some condition never
        # converges still reports its best (penalised) point instead of nothing
        if self.best is None or (failed, phi) < (self.best.failed, self.best.phi):
            self.best = ev
        if self.start_best is None or (failed, phi) < (self.start_best.failed, self.start_best.phi):
            self.start_best = ev
        for rec in records:
            if not rec.converged:
                self.failures[rec.name] = self.failures.get(rec.name, 0) + 1
        best_phi = None if self.best is None else self.best.phi
        self.history.append(
            {
                "iteration": self.evaluations,
                "phi": phi,
                "best_phi": best_phi,
                "solves": self.pool.n_solves,
                "failed": failed,
                "time_s": time.perf_counter() - self.t0,
                "stage": self.label,
            }
        )
        if self.progress is not None:
            self.progress(
                {
                    "fraction": min(0.99, self.evaluations / max(self.budget, 1)),
                    "message": f"{self.label} evaluation {self.evaluations}: Φ = {phi:.5g}"
                    + (f" ({failed} inner solve(s) failed)" if failed else ""),
                    "iteration": self.evaluations,
                    "phi": best_phi if best_phi is not None else phi,
                }
            )
        return ev


def sensitivity_rescaling(
    tracker: Tracker, searched: Sequence[int], alpha0: np.ndarray
) -> np.ndarray:
    """Text S2 §4.2: r from the gradient of the optimal cost C*(α) at α0.

    By the envelope theorem ∂C*/∂αi = Ci(q*_α), so one solve per condition gives the whole
    gradient (Eq. 7's finite differences converge to it; see the tests).  r_i ∝ 1/(∂C*/∂αi)
    (geometric mean over the conditions), normalised like Table S2 to r(angle jerk) = 10.
    """
    ev = tracker(alpha0)
    grads = np.array([r.costs for r in ev.records if r.converged])
    if len(grads) == 0:
        raise ParameterError("sensitivity re-scaling: no inner solve converged at α0")
    g = np.exp(np.mean(np.log(np.maximum(grads, 1e-300)), axis=0))
    r = np.zeros(N_COSTS)
    r[list(searched)] = 1.0 / np.maximum(g[list(searched)], 1e-12)
    ref = COST_NAMES.index("angle_jerk")
    return r * (10.0 / (1.0 / max(g[ref], 1e-12)))


def _mean_shares(ev: Evaluation) -> np.ndarray:
    return np.mean([r.contributions for r in ev.records], axis=0)


# A bootstrap refit this close to one cost is checked against that cost alone (the fit itself is
# checked against every cost alone, run._vertex_check: one OCP round each; a refit gets one).
VERTEX_SHARE = 0.5
COLD_RETRY = 1.5  # a vertex is solved again cold when its warm Φ is within this of the fit


def dominant_vertex(best: Evaluation, searched: Sequence[int], r: np.ndarray) -> Search | None:
    """The search fixed at ``best``'s dominant cost, whose x = 0 is that cost alone, when that
    cost holds VERTEX_SHARE to 99.9 % of the fit; None otherwise (or with one searched cost)."""
    shares = _mean_shares(best)
    dom = int(np.argmax(shares))
    if shares[dom] < VERTEX_SHARE or shares[dom] > 0.999 or len(searched) < 2:
        return None
    if dom not in searched:
        return None
    return Search(list(searched), dom, r)


def _bobyqa(
    tracker: Tracker,
    search: Search,
    x0: np.ndarray,
    maxfun: int,
    rhobeg: float,
    rhoend: float,
) -> tuple[np.ndarray, str]:
    """One Py-BOBYQA run; returns the best x it saw and a status."""
    import pybobyqa

    n = len(search.free)
    if n == 0:
        tracker(search.alpha(np.zeros(0)))
        return np.zeros(0), "converged"
    x0 = np.clip(np.asarray(x0, dtype=float), 0.0, X_MAX)

    def f(x: np.ndarray) -> float:
        return tracker(search.alpha(x)).phi

    npt = min(2 * n + 1, (n + 1) * (n + 2) // 2)
    rng_state = np.random.get_state()  # Py-BOBYQA's restarts draw from NumPy's global RNG
    np.random.seed(12345)  # reproducible runs, without leaving the caller's RNG changed
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            soln = pybobyqa.solve(
                f,
                x0,
                bounds=(np.zeros(n), np.full(n, X_MAX)),
                npt=npt,
                rhobeg=rhobeg,
                rhoend=rhoend,
                maxfun=maxfun,
                scaling_within_bounds=False,
                do_logging=False,
                # Φ1 is a sum of maxima (kinks) and the inner solves carry solver noise: the
                # noisy-objective mode restarts the model on slow progress instead of creeping
                # along a kink (with all 8 costs: Φ1 1.3 mm instead of 3.4-7.4 mm, bench/ioc.py)
                objfun_has_noise=True,
            )
    finally:
        np.random.set_state(rng_state)
    status = {
        soln.EXIT_SUCCESS: "converged",
        soln.EXIT_MAXFUN_WARNING: "max_evaluations",
        soln.EXIT_SLOW_WARNING: "converged",
    }.get(soln.flag, "converged" if soln.flag >= 0 else f"bobyqa: {soln.msg}")
    x = soln.x if soln.x is not None else x0
    return np.asarray(x, dtype=float), status


def search_from(
    tracker: Tracker,
    search: Search,
    x0: np.ndarray,
    *,
    maxfun: int,
    rhobeg: float,
    rhoend: float,
    auto_fixed: bool,
    restarts: int = 3,
) -> tuple[Search, np.ndarray, str, list[str]]:
    """BOBYQA from x0, restarted from its best point while that still pays off, and releasing
    the fixed cost (once per cost) when it has no share.

    Φ1 is a sum of maxima, so BOBYQA's quadratic model can stall at a kink; a fresh model built
    around the best point (a "hard restart", radius halved each time) often moves on.
    """
    notes: list[str] = []
    released: set[int] = set()
    used0 = tracker.evaluations
    status = "converged"
    x = np.asarray(x0, dtype=float)
    radius, runs = rhobeg, 0
    while True:
        remaining = maxfun - (tracker.evaluations - used0)
        n_free = len(search.free)
        if remaining < 2 * n_free + 2:
            return search, x, "max_evaluations", notes
        before = tracker.start_best.phi if tracker.start_best is not None else math.inf
        # the first run gets half the budget: BOBYQA creeping along a kink of Φ1 is better
        # served by a fresh model in rotated coordinates (below) than by more evaluations
        budget = remaining if runs > 0 or not auto_fixed else max(2 * n_free + 2, remaining // 2)
        x, status = _bobyqa(tracker, search, x, budget, radius, rhoend)
        runs += 1
        ev = tracker.start_best
        if ev is None:
            return search, x, status, notes
        x = search.x_of(ev.alpha)
        if auto_fixed:
            shares = _mean_shares(ev)
            at_bound = n_free > 0 and np.max(x) >= 0.98 * X_MAX
            candidates = [i for i in search.free if i not in released]
            if (shares[search.fixed] < RELEASE_SHARE or at_bound) and candidates:
                new_fixed = max(candidates, key=lambda i: shares[i])
                notes.append(
                    f"fixed cost {COST_NAMES[search.fixed]} had a share of "
                    f"{100 * shares[search.fixed]:.2g} %: released (started at 0), "
                    f"{COST_NAMES[new_fixed]} fixed instead"
                )
                released.add(search.fixed)
                alpha = ev.alpha.copy()
                alpha[search.fixed] = 0.0
                search = Search(search.searched, new_fixed, search.r)
                x, radius = search.x_of(alpha), rhobeg
                continue
        gain = (before - ev.phi) / max(abs(ev.phi), 1e-12)
        if runs > restarts or (runs > 1 and gain < 5e-3):
            return search, x, status, notes
        radius = max(0.5 * radius, 10 * rhoend)
        if auto_fixed:
            # restart with the largest share fixed: BOBYQA's model then lives in other
            # coordinates, where a valley running diagonally to the old ones may be axis-like
            top = max(search.searched, key=lambda i: shares[i])
            if top != search.fixed:
                search = Search(search.searched, top, search.r)
                x, radius = search.x_of(ev.alpha), rhobeg
                notes.append(f"restart {runs}: {COST_NAMES[top]} fixed (largest share)")


def resolve_costs(costs: Sequence[str]) -> list[int]:
    idx = []
    for name in costs:
        key = str(name).strip().lower()
        if key not in COST_NAMES:
            raise ParameterError(f"unknown cost {name!r}; expected one of {', '.join(COST_NAMES)}")
        if COST_NAMES.index(key) not in idx:
            idx.append(COST_NAMES.index(key))
    if not idx:
        raise ParameterError("no cost to search")
    return sorted(idx)


def resolve_fixed(fixed: str, searched: Sequence[int]) -> tuple[int, bool]:
    """(index of the fixed cost, whether it may be swapped automatically)."""
    if fixed in ("auto", "", None):
        acc = COST_NAMES.index("angle_acceleration")
        return (acc if acc in searched else searched[0]), True
    key = fixed.strip().lower()
    if key not in COST_NAMES or COST_NAMES.index(key) not in searched:
        raise ParameterError(f"fixed cost {fixed!r} is not among the searched costs")
    return COST_NAMES.index(key), False


def resolve_rescaling(rescaling: str | Sequence[float] | np.ndarray) -> np.ndarray | str:
    if isinstance(rescaling, str):
        if rescaling == "paper":
            return PAPER_RESCALING.astype(float).copy()
        if rescaling == "sensitivity":
            return "sensitivity"
        raise ParameterError(
            f"re-scaling must be 'paper', 'sensitivity' or a vector, not {rescaling!r}"
        )
    r = np.asarray(rescaling, dtype=float).ravel()
    if r.shape != (N_COSTS,) or np.any(~np.isfinite(r)) or np.any(r <= 0):
        raise ParameterError("a re-scaling vector has 8 positive finite entries")
    return r


def starting_points(n_free: int, starts: int, seed: int) -> list[np.ndarray]:
    """The r-start (x = 1) and random non-negative starts (paper: 'random non-negative values')."""
    rng = np.random.default_rng(seed)
    pts = [np.ones(n_free)]
    pts += [rng.uniform(0.0, 3.0, n_free) for _ in range(max(0, starts - 1))]
    return pts


def stability_report(starts: list[dict[str, Any]]) -> dict[str, Any]:
    ok = [s for s in starts if s.get("phi") is not None]
    if len(ok) < 2:
        return {"starts": len(starts), "compared": len(ok)}
    shares = np.array([[v for v in s["mean_contributions"].values()] for s in ok])
    phis = np.array([s["phi"] for s in ok])
    spread = 100 * (shares.max(axis=0) - shares.min(axis=0))
    best = float(phis.min())
    return {
        "starts": len(starts),
        "compared": len(ok),
        "phi_min": best,
        "phi_max": float(phis.max()),
        "phi_rel_spread": float((phis.max() - best) / max(abs(best), 1e-12)),
        "contribution_spread_pp": float(spread.max()),
        "contribution_spread_pp_by_cost": dict(
            zip(ok[0]["mean_contributions"].keys(), spread.tolist(), strict=True)
        ),
        # Within 5 percentage points and 10 % of the best Φ: the answer does not hinge on the start.
        "stable": bool(spread.max() <= 5.0 and (phis.max() - best) <= 0.1 * abs(best)),
    }
