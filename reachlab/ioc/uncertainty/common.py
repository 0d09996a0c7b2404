"""What the uncertainty tasks share: the fit's ``Setup``, re-scoring solves against other
recordings, the per-process caches of the full-data solve, and ``run_tasks`` (tasks in worker
processes)."""

from __future__ import annotations

import dataclasses
import math
import multiprocessing as mp
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any

import numpy as np

from reachlab.arm import Subject
from reachlab.costs import COST_NAMES, PAPER_RESCALING
from reachlab.errors import ParameterError
from reachlab.ioc.bilevel import Search
from reachlab.ioc.conditions import Condition
from reachlab.ioc.excess import ExcessNoise
from reachlab.ioc.inner import InnerConfig, InnerEvaluator, SolveRecord
from reachlab.ioc.metrics import Phi1, make_metric
from reachlab.ioc.result import IocResult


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


def rescored(records: Sequence[SolveRecord], metrics: Sequence[Phi1]) -> list[SolveRecord]:
    out = []
    for rec, metric in zip(records, metrics, strict=True):
        err = metric.errors(rec.hand)
        out.append(dataclasses.replace(rec, e_cart=err.e_cart, e_curv=err.e_curv, phi=err.phi))
    return out


def mean_phi(records: Sequence[SolveRecord]) -> float:
    if any(not r.converged for r in records):
        return math.inf
    return float(np.mean([r.phi for r in records]))


def mean_contributions(records: Sequence[SolveRecord]) -> np.ndarray:
    return np.mean([r.contributions for r in records], axis=0)


# per worker process: one evaluator seeded at α* per setup (keyed by the caller's token), so a
# process that runs many resamples solves the full-data optimum once
SEEDED: dict[str, tuple[InnerEvaluator, list[SolveRecord], dict]] = {}


def optimum_solves(token: str, setup: Setup) -> tuple[InnerEvaluator, list[SolveRecord], dict]:
    if token not in SEEDED:
        SEEDED.clear()
        metrics = [make_metric(setup.metric, c.paths) for c in setup.conditions]
        ev = InnerEvaluator(setup.subject, setup.conditions, metrics, setup.config())
        records = ev.solve_all(setup.alpha, None, sensitivity=True)
        if records is None:  # only a should_stop returns None; none is passed here
            raise ParameterError("the OCPs of the mix could not be solved")
        SEEDED[token] = (ev, records, ev.archive())
    return SEEDED[token]


# per worker process: the noise scorer of one profile (its B × conditions references built
# once, not once per direction), with its value at α* (every direction starts there)
SCORERS: dict[str, tuple[Callable[[Sequence[np.ndarray]], float], list[float]]] = {}


def noise_at(
    token: str, noise: ExcessNoise, conditions: Sequence[Condition]
) -> tuple[Callable[[Sequence[np.ndarray]], float], list[float]]:
    if token not in SCORERS:
        SCORERS.clear()
        SCORERS[token] = (noise.scorer(conditions), [])
    return SCORERS[token]


def run_tasks(fn: Callable[[Any], Any], jobs: Sequence[Any], processes: int,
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
