"""The bootstrap over trials: confidence intervals of the recovered mix and the Φ noise floor.

The trials of every condition are resampled with replacement (resample k seeded by ``(seed, k)``)
and the fast IOC is re-run on each from the full-data optimum α*.  A resample's conditions start
and last as its own trials do (their mean start posture and duration): the movement to predict
varies with the trials, not only the paths it is compared with.  α* is solved again for them,
warm-started from the full data's solves (solved once per process).  Reported per cost: the
median and the expanded percentile interval of the mean contribution, of the normalised weight
and of each condition's contribution.  The floor is the ``level``-quantile (the
⌈(B + 1)·level⌉-th smallest, ``excess.rank_quantile``) of Δ_b = Φ_b(α*) − min_α Φ_b(α): how
much worse than the best fit a true mix looks from sampling noise alone.
``bootstrap_resample`` and ``aggregate_bootstrap`` are the units of work a service's job parts
run; ``bootstrap`` runs the same pair.
"""

from __future__ import annotations

import math
import time
from collections import Counter
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from reachlab.arm import Subject
from reachlab.costs import COST_NAMES
from reachlab.errors import ParameterError
from reachlab.ioc.bilevel import COLD_RETRY, Evaluation, Tracker, dominant_vertex
from reachlab.ioc.conditions import Condition, plan_alike, resample_conditions
from reachlab.ioc.excess import rank_quantile
from reachlab.ioc.fast import fast_search_from
from reachlab.ioc.metrics import make_metric
from reachlab.ioc.parsimony import paired_test_of
from reachlab.ioc.pool import InnerPool
from reachlab.ioc.result import IocResult
from reachlab.ioc.uncertainty.common import (
    SEEDED,
    Setup,
    mean_contributions,
    mean_phi,
    optimum_solves,
    rescored,
    run_tasks,
)

FLOOR_RULE = (
    "phi_floor = level-quantile (the ⌈(B+1)·level⌉-th of the B values) over bootstrap "
    "resamples b of Φ_b(α*) − min_α Φ_b(α): how much "
    "worse than its best fit the full-data optimum looks on resampled trials"
)
REFIT_STOPS = {"max_evaluations": "stopped at the iteration cap"}  # a refit's status, in words
# A refit's search iterations at most.  At 10, 3-12 of 20 refits stopped there on three
# calibration sets, short of their optimum; at 30 all 60 converged, the intervals moved by 0.2
# points at most, and B = 20 took -7 to +9 % as long (bench/results/refit_cap_ab38f18.json).
REFIT_MAX_ITERATIONS = 30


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
    counts as a point seen) against other recordings ``conds`` of the same conditions, then
    the vertex probe."""
    ev, seed_records, warm = optimum_solves(token, setup)
    metrics = [make_metric(setup.metric, c.paths) for c in conds]
    # the same warm-start archive for every refit: a result does not depend on which
    # process ran which resamples before it
    ev.use_recordings(conds, metrics, warm, same_ocps=False)
    if plan_alike(setup.conditions, conds):
        seeded = rescored(seed_records, metrics)
    else:  # the resample moved the mean start or duration: α*'s OCPs are other movements
        solved = ev.solve_all(setup.alpha, None, sensitivity=True)
        if solved is None:
            raise ParameterError("the OCPs of the mix could not be solved")
        seeded = solved
    pool = InnerPool(setup.subject, conds, metrics, setup.config(), local=ev,
                     seed=(setup.alpha, seeded))  # fmt: skip
    tracker = Tracker(pool, setup.metric)
    search = setup.search()
    _, _, status, notes = fast_search_from(
        tracker, search, metrics, search.x_of(setup.alpha if start is None else start),
        max_iterations=max_iterations, radius=radius, min_radius=2e-3, auto_fixed=True,
    )  # fmt: skip
    vertex, best = _vertex_probe(tracker, setup, conds)
    if vertex:
        notes.append(vertex)
    lowest = tracker.best  # the floor and the excess noise need the lowest Φ_b seen
    assert best is not None and lowest is not None  # the seeded evaluation always counts
    phi_at_full = mean_phi(seeded)
    w = best.alpha / max(float(best.alpha.sum()), 1e-300)
    return {
        "status": "failed" if best.failed else status,
        "phi": lowest.phi,
        "phi_reported": best.phi,
        "phi_at_full_optimum": phi_at_full,
        # ≥ 0 by construction: the search starts at α* and keeps its best point
        "phi_gain": max(0.0, phi_at_full - lowest.phi),
        "weights": best.alpha.tolist(),
        "weights_normalised": w.tolist(),
        "mean_contributions": mean_contributions(best.records).tolist(),
        "contributions": {r.name: r.contributions.tolist() for r in best.records},
        "iterations": tracker.evaluations,
        "n_solves": pool.n_solves,
        "notes": notes,
    }


def _vertex_probe(
    tracker: Tracker, setup: Setup, conds: Sequence[Condition]
) -> tuple[str | None, Evaluation | None]:
    """The refit's dominant cost alone, scored once (the fit's vertex check, without its second
    search): the trust region stops short of a simplex corner by its kinks, so without this a
    pure cost's resamples end at 97-99 % and its percentile interval cannot reach 100 %.  As in
    the fit's check, a vertex within reach is solved again cold (from the standard inner starts,
    and not from the full-data seed): warm from the refit's mixes, pure energy can stay in a
    worse local optimum, and the fit's own vertex was scored cold.  The tracker keeps whichever
    fits better; the fit's parsimony rule then decides between it and the refit's best mix, on
    the resample's trials, as it did on the full data.  A note when the vertex was reported
    (else None), and the evaluation to report."""
    best = tracker.best
    if best is None or best.failed:
        return None, best
    search = dominant_vertex(best, setup.searched, setup.rescaling)
    if search is None:
        return None, best
    alpha = search.alpha(np.zeros(len(search.free)))
    vertex = tracker(alpha, sensitivity=False)
    if not vertex.failed and vertex.phi < COLD_RETRY * best.phi:
        pool = tracker.pool
        seed, pool.seed = pool.seed, None
        # the refit's last use of these warm starts: the next refit restores the archive
        pool.reset()
        try:
            cold = tracker(alpha, sensitivity=False)
        finally:
            pool.seed = seed
        if not cold.failed and cold.phi < vertex.phi:
            vertex = cold
    name = COST_NAMES[search.fixed]
    if tracker.best is not best:
        return f"{name} alone fitted better than the refit's end", tracker.best
    simpler = setup.metric == "phi1" and not vertex.failed
    if simpler and paired_test_of(conds, best.records, vertex.records)["simpler"]:
        return f"{name} alone reported: the resample cannot tell it from the mix", vertex
    return None, best


def bootstrap_resamples(
    setup: Setup,
    indices: Sequence[int],
    *,
    seed: int = 0,
    processes: int = 1,
    max_iterations: int = REFIT_MAX_ITERATIONS,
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
        out = run_tasks(_resample_task, jobs, processes, report, should_stop)
    finally:
        SEEDED.pop(token, None)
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
    # a refit stopped by its iteration cap (or a failed step) ends at the best point it
    # reached, not at an optimum: counted and said, not shown as a converged refit
    unfinished = Counter(r["status"] for r in ok if r["status"] != "converged")
    out["not_converged"] = unfinished.total()
    if unfinished:
        why = ", ".join(f"{n} {REFIT_STOPS.get(s, s)}" for s, n in sorted(unfinished.items()))
        out["notes"].append(
            f"{out['not_converged']} of the {len(ok)} refits did not converge ({why}): the "
            "intervals include their ends, the best points they reached"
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
    max_iterations: int = REFIT_MAX_ITERATIONS,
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
    max_iterations: int = REFIT_MAX_ITERATIONS,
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
        SEEDED.pop(own, None)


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
