"""How sure are we?  Uncertainty, identifiability and generalisation of a recovered cost mix.

Three questions about one subject's IOC result (``run_ioc``), each answered from the data:

- **Bootstrap over trials** (``bootstrap``): the trials of every condition are resampled with
  replacement (B independent resamples, resample k seeded by ``(seed, k)``), and the fast IOC
  is run again on each, warm-started from the full-data optimum α*.  The OCP's boundary
  conditions (start posture, duration, end point) stay those of the full data: only the
  recordings the metric compares with are resampled.  So the inner solutions at α* are the same
  for every resample and are solved once per process; each resample re-scores them against its
  own trials and its first trust-region step costs no OCP solve.  Reported per cost: the median
  and the percentile interval at ``level`` of the mean contribution, of the normalised weight,
  and of each condition's contribution.
- **Noise floor and indistinguishable mixes** (``profile``).  The floor is the Φ difference
  the data cannot resolve, calibrated by the same bootstrap: on resample b the full-data
  optimum α* plays the truth, and Δ_b = Φ_b(α*) − min_α Φ_b(α) is how much worse than the best
  fit a true mix looks from sampling noise alone; the floor is the ``level``-quantile of Δ_b
  (a bootstrap-calibrated likelihood-ratio-type region), the ⌈(B + 1)·level⌉-th smallest
  (``excess.rank_quantile``: the interpolated quantile covers ≈ 0.83 at B = 10).  Every mix
  with Φ ≤ Φ* + floor is indistinguishable from the optimum.  That is the floor at α*; far
  from α* the Φ difference between a mix and α* moves with the noise to first order, so each
  mix's threshold carries its own noise term (``reachlab.ioc.excess``: the same bootstrap's
  quantile of how much the resampling raises that mix's excess, at α* the floor above).
  The profile minimises and maximises each cost's mean
  contribution over that set on the fast method's local model (paths linear in α through the
  path Jacobian, Φ1 exact on the modelled paths: linear constraints; contributions
  linear-fractional in α with the costs Ci held at their values), then *verifies* every
  proposed extreme with real OCP solves (backtracking towards α* while its real Φ is above the
  threshold) and re-linearises there.  The reported ranges are spanned by verified mixes only.
- **Cross-validation across postures** (``cross_validate``): leave one condition out, fit the
  others (fast method from the standard r-start, so the left-out trials never enter), predict
  the left-out condition, and compare its Φ1 (E_Cart + E_Curv) with each single-cost model's
  and the hybrid's.

- **Confidence intervals and identifiability ranges are kept apart** (``reported_intervals``).
  The forward model measures every prediction as the recordings are measured
  (``reachlab.ioc.measured``), so the trimming's bias is not corrected afterwards: the
  intervals are the bootstrap's percentile intervals at ``level`` (a confidence interval whose
  coverage ``bench/calibration.py`` measures), and the set of mixes the data cannot reject is
  the profile's identifiability range, reported beside them under its own name.  The profile's
  anchors are the pure searched costs and the mixes along their edges judged on the trials
  (``vertex_anchors``).

Resamples, profile directions and folds are independent tasks run in ``processes`` worker
processes (``bootstrap_resample`` is the unit of work a job part runs).
"""

from __future__ import annotations

import dataclasses
import math
import multiprocessing as mp
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np
from scipy.optimize import linprog

from reachlab.arm import Subject
from reachlab.costs import COST_NAMES, MODELS, PAPER_RESCALING
from reachlab.errors import ParameterError
from reachlab.ioc.bilevel import X_MAX, Evaluation, Search, Tracker
from reachlab.ioc.conditions import Condition, resample_conditions
from reachlab.ioc.excess import EXCESS_RULE, ExcessNoise, rank_quantile
from reachlab.ioc.fast import _linear_terms, fast_search_from, lp_rows
from reachlab.ioc.inner import InnerConfig, InnerEvaluator, InnerPool, SolveRecord
from reachlab.ioc.metrics import Phi1, make_metric, time_normalised
from reachlab.ioc.result import IocResult

FLOOR_RULE = (
    "phi_floor = level-quantile (the ⌈(B+1)·level⌉-th of the B values) over bootstrap "
    "resamples b of Φ_b(α*) − min_α Φ_b(α): how much "
    "worse than its best fit the full-data optimum looks on resampled trials"
)


# ---------------------------------------------------------------------------------------------
# shared plumbing


@dataclasses.dataclass(frozen=True)
class Setup:
    """What every task needs to rebuild the fit's search around the full-data optimum."""

    subject: Subject
    conditions: tuple[Condition, ...]
    alpha: np.ndarray  # the full-data optimum, scaled so that x_fixed = 1
    searched: tuple[int, ...]
    fixed: int
    rescaling: np.ndarray
    metric: str = "phi1"
    target: str = "bar"
    nodes: int | None = None
    energy: str = "smooth"

    @classmethod
    def from_result(
        cls,
        subject: Subject,
        conditions: Sequence[Condition],
        result: IocResult,
        *,
        nodes: int | None = None,
        energy: str = "smooth",
    ) -> Setup:
        if result.status == "failed" or not np.isfinite(result.phi):
            raise ParameterError("the IOC result has no optimum to assess (status failed)")
        searched = tuple(sorted(COST_NAMES.index(n) for n in result.searched))
        fixed = COST_NAMES.index(result.fixed)
        r = PAPER_RESCALING.astype(float) if result.rescaling is None else result.rescaling
        r = np.where(np.asarray(r, dtype=float) > 0, r, 1.0)
        search = Search(list(searched), fixed, r)
        alpha = search.alpha(search.x_of(result.weights))
        return cls(
            subject=subject, conditions=tuple(conditions), alpha=alpha, searched=searched,
            fixed=fixed, rescaling=r, metric=result.metric,
            target=str(result.extra.get("target", "bar")), nodes=nodes, energy=energy,
        )  # fmt: skip

    def search(self) -> Search:
        return Search(list(self.searched), self.fixed, self.rescaling)

    def config(self) -> InnerConfig:
        return InnerConfig(
            target=self.target, nodes=self.nodes, energy=self.energy,
            scale=tuple(float(v) for v in self.rescaling), searched=self.searched,
        )  # fmt: skip


def _rescored(records: Sequence[SolveRecord], metrics: Sequence[Phi1]) -> list[SolveRecord]:
    out = []
    for rec, metric in zip(records, metrics, strict=True):
        err = metric.errors(rec.hand)
        out.append(dataclasses.replace(rec, e_cart=err.e_cart, e_curv=err.e_curv, phi=err.phi))
    return out


def _phi(records: Sequence[SolveRecord]) -> float:
    if any(not r.converged for r in records):
        return math.inf
    return float(np.mean([r.phi for r in records]))


def _mean_contributions(records: Sequence[SolveRecord]) -> np.ndarray:
    return np.mean([r.contributions for r in records], axis=0)


# per worker process: one evaluator seeded at α* per setup (keyed by the caller's token), so a
# process that runs many resamples solves the full-data optimum once
_SEEDED: dict[str, tuple[InnerEvaluator, list[SolveRecord], dict]] = {}


def _seeded(token: str, setup: Setup) -> tuple[InnerEvaluator, list[SolveRecord], dict]:
    if token not in _SEEDED:
        _SEEDED.clear()
        metrics = [make_metric(setup.metric, c.paths) for c in setup.conditions]
        ev = InnerEvaluator(setup.subject, setup.conditions, metrics, setup.config())
        records = ev.solve_all(setup.alpha, None, sensitivity=True)
        if records is None:  # only a should_stop returns None; none is passed here
            raise ParameterError("the OCPs of the mix could not be solved")
        _SEEDED[token] = (ev, records, ev.archive())
    return _SEEDED[token]


# per worker process: the noise scorer of one profile (its B × conditions references built
# once, not once per direction), with its value at α* (every direction starts there)
_SCORERS: dict[str, tuple[Callable[[Sequence[np.ndarray]], float], list[float]]] = {}


def _noise_at(
    token: str, noise: ExcessNoise, conditions: Sequence[Condition]
) -> tuple[Callable[[Sequence[np.ndarray]], float], list[float]]:
    if token not in _SCORERS:
        _SCORERS.clear()
        _SCORERS[token] = (noise.scorer(conditions), [])
    return _SCORERS[token]


def _map(fn: Callable[[Any], Any], jobs: Sequence[Any], processes: int,
         on_result: Callable[[int, Any], None] | None = None,
         should_stop: Callable[[], bool] | None = None) -> list[Any]:  # fmt: skip
    """``fn`` over ``jobs`` in worker processes (in-process for 1 or inside a daemonic one)."""
    results: list[Any] = [None] * len(jobs)
    if processes <= 1 or len(jobs) <= 1 or mp.current_process().daemon:
        for i, job in enumerate(jobs):
            if should_stop is not None and should_stop():
                break
            results[i] = fn(job)
            if on_result is not None:
                on_result(i, results[i])
        return results
    method = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
    with ProcessPoolExecutor(min(processes, len(jobs)), mp_context=mp.get_context(method)) as ex:
        futures = {ex.submit(fn, job): i for i, job in enumerate(jobs)}
        from concurrent.futures import as_completed

        for fut in as_completed(futures):
            i = futures[fut]
            results[i] = fut.result()
            if on_result is not None:
                on_result(i, results[i])
            if should_stop is not None and should_stop():
                for f in futures:
                    f.cancel()
                break
    return results


# ---------------------------------------------------------------------------------------------
# 1. bootstrap over trials


def _resample_task(job: tuple) -> dict[str, Any]:
    token, setup, index, seed, max_iterations, radius = job
    return bootstrap_resample(
        setup, index, seed=seed, max_iterations=max_iterations, radius=radius, token=token
    )


def _resample(
    token: str, setup: Setup, index: int, seed: int, max_iterations: int, radius: float
) -> dict[str, Any]:
    t0 = time.perf_counter()
    conds = resample_conditions(setup.conditions, seed, index)
    out = {"index": int(index), **_refit(token, setup, conds, max_iterations, radius)}
    out["min_trials"] = min(len(c.paths) for c in conds)
    out["wall_time_s"] = time.perf_counter() - t0
    return out


def _refit(
    token: str,
    setup: Setup,
    conds: Sequence[Condition],
    max_iterations: int,
    radius: float,
    start: np.ndarray | None = None,
) -> dict[str, Any]:
    """The fast search from α* (or from ``start``, in the same parametrisation; α* still
    counts as a point seen) against other recordings ``conds`` of the same OCPs."""
    ev, seed_records, warm = _seeded(token, setup)
    metrics = [make_metric(setup.metric, c.paths) for c in conds]
    # the same warm-start archive for every refit: a result does not depend on which
    # process ran which resamples before it
    ev.use_recordings(conds, metrics, warm)
    seeded = _rescored(seed_records, metrics)
    pool = InnerPool(setup.subject, conds, metrics, setup.config(), local=ev,
                     seed=(setup.alpha, seeded))  # fmt: skip
    tracker = Tracker(pool, setup.metric)
    search = setup.search()
    _, _, status, notes = fast_search_from(
        tracker, search, metrics, search.x_of(setup.alpha if start is None else start),
        max_iterations=max_iterations, radius=radius, min_radius=2e-3, auto_fixed=True,
    )  # fmt: skip
    best = tracker.best
    assert best is not None  # the seeded evaluation always counts
    phi_at_full = _phi(seeded)
    w = best.alpha / max(float(best.alpha.sum()), 1e-300)
    return {
        "status": "failed" if best.failed else status,
        "phi": best.phi,
        "phi_at_full_optimum": phi_at_full,
        # ≥ 0 by construction: the search starts at α* and keeps its best point
        "phi_gain": max(0.0, phi_at_full - best.phi),
        "weights": best.alpha.tolist(),
        "weights_normalised": w.tolist(),
        "mean_contributions": _mean_contributions(best.records).tolist(),
        "contributions": {r.name: r.contributions.tolist() for r in best.records},
        "iterations": tracker.evaluations,
        "n_solves": pool.n_solves,
        "notes": notes,
    }


def bootstrap_resamples(
    setup: Setup,
    indices: Sequence[int],
    *,
    seed: int = 0,
    processes: int = 1,
    max_iterations: int = 10,
    radius: float = 0.5,
    progress: Callable[[dict], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> list[dict[str, Any]]:
    """Run the resamples ``indices`` (the unit of work of a job part); resample k is the same
    whichever process or part runs it.  Stopped resamples are left out of the list."""
    token = f"{id(setup)}-{time.time_ns()}"
    jobs = [(token, setup, int(k), seed, max_iterations, radius) for k in indices]
    done = [0]

    def report(_: int, res: dict) -> None:
        done[0] += 1
        if progress is not None:
            progress(
                {
                    "fraction": done[0] / len(jobs),
                    "message": f"bootstrap resample {res['index']}: Φ = {res['phi']:.5g} "
                    f"({done[0]}/{len(jobs)})",
                    "resample": res["index"],
                }
            )

    try:
        out = _map(_resample_task, jobs, processes, report, should_stop)
    finally:
        _SEEDED.pop(token, None)
    return [r for r in out if r is not None]


def _interval(values: np.ndarray, level: float) -> dict[str, float]:
    lo, med, hi = np.quantile(values, [(1 - level) / 2, 0.5, (1 + level) / 2])
    return {"median": float(med), "low": float(lo), "high": float(hi)}


def expanded_level(level: float, n: int | None) -> float:
    """The percentile level of the expanded percentile interval (Hesterberg 2015): a
    bootstrap of n trials sees their spread with divisor n, not n − 1, and a normal tail, not
    Student's; the percentiles taken are Φ(±√(n/(n−1)) t_{n−1}) instead of ``level``'s.  At
    n = 5 and level 0.9: 0.983; at n = 20: 0.918."""
    if n is None or n < 2:
        return level
    from scipy.stats import norm
    from scipy.stats import t as student

    z = math.sqrt(n / (n - 1)) * float(student.ppf((1 + level) / 2, n - 1))
    return float(2 * norm.cdf(z) - 1)


def summarise_bootstrap(
    resamples: Sequence[dict[str, Any]], level: float = 0.9, requested: int | None = None
) -> dict[str, Any]:
    """The ``"uncertainty"`` report from resample results (any order, from any parts)."""
    if not 0 < level < 1:
        raise ParameterError(f"level must be in (0, 1), not {level}")
    ok = sorted((r for r in resamples if r["status"] != "failed"), key=lambda r: r["index"])
    out: dict[str, Any] = {
        "bootstrap": len(resamples) if requested is None else int(requested),
        "completed": len(resamples),
        "used": len(ok),
        "failed": len(resamples) - len(ok),
        "level": level,
        "status": "complete" if requested in (None, len(resamples)) else "partial",
    }
    if not ok:
        out["status"] = "failed"
        return out
    contrib = np.array([r["mean_contributions"] for r in ok])
    weights = np.array([r["weights_normalised"] for r in ok])
    # the fewest trials of a condition sets the small-sample expansion of the percentiles
    sizes = [r["min_trials"] for r in ok if r.get("min_trials") is not None]
    pct = expanded_level(level, min(sizes) if sizes else None)
    out["percentile_level"] = pct
    out["contributions"] = {n: _interval(contrib[:, i], pct) for i, n in enumerate(COST_NAMES)}
    out["weights"] = {n: _interval(weights[:, i], pct) for i, n in enumerate(COST_NAMES)}
    out["by_condition"] = {
        c: {
            n: _interval(np.array([r["contributions"][c][i] for r in ok]), pct)
            for i, n in enumerate(COST_NAMES)
        }
        for c in ok[0]["contributions"]
    }
    gains = np.array([r["phi_gain"] for r in ok])
    at_full = np.array([r["phi_at_full_optimum"] for r in ok])
    out["phi"] = _interval(np.array([r["phi"] for r in ok]), level)
    out["phi_at_full_optimum_sd"] = float(at_full.std(ddof=1)) if len(ok) > 1 else 0.0
    # the rank quantile: an interpolated one under-covers at the small B of a quick run
    out["phi_floor"] = rank_quantile(gains, level)
    out["phi_floor_rule"] = FLOOR_RULE
    out["notes"] = []
    phi_star = float(np.median(at_full))
    if np.median(gains) > 0.25 * phi_star:
        # most resamples fit their own trials far better than α* does: the full-data search
        # probably stopped short of the optimum, and the floor and intervals reflect that
        out["notes"].append(
            f"the resamples improve on the full-data optimum by a median {np.median(gains):.3g} "
            f"(Φ at it {phi_star:.3g}): the full-data fit is likely not at the optimum"
        )
    out["n_solves"] = int(sum(r["n_solves"] for r in resamples))
    return out


def bootstrap(
    subject: Subject,
    conditions: Sequence[Condition],
    result: IocResult,
    n_resamples: int,
    *,
    level: float = 0.9,
    seed: int = 0,
    processes: int = 1,
    nodes: int | None = None,
    energy: str = "smooth",
    max_iterations: int = 10,
    progress: Callable[[dict], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> dict[str, Any]:
    """B bootstrap resamples of ``result``'s fit and their summary (see the module docstring)."""
    if n_resamples < 2:
        raise ParameterError("the bootstrap needs at least 2 resamples")
    t0 = time.perf_counter()
    setup = bootstrap_setup(subject, conditions, result, nodes=nodes, energy=energy)
    # bootstrap_resample over the indices, in processes
    res = bootstrap_resamples(
        setup, range(n_resamples), seed=seed, processes=processes,
        max_iterations=max_iterations, progress=progress, should_stop=should_stop,
    )  # fmt: skip
    out = aggregate_bootstrap(res, level=level, requested=n_resamples, seed=seed)
    out["wall_time_s"] = time.perf_counter() - t0
    return out


# ---------------------------------------------------------------------------------------------
# 2. profile of the indistinguishable mixes


def _share_model(records: Sequence[SolveRecord], search: Search, cost: int, x: np.ndarray):
    """Mean share of ``cost`` at x with every Ci held at the records' values, and its gradient."""
    r = search.r
    free = search.free
    value, grad = 0.0, np.zeros(len(free))
    for rec in records:
        c = rec.costs
        den = r[search.fixed] * c[search.fixed] + float(np.sum(r[free] * x * c[free]))
        num = r[cost] * c[cost] * (1.0 if cost == search.fixed else x[free.index(cost)])
        dden = r[free] * c[free]
        dnum = np.zeros(len(free))
        if cost != search.fixed:
            dnum[free.index(cost)] = r[cost] * c[cost]
        den = max(den, 1e-300)
        value += num / den
        grad += (dnum * den - num * dden) / den**2
    return value / len(records), grad / len(records)


def _profile_lp(
    ev: Evaluation,
    search: Search,
    metrics: Sequence[Phi1],
    x0: np.ndarray,
    cost: int,
    sign: float,
    threshold: float,
    radius: float,
) -> tuple[np.ndarray, bool]:
    """On the local model around ``ev``: extremise the share of ``cost`` (sign −1: minimise)
    subject to Φ1 ≤ threshold, within the box |x − x0| ≤ radius.  Sequential LP on the
    linear-fractional share; returns (x, whether the box limited it)."""
    terms = _linear_terms(ev, search, list(metrics))
    n, nc = len(x0), len(terms)
    lo = np.maximum(0.0, x0 - radius)
    hi = np.minimum(X_MAX, x0 + radius)
    rows, rhs = lp_rows(terms, n, np.maximum(x0 - lo, hi - x0))
    phi_row = np.concatenate([np.zeros(n), np.full(2 * nc, 1.0 / nc)])
    a_ub = np.vstack([rows, phi_row[None]])
    b_ub = np.concatenate([rhs, [threshold]])
    bounds = [(lo[i] - x0[i], hi[i] - x0[i]) for i in range(n)] + [(0, None)] * (2 * nc)
    x, best = x0.copy(), _share_model(ev.records, search, cost, x0)[0]
    for _ in range(8):
        _, g = _share_model(ev.records, search, cost, x)
        objective = np.concatenate([-sign * g, np.zeros(2 * nc)])
        res = linprog(objective, A_ub=a_ub, b_ub=b_ub, bounds=bounds, method="highs")
        if res.status != 0:
            break
        cand = x0 + res.x[:n]
        val = _share_model(ev.records, search, cost, cand)[0]
        if sign * (val - best) <= 1e-6:
            break
        x, best = cand, val
    at_box = bool(np.any((np.abs(x - lo) < 1e-9) & (lo > 0)) or np.any(np.abs(x - hi) < 1e-9))
    return x, at_box


def _profile_task(job: tuple) -> dict[str, Any]:
    token, setup, cost, sign, shared, noise, rounds, radius = job
    ev0, records0, warm = _seeded(token, setup)
    metrics = [Phi1(c.paths) for c in setup.conditions]
    scorer, at_star = (None, []) if noise is None else _noise_at(token, noise, setup.conditions)

    def threshold_at(records: Sequence[SolveRecord]) -> float:
        """Φ* + the shared floor + this mix's own noise term (``reachlab.ioc.excess``)."""
        return shared + (0.0 if scorer is None else scorer([r.hand for r in records]))

    ev0.use_recordings(setup.conditions, metrics, warm)  # every direction from the same state
    # parametrise so that the extreme sits on a bound of x: to maximise a share, fix that cost
    # (the others can go to 0); to minimise it, fix the largest other share (it can go to 0)
    # (the fixed cost needs a positive weight at α*: otherwise the fit's fixed cost stays)
    shares = _mean_contributions(records0)
    others = [j for j in setup.searched if j != cost and setup.alpha[j] > 0]
    if sign > 0:
        fixed = cost if setup.alpha[cost] > 0 else setup.fixed
    else:
        fixed = max(others, key=lambda j: shares[j]) if others else setup.fixed
    search = Search(list(setup.searched), fixed, setup.rescaling)
    x_star = search.x_of(setup.alpha)
    current = Evaluation(setup.alpha, _phi(records0), records0, 0)
    x_cur = x_star
    solves = 0
    if scorer is not None and not at_star:
        at_star.append(threshold_at(records0))  # the same α* for every direction
    visited = [(x_cur, current, at_star[0] if at_star else threshold_at(records0))]
    for _ in range(rounds):
        # the local model's constraint uses the threshold of the last verified mix (the noise
        # term grows away from α*); each proposal is then judged by its own
        x_new, at_box = _profile_lp(
            current, search, metrics, x_cur, cost, sign, visited[-1][2], radius
        )
        if np.max(np.abs(x_new - x_cur)) < 1e-6:
            break
        accepted = None
        for _ in range(4):  # verify on real solves, backtracking towards the last verified mix
            recs = ev0.solve_all(search.alpha(x_new), None, sensitivity=True)
            solves += 1
            phi = math.inf if recs is None else _phi(recs)
            if recs is not None and phi <= (limit := threshold_at(recs)):
                accepted = Evaluation(search.alpha(x_new), phi, recs, 0)
                break
            x_new = x_cur + 0.5 * (x_new - x_cur)
        if accepted is None:
            radius *= 0.5
            continue
        x_cur, current = x_new, accepted
        visited.append((x_cur, current, limit))
        if at_box:
            radius *= 2.0
    shares = [_mean_contributions(e.records) for _, e, _ in visited]
    k = int(np.argmax([sign * s[cost] for s in shares]))
    ext = visited[k][1]
    w = ext.alpha / max(float(ext.alpha.sum()), 1e-300)
    return {
        "cost": cost,
        "sign": sign,
        "value": float(shares[k][cost]),
        "phi": ext.phi,
        "mean_contributions": shares[k].tolist(),
        "weights_normalised": w.tolist(),
        "weights": ext.alpha.tolist(),
        "rounds": solves,
        # every verified mix is in the set: the ranges are taken over all of them
        "visited": [
            {
                "mean_contributions": sh.tolist(),
                "weights": e.alpha.tolist(),
                "phi": e.phi,
                "threshold": limit,
            }
            for sh, (_, e, limit) in zip(shares, visited, strict=True)
        ],
    }


def profile(
    subject: Subject,
    conditions: Sequence[Condition],
    result: IocResult,
    phi_floor: float,
    *,
    processes: int = 1,
    rounds: int = 3,
    radius: float = 1.0,
    nodes: int | None = None,
    energy: str = "smooth",
    anchors: Sequence[dict[str, Any]] = (),
    noise: ExcessNoise | None = None,
    progress: Callable[[dict], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> dict[str, Any]:
    """The ``"identifiability"`` report: the range of each cost's mean contribution over the
    mixes with Φ1 ≤ Φ1* + ``phi_floor`` + noise(α) (see the module docstring).  Φ1 only.
    ``noise``: each mix's own noise term (``reachlab.ioc.excess``); without it noise(α) = 0
    and ``phi_floor`` is the whole floor.  ``anchors``: mixes already solved elsewhere
    (``{"weights", "phi", "mean_contributions"[, "noise"]}``, Φ1 against these conditions'
    trials: ``vertex_anchors``' points); those under their threshold are verified members of the
    set too, reached without the local steps travelling there."""
    if result.metric != "phi1":
        raise ParameterError("the profile is defined on Φ1 (E_Cart + E_Curv): fit with phi1")
    if not (math.isfinite(phi_floor) and phi_floor >= 0):
        raise ParameterError(f"phi_floor must be a finite value >= 0, not {phi_floor}")
    t0 = time.perf_counter()
    setup = Setup.from_result(subject, conditions, result, nodes=nodes, energy=energy)
    token = f"{id(setup)}-{time.time_ns()}"
    shared = float(result.phi) + phi_floor
    at_optimum = 0.0 if noise is None else noise.at_optimum
    threshold = shared + at_optimum  # at α*
    jobs = [
        (token, setup, i, sign, shared, noise, rounds, radius)
        for i in setup.searched
        for sign in (-1.0, 1.0)
    ]
    done = [0]

    def report(_: int, res: dict) -> None:
        done[0] += 1
        if progress is not None:
            progress({"fraction": done[0] / len(jobs),
                      "message": f"profile {COST_NAMES[res['cost']]} "
                                 f"{'min' if res['sign'] < 0 else 'max'}"})  # fmt: skip

    try:
        tasks = _map(_profile_task, jobs, processes, report, should_stop)
    finally:
        _SEEDED.pop(token, None)
        _SCORERS.pop(token, None)
    base = result.mean_contributions()
    points = [v for t in tasks if t is not None for v in t["visited"]]
    within = [
        {**a, "threshold": shared + (float(a["noise"]) if noise is not None else 0.0)}
        for a in anchors
        if math.isfinite(a["phi"]) and (noise is None or "noise" in a)
    ]
    within = [a for a in within if a["phi"] <= a["threshold"]]
    points += within
    out: dict[str, Any] = {}
    for i, name in enumerate(COST_NAMES):
        if i not in setup.searched:
            out[name] = {"min": 0.0, "max": 0.0, "searched": False}
            continue
        entry: dict[str, Any] = {"searched": True, "optimum": float(base[i])}
        for sign, key in ((-1.0, "min"), (1.0, "max")):
            # the extreme over every verified mix of every direction's search
            t = max(points, key=lambda v: sign * v["mean_contributions"][i], default=None)
            if t is None or sign * (t["mean_contributions"][i] - base[i]) <= 0:
                t = None
            entry[key] = float(base[i] if t is None else t["mean_contributions"][i])
            if t is not None:
                delta = np.asarray(t["mean_contributions"]) - base
                # the cost that took up (or gave up) the share: the one moving most the other way
                others = [j for j in setup.searched if j != i]
                trade = max(others, key=lambda j: -np.sign(delta[i]) * delta[j]) if others else i
                entry[f"{key}_mix"] = dict(zip(COST_NAMES, t["mean_contributions"], strict=True))
                entry[f"{key}_weights"] = dict(zip(COST_NAMES, t["weights"], strict=True))
                entry[f"{key}_phi"] = t["phi"]
                entry[f"{key}_threshold"] = t.get("threshold", threshold)
                entry[f"{key}_trades_with"] = (
                    COST_NAMES[trade] if abs(delta[i]) > 1e-3 and others else None
                )
        out[name] = entry
    out["phi_floor"] = float(phi_floor) + at_optimum  # at α*
    out["phi_optimum"] = float(result.phi)
    out["phi_threshold"] = threshold
    out["phi_floor_rule"] = FLOOR_RULE if noise is None else EXCESS_RULE
    if noise is not None:
        # the largest threshold of a mix in the set: the noise term grows away from α*
        out["phi_threshold_max"] = max([threshold, *(float(v["threshold"]) for v in points)])
    out["method"] = (
        "local path model (path Jacobian) with the linearised Φ1 ≤ threshold, every extreme "
        "verified by real OCP solves"
    )
    out["status"] = "complete" if all(t is not None for t in tasks) else "stopped"
    out["anchors"] = len(anchors)
    out["anchors_within"] = len(within)
    out["verification_rounds"] = int(sum(t["rounds"] for t in tasks if t is not None))
    out["wall_time_s"] = time.perf_counter() - t0
    return out


# ---------------------------------------------------------------------------------------------
# 3. cross-validation across postures


def _predict(
    subject: Subject, cond: Condition, alpha: np.ndarray, target: str, nodes: int | None,
    energy: str,
) -> dict[str, Any]:  # fmt: skip
    from reachlab.ocp import get_solver

    solver = get_solver(target=target, nodes=nodes, energy=energy)
    end = cond.end_point if target == "point" else None
    sol = solver.solve(np.asarray(alpha, dtype=float), subject, cond.theta0, cond.duration,
                       end_point=end)  # fmt: skip
    if not sol.converged:
        return {"phi": None, "e_cart": None, "e_curv": None, "converged": False}
    err = Phi1(cond.paths).errors(time_normalised(sol.t, sol.hand))
    return {"phi": err.phi, "e_cart": err.e_cart, "e_curv": err.e_curv, "converged": True}


def _fold_task(job: tuple) -> dict[str, Any]:
    subject, conditions, k, options, models = job
    from reachlab.ioc.run import run_ioc

    left = conditions[k]
    train = [c for i, c in enumerate(conditions) if i != k]
    fit = run_ioc(subject, train, method="fast", processes=1, **options)
    target = str(fit.extra.get("target", options.get("target", "bar")))
    nodes, energy = options.get("nodes"), options.get("energy", "smooth")
    out: dict[str, Any] = {"fit_status": fit.status, "fit_phi": fit.phi}
    if fit.status == "failed":
        out.update(phi=None, e_cart=None, e_curv=None, converged=False)
    else:
        out.update(_predict(subject, left, fit.weights, target, nodes, energy))
    out["weights_normalised"] = fit.named(fit.weights_normalised)
    out["mean_contributions"] = fit.named(fit.mean_contributions())
    singles = {m: _predict(subject, left, MODELS[m], target, nodes, energy) for m in models}
    out["single_cost_phi"] = {m: v["phi"] for m, v in singles.items()}
    out["single_cost_e_cart"] = {m: v["e_cart"] for m, v in singles.items()}
    out["single_cost_e_curv"] = {m: v["e_curv"] for m, v in singles.items()}
    ranked = sorted((v, m) for m, v in out["single_cost_phi"].items() if v is not None)
    out["best_single_cost"] = ranked[0][1] if ranked else None
    out["fit_beats_every_single_cost"] = bool(
        out["phi"] is not None and ranked and out["phi"] <= ranked[0][0] * (1 + 1e-6)
    )
    out["n_solves"] = fit.n_solves + 1 + len(models)
    return out


def cross_validate(
    subject: Subject,
    conditions: Sequence[Condition],
    *,
    costs: Sequence[str] = COST_NAMES,
    metric: str = "phi1",
    target: str = "bar",
    nodes: int | None = None,
    energy: str = "smooth",
    max_evaluations: int | None = None,
    models: Sequence[str] = ("hybrid", *COST_NAMES),
    processes: int = 1,
    progress: Callable[[dict], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> dict[str, Any]:
    """Leave each condition out in turn: ``{condition: {"phi", "e_cart", "e_curv",
    "single_cost_phi": {model: Φ1}, ...}}`` for the left-out condition (Φ1 whatever the
    fitting metric).  Needs at least two conditions."""
    if len(conditions) < 2:
        raise ParameterError("cross-validation needs at least two conditions (postures)")
    unknown = [m for m in models if m not in MODELS]
    if unknown:
        raise ParameterError(f"unknown model(s) {unknown}; expected some of {list(MODELS)}")
    options = {
        "costs": list(costs), "metric": metric, "target": target, "nodes": nodes,
        "energy": energy, "max_evaluations": max_evaluations,
    }  # fmt: skip
    jobs = [(subject, list(conditions), k, options, tuple(models)) for k in range(len(conditions))]

    def report(i: int, _: dict) -> None:
        if progress is not None:
            progress({"fraction": 1.0, "message": f"cross-validation: {conditions[i].name} done"})

    folds = _map(_fold_task, jobs, processes, report, should_stop)
    return {c.name: f for c, f in zip(conditions, folds, strict=True) if f is not None}


def cross_validation_summary(cv: dict[str, Any]) -> dict[str, Any]:
    """Over the left-out conditions: mean Φ1 of the fit and of each model, and the wins."""
    folds = [f for f in cv.values() if isinstance(f, dict) and "single_cost_phi" in f]
    if not folds:
        return {}
    models = list(folds[0]["single_cost_phi"])

    def mean(vals: list) -> float | None:
        v = [x for x in vals if x is not None]
        return float(np.mean(v)) if len(v) == len(vals) else None

    return {
        "fit_mean_phi": mean([f["phi"] for f in folds]),
        "model_mean_phi": {m: mean([f["single_cost_phi"][m] for f in folds]) for m in models},
        "fit_wins": int(sum(f["fit_beats_every_single_cost"] for f in folds)),
        "folds": len(folds),
    }


# ---------------------------------------------------------------------------------------------
# 4. anchors across the simplex, and the reported intervals

INTERVAL_RULE = (
    "low/high = the bootstrap's expanded percentile interval at the stated level (Hesterberg "
    "2015: percentiles at percentile_level, widened for the few trials per condition; a "
    "confidence interval of the sampling spread of the trials; the forward model measures "
    "predictions as the "
    "recordings are, so no processing bias is added); the mixes the data cannot reject are "
    "the identifiability ranges, reported apart and never merged into it"
)
ANCHOR_RULE = (
    "; every pure searched cost and the mixes along its edges (scanned by plain solves) are "
    "judged on these trials: those under their threshold count as verified members of the set "
    "(anchors), found without the profile's local steps travelling across the simplex"
)

# rescaled weights of one other searched cost along each edge scanned from a vertex (x = 1 gives
# it about the contribution of the vertex's cost: shares ≈ 20, 45, 70, 90 %)
VERTEX_SCAN_X = (0.3, 1.0, 3.0, 10.0)


def _anchor_task(job: tuple) -> dict[str, Any]:
    token, setup, cost, noise = job
    scorer = None if noise is None else noise.scorer(setup.conditions)
    points: list[dict[str, Any]] = []
    solves = 0
    try:
        ev, _, _ = _seeded(token, setup)
        search = setup.search()

        def judged(x: np.ndarray) -> float:
            nonlocal solves
            alpha = search.alpha(x)
            recs = ev.solve_all(alpha)
            solves += len(setup.conditions)
            if recs is None or not all(r.converged for r in recs):
                return math.inf
            point = {"weights": alpha.tolist(), "phi": _phi(recs),
                     "mean_contributions": _mean_contributions(recs).tolist()}  # fmt: skip
            if scorer is not None:
                point["noise"] = scorer([r.hand for r in recs])
            points.append(point)
            return point["phi"]

        phi_v = judged(np.zeros(len(search.free)))
        for j in range(len(search.free)):
            previous = phi_v
            for xu in VERTEX_SCAN_X:
                x = np.zeros(len(search.free))
                x[j] = xu
                phi = judged(x)
                if not phi < previous:  # this edge stopped descending: the next one
                    break
                previous = phi
    finally:
        _SEEDED.pop(token, None)
    return {"cost": COST_NAMES[cost], "points": points, "n_solves": solves}


NOT_IDENTIFIABLE_SPAN = 0.5  # a contribution range this wide says the data cannot tell


def not_identifiable(ident: dict[str, Any]) -> list[dict[str, Any]]:
    """The searched costs whose identifiability range spans NOT_IDENTIFIABLE_SPAN or more:
    ``[{"cost", "min", "max", "trades_with"}]`` (what the CLI and the dashboard say in words)."""
    out = []
    for name in COST_NAMES:
        r = ident.get(name)
        wide = isinstance(r, dict) and r.get("searched") and r["max"] - r["min"]
        if wide and wide >= NOT_IDENTIFIABLE_SPAN:
            trade = r.get("min_trades_with") or r.get("max_trades_with")
            out.append({"cost": name, "min": r["min"], "max": r["max"], "trades_with": trade})
    return out


def vertex_anchors(
    subject: Subject,
    conditions: Sequence[Condition],
    result: IocResult,
    *,
    processes: int = 1,
    nodes: int | None = None,
    energy: str = "smooth",
    noise: ExcessNoise | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> dict[str, Any]:
    """Every pure searched cost and the mixes along its edges, judged on the subject's trials
    (``profile``'s anchors): ``{"points": [{"weights", "phi", "mean_contributions", "noise"}],
    "n_solves", "wall_time_s"}``.  The pure costs are the mixes no other one offsets; a local
    profile step from α* need not reach one the data cannot reject.  The vertices run in
    ``processes``."""
    t0 = time.perf_counter()
    base = Setup.from_result(subject, conditions, result, nodes=nodes, energy=energy)
    jobs = []
    for v in base.searched:
        alpha = np.zeros(len(COST_NAMES))
        alpha[v] = base.rescaling[v]
        setup = dataclasses.replace(base, alpha=alpha, fixed=v)
        jobs.append((f"vertex{v}-{id(base)}-{time.time_ns()}", setup, v, noise))
    tasks = [t for t in _map(_anchor_task, jobs, processes, None, should_stop) if t is not None]
    return {
        "points": [p for t in tasks for p in t["points"]],
        "n_solves": int(sum(t["n_solves"] for t in tasks)),
        "wall_time_s": time.perf_counter() - t0,
    }


def _named(v: np.ndarray) -> dict[str, float]:
    return {n: float(x) for n, x in zip(COST_NAMES, v, strict=True)}


def reported_intervals(uncertainty: dict[str, Any]) -> dict[str, Any]:
    """The ``"uncertainty"`` report with its rule stated: the intervals are the bootstrap's
    percentile intervals at ``level`` (``INTERVAL_RULE``), nothing merged into them."""
    if "contributions" not in uncertainty:
        return uncertainty
    out = dict(uncertainty)
    out["interval_rule"] = INTERVAL_RULE
    out["interval_kind"] = "confidence"
    return out


# ---------------------------------------------------------------------------------------------
# all three, as the CLI and the study run them

DEFAULT_PROFILE_BOOTSTRAP = 20  # resamples run for the Φ floor when a profile is asked alone
# the parameters of ``assess`` are named as the job parameters and shadow these
_bootstrap, _profile, _cross_validate = bootstrap, profile, cross_validate


def after_bootstrap(
    subject: Subject,
    conditions: Sequence[Condition],
    result: IocResult,
    uncertainty: dict[str, Any],
    *,
    profile: bool = False,
    vertices: bool = True,
    processes: int = 1,
    nodes: int | None = None,
    energy: str = "smooth",
    progress: Callable[[dict], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> dict[str, Any]:
    """What follows an aggregated bootstrap (``assess`` and a service's aggregate part run the
    same): with ``profile`` the identifiability profile (each mix judged with its own noise
    term; with ``vertices`` the pure searched costs and their edges as anchors,
    ``vertex_anchors``), and the reported intervals: ``{"uncertainty": ...,
    "identifiability": ...}``."""
    out: dict[str, Any] = {"uncertainty": dict(uncertainty)}
    unc = out["uncertainty"]
    if profile:
        floor = unc.get("phi_floor")
        if floor is None:
            out["identifiability"] = {"status": "failed", "reason": "no bootstrap resample"}
        else:
            # each mix's own noise term (reachlab.ioc.excess); at α* it is ``floor``
            noise = ExcessNoise.from_uncertainty(unc, result.phi)
            anchors: list[dict[str, Any]] = []
            if vertices:
                if progress is not None:
                    progress({"fraction": 0.0, "message": "the pure costs and their edges"})
                anchors = vertex_anchors(
                    subject, conditions, result, processes=processes, nodes=nodes,
                    energy=energy, noise=noise, should_stop=should_stop,
                )["points"]  # fmt: skip
            ident = _profile(
                subject, conditions, result, 0.0 if noise else floor,
                processes=processes, nodes=nodes, energy=energy, anchors=anchors, noise=noise,
                progress=progress, should_stop=should_stop,
            )  # fmt: skip
            ident["phi_floor_noise"] = float(floor)  # at α*
            ident["noise_per_mix"] = noise is not None
            ident["phi_floor_rule"] = (EXCESS_RULE if noise else FLOOR_RULE) + (
                ANCHOR_RULE if vertices else ""
            )
            ident["not_identifiable"] = not_identifiable(ident)
            out["identifiability"] = ident
    if "contributions" in unc:
        out["uncertainty"] = reported_intervals(unc)
    return out


def assess(
    subject: Subject,
    conditions: Sequence[Condition],
    result: IocResult,
    *,
    bootstrap: int = 0,
    level: float = 0.9,
    profile: bool = False,
    cross_validate: bool = False,
    seed: int = 0,
    processes: int = 1,
    ioc_options: dict[str, Any] | None = None,
    progress: Callable[[dict], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> dict[str, Any]:
    """``{"uncertainty", "identifiability", "cross_validation"}`` as asked (a profile without a
    bootstrap runs ``DEFAULT_PROFILE_BOOTSTRAP`` resamples for its floor): confidence intervals
    and identifiability ranges, each under its own name (``reported_intervals``)."""
    opts = dict(ioc_options or {})
    nodes, energy = opts.get("nodes"), opts.get("energy", "smooth")
    out: dict[str, Any] = {}
    if profile and not bootstrap:
        bootstrap = DEFAULT_PROFILE_BOOTSTRAP
    if bootstrap:
        out["uncertainty"] = _bootstrap(
            subject, conditions, result, int(bootstrap), level=level, seed=seed,
            processes=processes, nodes=nodes, energy=energy, progress=progress,
            should_stop=should_stop,
        )  # fmt: skip
        out.update(
            after_bootstrap(
                subject, conditions, result, out["uncertainty"], profile=profile,
                processes=processes, nodes=nodes, energy=energy, progress=progress,
                should_stop=should_stop,
            )
        )  # fmt: skip
    if cross_validate:
        cv = _cross_validate(
            subject, conditions, costs=list(result.searched), metric=result.metric,
            target=str(result.extra.get("target", "bar")), nodes=nodes, energy=energy,
            max_evaluations=opts.get("max_evaluations"), processes=processes,
            progress=progress, should_stop=should_stop,
        )  # fmt: skip
        out["cross_validation"] = cv
        out["cross_validation_summary"] = cross_validation_summary(cv)
    return out


# ---------------------------------------------------------------------------------------------
# the bootstrap as units of work: one resample per call, then the aggregate (a service's job
# parts run these; ``bootstrap`` runs the same pair, so both give the same numbers for a seed)


def bootstrap_setup(
    subject: Subject,
    conditions: Sequence[Condition],
    result: IocResult,
    *,
    nodes: int | None = None,
    energy: str = "smooth",
) -> Setup:
    """The checked ``Setup`` every resample of ``result``'s fit starts from."""
    if any(len(c.paths) < 2 for c in conditions):
        raise ParameterError("the bootstrap needs at least 2 trials in every condition")
    return Setup.from_result(subject, conditions, result, nodes=nodes, energy=energy)


def bootstrap_resample(
    setup: Setup,
    index: int,
    *,
    seed: int = 0,
    max_iterations: int = 10,
    radius: float = 0.5,
    token: str | None = None,
) -> dict[str, Any]:
    """Resample ``index`` of ``seed`` (the same result in any process).  ``token`` names the
    setup for this process's cache of the full-data solve (one token per fit, e.g. per job):
    a process running several resamples of one fit then solves α* once."""
    if token is not None:
        return _resample(token, setup, int(index), seed, max_iterations, radius)
    own = f"{id(setup)}-{time.time_ns()}"
    try:
        return _resample(own, setup, int(index), seed, max_iterations, radius)
    finally:
        _SEEDED.pop(own, None)


def aggregate_bootstrap(
    resamples: Sequence[dict[str, Any]],
    *,
    level: float = 0.9,
    requested: int | None = None,
    seed: int = 0,
) -> dict[str, Any]:
    """The ``"uncertainty"`` report from ``bootstrap_resample`` results (any order); fewer than
    ``requested`` makes its status "partial"."""
    out = summarise_bootstrap(resamples, level, requested=requested)
    out["seed"] = seed
    out["resamples"] = [
        {k: r[k] for k in ("index", "status", "phi", "phi_gain", "iterations", "n_solves")}
        | {"mean_contributions": r["mean_contributions"]}
        for r in sorted(resamples, key=lambda r: r["index"])
    ]
    return out
