"""The fit's bias, by simulation at the fit: its planned movements recorded again, refitted.

With 2 mm of marker noise the 5 % onset lands in the noise, and the conditions' measured starts
and durations, to which every prediction is matched, are noisy.  The fit through them is biased,
and every bootstrap resample shares that bias: on the second generator's angle jerk + energy
set the default fit is 8 points short on angle jerk, and reachlab's own recordings of the
generating mix, made as below, fit back 11 points short.  Refits started from the fit do not
see it either; they move 0.8 points (bench/results/calibration_notes.md, thirteenth session).

So each simulation records the fit's planned movements as the recordings were made: every trial
of a condition is planned from the fit's rest posture moved by that trial's measured start
(relative to the condition's mean), over the planned duration scaled by the trial's measured
duration, and recorded once with fresh marker noise at the level read off the recordings' rests
(``reachlab.ioc.measured.measure``).  The same analysis measures it, and the same default
search fits it from scratch.  The simulations' mean fit minus the fit is the bias at the fit;
it is subtracted from the estimate and from the confidence interval (``BIAS_RULE``).
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from reachlab.arm import Subject
from reachlab.costs import COST_NAMES
from reachlab.errors import InputError, ParameterError
from reachlab.ioc.conditions import Condition
from reachlab.ioc.measured import measure
from reachlab.ioc.result import IocResult

BIAS_SEED = 20111027  # the simulations' marker noise: another stream than the forward model's
BIAS_RULE = (
    "bias = the mean contributions of fits from scratch to recordings simulated at the fit, "
    "minus the fit's; corrected = the fit's minus the bias (clipped at 0, shares renormalised); "
    "the corrected interval is centred on it, each side the larger of the bootstrap's side and "
    "t·sd of the simulated fits, widened in quadrature by t·sd/√n (the bias's own error), "
    "t at the level with n − 1 degrees of freedom"
)


def simulated_conditions(
    subject: Subject,
    conditions: Sequence[Condition],
    result: IocResult,
    index: int,
    *,
    seed: int = 0,
    nodes: int | None = None,
    energy: str = "smooth",
) -> list[Condition]:
    """Simulation ``index``: the conditions' trials recorded again at ``result``'s weights (see
    the module docstring).  A trial whose one noisy recording shows no movement is left out."""
    from reachlab.ocp import angles_at, get_solver

    solver = get_solver(str(result.extra.get("target", "bar")), nodes, energy)
    weights = np.asarray(result.weights, dtype=float)
    out = []
    for ci, cond in enumerate(conditions):
        measured = result.fitted.get(cond.name, {}).get("measured")
        if cond.measurement is None or measured is None:
            raise ParameterError(
                f"condition {cond.name!r} was not measured as its recordings were: no simulation"
            )
        rest = np.asarray(measured["rest_theta"], dtype=float)
        planned = float(measured["planned_duration"])
        end = measured.get("planned_end_point")
        nominal = solver.solve(weights, subject, rest, planned, end_point=end)
        n = len(cond.paths)
        starts = cond.starts if cond.starts is not None else np.repeat(cond.theta0[None], n, 0)
        durations = cond.durations if cond.durations is not None else np.full(n, cond.duration)
        trials = []
        for j in range(n):
            duration = planned * float(durations[j]) / cond.duration
            sol = solver.solve(
                weights, subject, rest + (starts[j] - cond.theta0), duration, end_point=end,
                warm_start=nominal if nominal.converged else None,
            )  # fmt: skip
            if not sol.converged:
                continue
            try:
                trials.append(
                    measure(
                        duration,
                        lambda t, sol=sol, duration=duration: angles_at(solver, sol, duration, t),
                        subject, cond.measurement, draws=1,
                        noise_seed=(BIAS_SEED, seed, index, ci, j),
                    )
                )  # fmt: skip
            except InputError:
                continue
        if not trials:
            raise ParameterError(f"condition {cond.name!r}: no simulated trial shows a movement")
        out.append(
            Condition(
                name=cond.name,
                theta0=np.mean([m.theta0 for m in trials], axis=0),
                duration=float(np.mean([m.duration for m in trials])),
                paths=[m.path for m in trials],
                end_point=None
                if cond.end_point is None
                else tuple(np.mean([m.end for m in trials], axis=0)),
                measurement=cond.measurement,
                starts=np.array([m.theta0 for m in trials]),
                durations=np.array([m.duration for m in trials]),
            )
        )
    return out


def bias_fit(
    subject: Subject,
    conditions: Sequence[Condition],
    result: IocResult,
    index: int,
    *,
    seed: int = 0,
    processes: int = 1,
    ioc_options: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Simulation ``index`` fitted from scratch with the fit's search (its costs, metric and
    target, ``ioc_options``): one row of the bias check (a service's job part runs one)."""
    from reachlab.ioc.run import run_ioc

    opts = dict(ioc_options or {})
    nodes, energy = opts.get("nodes"), opts.get("energy", "smooth")
    try:
        sims = simulated_conditions(
            subject, conditions, result, index, seed=seed, nodes=nodes, energy=energy
        )
    except ParameterError as e:  # a recorded outcome: the check says why it has no estimate
        return {"index": int(index), "status": "failed", "phi": None,
                "mean_contributions": None, "reason": str(e)}  # fmt: skip
    fit = run_ioc(
        subject, sims, costs=list(result.searched), metric=result.metric,
        target=str(result.extra.get("target", "bar")), nodes=nodes, energy=energy,
        max_evaluations=opts.get("max_evaluations"), processes=processes,
    )  # fmt: skip
    return {
        "index": int(index),
        "status": fit.status,
        "phi": fit.phi,
        "mean_contributions": fit.mean_contributions().tolist(),
    }


def bias_check(
    subject: Subject,
    conditions: Sequence[Condition],
    result: IocResult,
    simulations: int,
    *,
    level: float = 0.9,
    seed: int = 0,
    processes: int = 1,
    ioc_options: dict[str, Any] | None = None,
    uncertainty: dict[str, Any] | None = None,
    progress: Callable[[dict], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> dict[str, Any]:
    """``simulations`` recordings at the fit, each fitted from scratch (``bias_fit``): the
    ``"bias"`` report (with a bootstrap report, its intervals corrected)."""
    if simulations < 2:
        raise ParameterError("the bias check needs at least 2 simulations")
    fits = []
    for k in range(simulations):
        if should_stop is not None and should_stop():
            break
        row = bias_fit(
            subject, conditions, result, k, seed=seed, processes=processes, ioc_options=ioc_options
        )
        fits.append(row)
        if progress is not None:
            progress({"fraction": (k + 1) / simulations, "message": f"simulation {k + 1}"})
    return summarise_bias(
        fits, result.mean_contributions(), level, requested=simulations, uncertainty=uncertainty
    )


def summarise_bias(
    fits: Sequence[dict[str, Any]],
    fitted: np.ndarray,
    level: float = 0.9,
    requested: int | None = None,
    uncertainty: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The bias, its error and the corrected contributions from the simulated fits (any order,
    from any parts); with the bootstrap's report ``uncertainty``, its corrected intervals."""
    fits = sorted(fits, key=lambda f: f["index"])
    used = [f for f in fits if f["status"] != "failed"]
    out: dict[str, Any] = {
        "simulations": len(fits) if requested is None else int(requested),
        "completed": len(fits),
        "used": len(used),
        "level": level,
        "status": "complete" if requested in (None, len(fits)) else "partial",
        "rule": BIAS_RULE,
        "fits": list(fits),
        "notes": [],
    }
    if len(used) < 2:
        out["status"] = "failed"
        reasons = sorted({f["reason"] for f in fits if f.get("reason")})
        out["notes"].append(
            "fewer than 2 simulated fits: no bias estimate" + "".join(f"; {r}" for r in reasons)
        )
        if uncertainty is not None:
            out["intervals"] = {}
        return out
    c = np.array([f["mean_contributions"] for f in used])
    fitted = np.asarray(fitted, dtype=float)
    bias = c.mean(axis=0) - fitted
    sd = c.std(axis=0, ddof=1)
    corrected = np.clip(fitted - bias, 0.0, None)
    corrected = corrected / corrected.sum() if corrected.sum() > 0 else fitted
    out["fitted"] = dict(zip(COST_NAMES, fitted.tolist(), strict=True))
    out["estimate"] = dict(zip(COST_NAMES, bias.tolist(), strict=True))
    out["sd"] = dict(zip(COST_NAMES, sd.tolist(), strict=True))
    out["se"] = dict(zip(COST_NAMES, (sd / math.sqrt(len(used))).tolist(), strict=True))
    out["corrected"] = dict(zip(COST_NAMES, corrected.tolist(), strict=True))
    unfinished = Counter(f["status"] for f in used if f["status"] != "converged")
    if unfinished:
        out["notes"].append(
            f"{unfinished.total()} of the {len(used)} simulated fits did not converge: the bias "
            "includes their ends"
        )
    if uncertainty is not None:
        out["intervals"] = corrected_intervals(uncertainty, out)
    return out


def corrected_intervals(uncertainty: dict[str, Any], bias: dict[str, Any]) -> dict[str, Any]:
    """The bootstrap's contribution intervals moved by the bias and widened by the simulated
    fits' spread and the bias's error (``BIAS_RULE``); {} without both reports."""
    from scipy.stats import t as student

    if "contributions" not in uncertainty or "corrected" not in bias:
        return {}
    n = bias["used"]
    tq = float(student.ppf((1 + bias["level"]) / 2, n - 1))
    out = {}
    for name in COST_NAMES:
        iv = uncertainty["contributions"][name]
        centre = bias["corrected"][name]
        fit = bias["fitted"][name]
        spread, err = tq * bias["sd"][name], tq * bias["se"][name]
        low = math.hypot(max(fit - iv["low"], spread), err)
        high = math.hypot(max(iv["high"] - fit, spread), err)
        out[name] = {
            "estimate": centre,
            "low": max(0.0, centre - low),
            "high": min(1.0, centre + high),
        }
    return out

