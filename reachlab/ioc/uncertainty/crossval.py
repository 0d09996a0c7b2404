"""Cross-validation across postures: leave one condition out, fit the others (fast method from
the standard r-start, so the left-out trials never enter), predict the left-out condition and
compare its Φ1 (E_Cart + E_Curv) with each single-cost model's and the hybrid's."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from reachlab.arm import Subject
from reachlab.costs import COST_NAMES, MODELS
from reachlab.errors import ParameterError
from reachlab.ioc.conditions import Condition
from reachlab.ioc.metrics import Phi1, time_normalised
from reachlab.ioc.uncertainty.common import run_tasks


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

    folds = run_tasks(_fold_task, jobs, processes, report, should_stop)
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
