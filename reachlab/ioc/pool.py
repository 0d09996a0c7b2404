"""The inner loop in worker processes: ``InnerPool`` spreads a subject's conditions over
``processes`` processes (CasADi/IPOPT is not thread-safe), each an ``InnerEvaluator`` keeping its
conditions' warm starts, so a call sends only α and gets back small per-condition records."""

from __future__ import annotations

import contextlib
import multiprocessing as mp
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from reachlab.arm import Subject
from reachlab.ioc.conditions import Condition
from reachlab.ioc.inner import InnerConfig, InnerEvaluator, SolveRecord
from reachlab.ioc.metrics import Phi1


def _worker(conn: Any, subject: Subject, conditions, metrics, config: InnerConfig) -> None:
    try:
        ev = InnerEvaluator(subject, conditions, metrics, config)
        conn.send(("ready", None))
    except Exception as exc:  # report instead of dying silently
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
        return
    while True:
        msg, payload = conn.recv()
        if msg == "stop":
            return
        try:
            if msg == "reset":
                ev.reset()
                conn.send(("ok", None))
            elif msg == "solve":
                alpha, sens = payload
                conn.send(("ok", ev.solve_all(alpha, None, sens)))
        except Exception as exc:
            conn.send(("error", f"{type(exc).__name__}: {exc}"))


class InnerPool:
    """All conditions of a subject, solved in ``processes`` worker processes (1: in-process)."""

    def __init__(
        self,
        subject: Subject,
        conditions: Sequence[Condition],
        metrics: Sequence[Phi1],
        config: InnerConfig,
        processes: int = 1,
        *,
        local: InnerEvaluator | None = None,
        seed: tuple[np.ndarray, list[SolveRecord]] | None = None,
    ) -> None:
        """``local``: solve in-process with this evaluator (its warm starts) instead of new
        ones; ``seed``: (α, records) already solved at α, returned by the first evaluations at
        that α instead of solving again (a search restarted from a known point)."""
        self.conditions = list(conditions)
        self.n_solves = 0
        self.seed = seed
        self.processes = max(1, min(int(processes), len(self.conditions)))
        self.note = ""
        if self.processes > 1 and mp.current_process().daemon:
            # e.g. inside a Celery prefork child: daemonic processes cannot have children
            self.note = "running in a daemonic process: conditions solved in-process"
            self.processes = 1
        self.local: InnerEvaluator | None = local
        self.workers: list[tuple[Any, Any, list[int]]] = []
        if local is not None:
            self.processes = 1
            return
        if self.processes == 1:
            self.local = InnerEvaluator(subject, conditions, metrics, config)
            return
        # fork (Linux): the workers inherit the imports and the parent's solver cache, so they
        # start at once; each then uses its own copy of the solver (processes, never threads)
        method = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
        ctx = mp.get_context(method)
        if method == "fork":
            from reachlab.ocp import get_solver

            get_solver(
                config.target, config.nodes, config.energy, max_wall_time=config.max_wall_time
            )
        for k in range(self.processes):
            idx = list(range(k, len(self.conditions), self.processes))
            parent, child = ctx.Pipe()
            proc = ctx.Process(
                target=_worker,
                args=(
                    child,
                    subject,
                    [conditions[i] for i in idx],
                    [metrics[i] for i in idx],
                    config,
                ),
                daemon=True,
            )
            proc.start()
            self.workers.append((proc, parent, idx))
        for _, conn, _ in self.workers:
            self._expect(conn)

    @staticmethod
    def _expect(conn: Any) -> Any:
        try:
            kind, payload = conn.recv()
        except EOFError:  # the worker died (e.g. could not import the main module)
            raise RuntimeError("an inner-loop worker process exited unexpectedly") from None
        if kind == "error":
            raise RuntimeError(f"inner-loop worker failed: {payload}")
        return payload

    def reset(self) -> None:
        if self.local is not None:
            self.local.reset()
        for _, conn, _ in self.workers:
            conn.send(("reset", None))
        for _, conn, _ in self.workers:
            self._expect(conn)

    def evaluate(
        self,
        alpha: np.ndarray,
        should_stop: Callable[[], bool] | None = None,
        sensitivity: bool = False,
    ) -> list[SolveRecord] | None:
        """Records in condition order, or None when ``should_stop`` interrupted the solves."""
        alpha = np.asarray(alpha, dtype=float)
        if self.seed is not None and np.allclose(alpha, self.seed[0], rtol=1e-12, atol=0):
            return list(self.seed[1])
        if self.local is not None:
            records = self.local.solve_all(alpha, should_stop, sensitivity)
        else:
            for _, conn, _ in self.workers:
                conn.send(("solve", (alpha, sensitivity)))
            slots: list[SolveRecord | None] = [None] * len(self.conditions)
            for _, conn, idx in self.workers:
                for i, rec in zip(idx, self._expect(conn), strict=True):
                    slots[i] = rec
            records = [r for r in slots if r is not None]
        if records is not None:
            self.n_solves += sum(r.n_solves for r in records)
        return records

    def close(self) -> None:
        for proc, conn, _ in self.workers:
            with contextlib.suppress(BrokenPipeError, OSError):
                conn.send(("stop", None))
            proc.join(timeout=5)
            if proc.is_alive():
                proc.terminate()
        self.workers.clear()

    def __enter__(self) -> InnerPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
