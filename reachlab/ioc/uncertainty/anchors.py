"""The profile's anchors: every pure searched cost and the mixes along its edges, judged on the
subject's trials (a local profile step from α* need not reach a pure cost the data cannot
reject), and the rule naming the costs whose range says they are not identifiable."""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from reachlab.arm import Subject
from reachlab.costs import COST_NAMES
from reachlab.ioc.conditions import Condition
from reachlab.ioc.excess import ExcessNoise
from reachlab.ioc.result import IocResult
from reachlab.ioc.uncertainty.common import (
    SEEDED,
    Setup,
    mean_contributions,
    mean_phi,
    optimum_solves,
    run_tasks,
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
        ev, _, _ = optimum_solves(token, setup)
        search = setup.search()

        def judged(x: np.ndarray) -> float:
            nonlocal solves
            alpha = search.alpha(x)
            recs = ev.solve_all(alpha)
            solves += len(setup.conditions)
            if recs is None or not all(r.converged for r in recs):
                return math.inf
            point = {"weights": alpha.tolist(), "phi": mean_phi(recs),
                     "mean_contributions": mean_contributions(recs).tolist()}  # fmt: skip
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
        SEEDED.pop(token, None)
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
    tasks = [
        t for t in run_tasks(_anchor_task, jobs, processes, None, should_stop) if t is not None
    ]
    return {
        "points": [p for t in tasks for p in t["points"]],
        "n_solves": int(sum(t["n_solves"] for t in tasks)),
        "wall_time_s": time.perf_counter() - t0,
    }
