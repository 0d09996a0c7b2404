"""The kinds of work: each runner only loads its inputs, calls ``reachlab`` and returns the
payload that ``worker.tasks`` stores (``runner(session, job, part, progress=, should_stop=)``)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from worker.runners import compare, design, ioc, simulate, study

KINDS: dict[str, Callable[..., dict[str, Any]]] = {
    "simulate": simulate.run,
    "ioc": ioc.run,
    "compare": compare.run,
    "study": study.run,
    "design": design.run,
}
