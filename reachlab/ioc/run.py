"""``run_ioc``: the inverse optimal control of one subject, bi-level or fast."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from reachlab.arm import Subject
from reachlab.costs import COST_NAMES, N_COSTS
from reachlab.errors import ParameterError
from reachlab.ioc import bilevel as bl
from reachlab.ioc.conditions import Condition
from reachlab.ioc.fast import fast_search_from
from reachlab.ioc.inner import InnerConfig
from reachlab.ioc.metrics import make_metric
from reachlab.ioc.parsimony import PARSIMONY_RULE, paired_test_of
from reachlab.ioc.pool import InnerPool
from reachlab.ioc.result import IocResult

METHODS = ("bilevel", "fast")


def run_ioc(
    subject: Subject,
    conditions: list[Condition],
    *,
    metric: str = "phi1",
    method: str = "fast",
    costs: Sequence[str] = COST_NAMES,
    fixed: str = "auto",
    starts: int = 1,
    processes: int = 1,
    target: str = "bar",
    progress: Callable[[dict], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
    rescaling: str | Sequence[float] | np.ndarray = "paper",
    max_evaluations: int | None = None,
    rhobeg: float | None = None,
    rhoend: float = 2e-3,
    nodes: int | None = None,
    energy: str = "smooth",
    seed: int = 0,
    initial_weights: Sequence[float] | np.ndarray | None = None,
    basin_check: bool = True,
    max_wall_time: float | None = None,
    vertex_check: bool = True,
    parsimony: bool = True,
) -> IocResult:
    """Find the weights α of ``costs`` whose optimal movements best reproduce ``conditions``.

    ``method``: "bilevel" (the paper: Py-BOBYQA over α, every evaluation one OCP per condition)
    or "fast" (trust region on the exact first-order model of the inner solutions).
    ``fixed``: the cost held at x = 1 ("auto": angle acceleration, swapped automatically when it
    turns out to have no share).  ``rescaling``: "paper", "sensitivity" (Text S2 §4.2) or a
    vector.  ``starts``: the r-start plus ``starts − 1`` random non-negative starts, with a
    stability report.  ``initial_weights`` replaces the r-start.  ``target``: "bar", "point"
    (every condition needs an end point) or "auto" (point when all conditions have one).
    ``max_wall_time``: the wall-clock cap of each inner IPOPT run (s; a capped run is a failed
    inner solve).  ``vertex_check`` (fast method): a fit dominated by one cost is scored
    against that cost alone and searched again from there when that fits better.
    ``parsimony`` (with the vertex check, Φ1): the best pure cost is reported instead of the
    best mix when the trials cannot tell them apart (``reachlab.ioc.parsimony``); the result's
    ``parsimony`` entry keeps both.  The result's ``status`` says what happened (``IocResult``).
    """
    t0 = time.perf_counter()
    if method not in METHODS:
        raise ParameterError(f"method must be one of {', '.join(METHODS)}, not {method!r}")
    if not conditions:
        raise ParameterError("no condition to fit")
    names = [c.name for c in conditions]
    if len(set(names)) != len(names):
        raise ParameterError("condition names must be unique")
    if target == "auto":
        target = "point" if all(c.end_point is not None for c in conditions) else "bar"
    if target == "point" and any(c.end_point is None for c in conditions):
        raise ParameterError("the point target needs an end point for every condition")
    if starts < 1:
        raise ParameterError("starts must be >= 1")
    searched = bl.resolve_costs(costs)
    fixed_idx, auto_fixed = bl.resolve_fixed(fixed, searched)
    r = bl.resolve_rescaling(rescaling)
    n_free = len(searched) - 1
    if rhobeg is None:
        # bi-level: first model on x = 1 ± 1 (a wider radius would make Py-BOBYQA move the
        # r-start onto the bound x = 0); the fast method's trust region starts at half a unit
        rhobeg = 1.0 if method == "bilevel" else 0.5
    if max_evaluations is None:
        # BOBYQA: 2n+1 points for its first model, then ~20 rounds per free weight (with all 8
        # costs ~100 are needed to leave Φ1's kinks, see bench/ioc.py); the fast method
        # converges in ~10 trust-region iterations
        max_evaluations = (2 * n_free + 1) + 20 * n_free if method == "bilevel" else 30
    if max_evaluations < 1:
        raise ParameterError("max_evaluations must be >= 1")
    notes: list[str] = []
    minimum = 2 * n_free + 2 if method == "bilevel" else 1
    if max_evaluations < minimum:  # BOBYQA needs 2n+1 points for its first model
        notes.append(f"max_evaluations raised from {max_evaluations} to {minimum} (2n + 2)")
        max_evaluations = minimum
    metrics = [make_metric(metric, c.paths) for c in conditions]
    scale = tuple(float(v) for v in (bl.resolve_rescaling("paper") if isinstance(r, str) else r))
    config = InnerConfig(
        target=target, nodes=nodes, energy=energy, basin_check=basin_check, scale=scale,
        searched=tuple(searched), max_wall_time=max_wall_time,
    )  # fmt: skip
    with InnerPool(subject, conditions, metrics, config, processes) as pool:
        tracker = bl.Tracker(
            pool, metric, progress, should_stop, budget=max_evaluations * starts, t0=t0
        )
        status = "converged"
        final_fixed = fixed_idx
        start_reports: list[dict[str, Any]] = []
        pure: tuple[int, bl.Evaluation] | None = None
        try:
            if isinstance(r, str):  # sensitivity re-scaling at the paper's r-start
                tracker.label = "sensitivity"
                r = bl.sensitivity_rescaling(
                    tracker,
                    searched,
                    bl.Search(searched, fixed_idx, _paper()).alpha(np.ones(n_free)),
                )
                notes.append("re-scaling from the sensitivity of C*(α) at the paper's r-start")
            r_full = np.where(r > 0, r, 1.0)
            search0 = bl.Search(searched, fixed_idx, r_full)
            points = bl.starting_points(n_free, starts, seed)
            if initial_weights is not None:
                a0 = np.asarray(initial_weights, dtype=float)
                if a0.shape != (N_COSTS,) or np.any(a0 < 0) or a0[fixed_idx] <= 0:
                    raise ParameterError("initial weights: 8 non-negative values, fixed one > 0")
                points[0] = search0.x_of(a0)
            for k, x0 in enumerate(points):
                tracker.label = f"start {k + 1}/{len(points)}"
                tracker.start_best = None
                used = tracker.evaluations
                if k > 0:
                    pool.reset()  # each start from the standard inner starts
                if method == "bilevel":
                    search, _, st, nts = bl.search_from(
                        tracker, search0, x0, maxfun=max_evaluations, rhobeg=rhobeg,
                        rhoend=rhoend, auto_fixed=auto_fixed,
                    )  # fmt: skip
                else:
                    search, _, st, nts = fast_search_from(
                        tracker, search0, metrics, x0, max_iterations=max_evaluations,
                        radius=rhobeg, min_radius=rhoend, auto_fixed=auto_fixed,
                    )  # fmt: skip
                notes += [f"start {k + 1}: {n}" for n in nts]
                best = tracker.start_best
                start_reports.append(_start_report(k, x0, search0, best, st, tracker, used))
                start_reports[-1]["fixed"] = COST_NAMES[search.fixed]
                if best is not None and best is tracker.best:
                    final_fixed = search.fixed
                if k == 0:
                    status = st
            if vertex_check and method == "fast" and tracker.best is not None:
                final_fixed, pure = _vertex_check(
                    tracker, searched, r_full, metrics, max_evaluations, rhobeg, rhoend,
                    start_reports, notes, final_fixed, pool.reset,
                )  # fmt: skip
        except bl.Stopped:
            status = "stopped"
        best = tracker.best
        simpler: dict[str, Any] | None = None
        if parsimony and metric == "phi1" and status != "stopped" and pure is not None:
            simpler = _parsimony(best, pure, conditions)
            if simpler["reported"] == "pure":
                best, final_fixed = pure[1], pure[0]
                notes.append(
                    f"{COST_NAMES[pure[0]]} alone is reported: the trials cannot tell it from "
                    f"the best mix ({_shares_text(simpler['best_mix']['mean_contributions'])}: "
                    f"Φ1 {1e3 * simpler['best_mix']['phi']:.2f} mm, alone "
                    f"{1e3 * simpler['pure_phi']:.2f} mm; alone fits at least as well on "
                    f"{simpler['test']['not_worse']:.0%} of {simpler['test']['resamples']} "
                    "trial resamples)"
                )
        if pool.note:
            notes.append(pool.note)
        status, detail = _outcome(status, best, len(conditions), max_evaluations)
        if best is not None and best.failed == len(conditions):
            best = None  # every evaluation was penalties only: no weights to report
        result = IocResult(
            cost_names=COST_NAMES,
            weights=np.zeros(N_COSTS) if best is None else best.alpha,
            phi=float("nan") if best is None else best.phi,
            status=status,
            status_detail=detail,
            method=method,
            metric=metric,
            n_solves=pool.n_solves,
            wall_time_s=time.perf_counter() - t0,
            outer_iterations=tracker.evaluations,
            history=tracker.history,
            searched=tuple(COST_NAMES[i] for i in searched),
            fixed=COST_NAMES[final_fixed],
            rescaling=None if isinstance(r, str) else np.asarray(r, dtype=float),
            starts=start_reports,
            # the starts of the search; a vertex check is one probe, not a start to agree with
            stability=bl.stability_report(
                [s for s in start_reports if s.get("kind") != "vertex check"]
            ),
            failed_solves=tracker.failed_solves,
            basin_checks=tracker.basin_checks,
            basin_jumps=tracker.basin_jumps,
            notes=notes,
            extra={
                "processes": pool.processes,
                "target": target,
                "failures_by_condition": dict(tracker.failures),
                "best_has_failed_conditions": bool(best is not None and best.failed),
                **({} if simpler is None else {"parsimony": simpler}),
            },
        )
        if best is not None:
            unmatched = [
                f"{r.name} ({_mismatch(r.fitted['measured']['mismatch'])})"
                for r in best.records
                if "measured" in r.fitted and not r.fitted["measured"]["matched"]
            ]
            if unmatched:
                result.notes.append(
                    "the measured prediction did not match the recordings' start and duration "
                    f"within tolerance at the best weights: {'; '.join(unmatched)}"
                )
            for rec in best.records:
                result.contributions[rec.name] = rec.contributions
                result.e_cart[rec.name] = rec.e_cart
                result.e_curv[rec.name] = rec.e_curv
                result.phi_conditions[rec.name] = rec.phi
                result.fitted[rec.name] = rec.fitted
                result.fitted[rec.name]["converged"] = rec.converged
                result.fitted[rec.name]["status"] = rec.status
    if progress is not None:
        progress(
            {
                "fraction": 1.0,
                "message": f"{method} IOC {result.status}: Φ = {result.phi:.5g}",
                "iteration": result.outer_iterations,
                "phi": None if best is None else result.phi,
            }
        )
    return result


def _vertex_check(
    tracker: Any,
    searched: list[int],
    r: np.ndarray,
    metrics: list[Any],
    max_evaluations: int,
    rhobeg: float,
    rhoend: float,
    reports: list[dict[str, Any]],
    notes: list[str],
    fixed: int,
    reset: Callable[[], None],
) -> tuple[int, tuple[int, bl.Evaluation] | None]:
    """Every searched cost alone, scored once; a search from the best of them when it fits
    better than the search's end.

    The trust region is local and stops where Φ's kinks stop it: a pure angle-jerk set recorded
    with 2 mm of noise came back 70/30 angle jerk / angle acceleration with a Φ above the
    truth's, and a pure energy draw stalled, "converged", at Φ = 125 mm (its r-start at 139 mm)
    where energy alone scores 6 mm (bench/results/calibration_notes.md).  One OCP round per
    vertex, warm-started, makes sure a fit is never worse than a pure cost; the best vertex is
    scored again from the standard inner starts (``reset``), as a warm start from the search's
    far-off mixes can leave energy in a worse local optimum (7.7 mm against 6.0 mm cold on
    that draw).  A fit no vertex beats is kept.
    Returns the fixed cost of the best search, and the best cost alone with its evaluation."""
    best = tracker.best
    if len(searched) < 2 or best is None:
        return fixed, None
    tried = []
    for dom in searched:
        search = bl.Search(list(searched), dom, r)
        tracker.label = f"vertex check ({COST_NAMES[dom]})"
        tracker.start_best = None
        used = tracker.evaluations
        vertex = tracker(search.alpha(np.zeros(len(search.free))))
        if not vertex.failed:
            tried.append((vertex.phi, dom, search, used, vertex))
    if not tried:
        return fixed, None
    phi, dom, search, used, vertex = min(tried, key=lambda v: v[0])
    x0 = np.zeros(len(search.free))
    if phi < bl.COLD_RETRY * best.phi:  # within reach: its cold solves may fit better still
        tracker.label = f"vertex check ({COST_NAMES[dom]}, cold)"
        reset()
        cold = tracker(search.alpha(x0))
        if not cold.failed and cold.phi < phi:
            phi, vertex = cold.phi, cold
    if phi >= best.phi:
        reports.append(_start_report(len(reports), x0, search, vertex, "not better", tracker, used))
        reports[-1].update(kind="vertex check", fixed=COST_NAMES[dom])
        return fixed, (dom, vertex)
    tracker.label = f"vertex check ({COST_NAMES[dom]})"
    tracker.start_best = None
    _, _, st, _ = fast_search_from(
        tracker, search, metrics, x0, max_iterations=max_evaluations, radius=rhobeg,
        min_radius=rhoend, auto_fixed=False,
    )  # fmt: skip
    reports.append(_start_report(len(reports), x0, search, tracker.start_best, st, tracker, used))
    reports[-1].update(kind="vertex check", fixed=COST_NAMES[dom])
    notes.append(
        f"{COST_NAMES[dom]} alone fitted better than the search's end (Φ {phi:.4g} < "
        f"{best.phi:.4g}): searched again from it"
    )
    return (dom if tracker.best is not best else fixed), (dom, vertex)


def _parsimony(
    best: bl.Evaluation, pure: tuple[int, bl.Evaluation], conditions: list[Condition]
) -> dict[str, Any]:
    """The parsimony report: the best mix, the best cost alone, the paired test between them
    (``reachlab.ioc.parsimony``) and which was reported.  The mix is kept when it is that cost
    alone already, or when either candidate has a failed condition."""
    dom, vertex = pure
    mix_shares = bl._mean_shares(best)
    out: dict[str, Any] = {
        "rule": PARSIMONY_RULE,
        "pure_cost": COST_NAMES[dom],
        "pure_phi": vertex.phi,
        "best_mix": {
            "phi": best.phi,
            "weights": dict(zip(COST_NAMES, best.alpha.tolist(), strict=True)),
            "mean_contributions": dict(zip(COST_NAMES, mix_shares.tolist(), strict=True)),
        },
        "reported": "mix",
    }
    if best is vertex or best.failed or vertex.failed or mix_shares[dom] >= 0.9995:
        return out
    out["test"] = paired_test_of(conditions, best.records, vertex.records)
    if out["test"]["simpler"]:
        out["reported"] = "pure"
    return out


def _shares_text(shares: dict[str, float]) -> str:
    big = sorted(((v, n) for n, v in shares.items() if v >= 0.005), reverse=True)
    return ", ".join(f"{100 * v:.1f} % {n.replace('_', ' ')}" for v, n in big)


def _outcome(raw: str, best: Any, n_conditions: int, cap: int) -> tuple[str, str]:
    """The public status of a run and why: "converged", "not_converged" (the evaluation cap, a
    failed search step, or a condition whose inner solve failed at the best weights), "failed"
    (no inner solve converged at all) or "stopped" (``should_stop``)."""
    if raw == "stopped":
        return "stopped", "stopped on request (cancelled or out of time)"
    if best is None or best.failed == n_conditions:
        return "failed", "no inner solve converged: there are no weights to report"
    why = []
    if raw == "max_evaluations":
        why.append(f"stopped at the evaluation cap ({cap} per start)")
    elif raw == "failed":  # the fast method: an inner solve failed at its start point
        why.append("an inner solve failed at the start point: no model to step on")
    elif raw.startswith("step_failed: "):
        why.append(raw.removeprefix("step_failed: "))
    elif raw.startswith("bobyqa: "):
        why.append(f"Py-BOBYQA ended with an error: {raw.removeprefix('bobyqa: ')}")
    if best.failed:
        names = ", ".join(r.name for r in best.records if not r.converged)
        why.append(f"the inner solve of {names} failed at the best weights (Φ has its penalty)")
    if why:
        return "not_converged", "; ".join(why)
    return "converged", "the outer search met its tolerance"


def _mismatch(m: dict[str, float]) -> str:
    units = {"start_deg": "°", "duration_s": " s", "end_m": " m"}
    return ", ".join(f"{k.split('_')[0]} off by {v:.3g}{units[k]}" for k, v in m.items() if v)


def _paper() -> np.ndarray:
    from reachlab.costs import PAPER_RESCALING

    return PAPER_RESCALING.astype(float)


def _start_report(
    k: int, x0: np.ndarray, search: bl.Search, best: Any, status: str, tracker: Any, used: int
) -> dict[str, Any]:
    rep: dict[str, Any] = {
        "start": k + 1,
        "kind": "r-start" if k == 0 else "random",
        "initial_weights": dict(zip(COST_NAMES, search.alpha(x0).tolist(), strict=True)),
        "status": status,
        "evaluations": tracker.evaluations - used,
        "phi": None,
    }
    if best is not None:
        w = best.alpha / max(float(best.alpha.sum()), 1e-300)
        shares = np.mean([r.contributions for r in best.records], axis=0)
        rep.update(
            phi=best.phi,
            weights_normalised=dict(zip(COST_NAMES, w.tolist(), strict=True)),
            mean_contributions=dict(zip(COST_NAMES, shares.tolist(), strict=True)),
        )
    return rep
