"""The identifiability profile: the range of each cost's mean contribution over the mixes the
data cannot reject (Φ1 ≤ Φ1* + floor + that mix's own noise term, ``reachlab.ioc.excess``).

Each extreme is proposed on the fast method's local model (paths linear in α through the path
Jacobian, Φ1 exact on the modelled paths: linear constraints; contributions linear-fractional in
α with the costs Ci held), then *verified* with real OCP solves, backtracking towards α* while
its real Φ is above its threshold, and re-linearised there.  The ranges are spanned by verified
mixes only.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from scipy.optimize import linprog

from reachlab.arm import Subject
from reachlab.costs import COST_NAMES
from reachlab.errors import ParameterError
from reachlab.ioc.bilevel import X_MAX, Evaluation, Search
from reachlab.ioc.conditions import Condition
from reachlab.ioc.excess import EXCESS_RULE, ExcessNoise
from reachlab.ioc.fast import _linear_terms, lp_rows
from reachlab.ioc.inner import SolveRecord
from reachlab.ioc.metrics import Phi1
from reachlab.ioc.result import IocResult
from reachlab.ioc.uncertainty.bootstrap import FLOOR_RULE
from reachlab.ioc.uncertainty.common import (
    SCORERS,
    SEEDED,
    Setup,
    mean_contributions,
    mean_phi,
    noise_at,
    optimum_solves,
    run_tasks,
)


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
    ev0, records0, warm = optimum_solves(token, setup)
    metrics = [Phi1(c.paths) for c in setup.conditions]
    scorer, at_star = (None, []) if noise is None else noise_at(token, noise, setup.conditions)

    def threshold_at(records: Sequence[SolveRecord]) -> float:
        """Φ* + the shared floor + this mix's own noise term (``reachlab.ioc.excess``)."""
        return shared + (0.0 if scorer is None else scorer([r.hand for r in records]))

    ev0.use_recordings(setup.conditions, metrics, warm)  # every direction from the same state
    # parametrise so that the extreme sits on a bound of x: to maximise a share, fix that cost
    # (the others can go to 0); to minimise it, fix the largest other share (it can go to 0)
    # (the fixed cost needs a positive weight at α*: otherwise the fit's fixed cost stays)
    shares = mean_contributions(records0)
    others = [j for j in setup.searched if j != cost and setup.alpha[j] > 0]
    if sign > 0:
        fixed = cost if setup.alpha[cost] > 0 else setup.fixed
    else:
        fixed = max(others, key=lambda j: shares[j]) if others else setup.fixed
    search = Search(list(setup.searched), fixed, setup.rescaling)
    x_star = search.x_of(setup.alpha)
    current = Evaluation(setup.alpha, mean_phi(records0), records0, 0)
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
            phi = math.inf if recs is None else mean_phi(recs)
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
    shares = [mean_contributions(e.records) for _, e, _ in visited]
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
    shared = result.phi_lowest + phi_floor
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
        tasks = run_tasks(_profile_task, jobs, processes, report, should_stop)
    finally:
        SEEDED.pop(token, None)
        SCORERS.pop(token, None)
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
    out["phi_optimum"] = result.phi_lowest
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
