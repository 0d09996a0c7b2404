"""Health: the database and the broker, each checked for real.

An ``async`` route whose checks run on threads of their own (``_limiter``), never behind the
database work of other requests, and a check that hangs is reported as such after
``CHECK_TIMEOUT`` s.  One check runs at a time; callers that arrive while it runs share its
answer: a storm of probes costs one check per check's duration, not one each.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import anyio
import anyio.to_thread
from anyio import CapacityLimiter
from anyio.lowlevel import RunVar
from fastapi import APIRouter
from fastapi.responses import JSONResponse
from sqlalchemy import text

from backend.db import get_engine
from backend.schemas import Health

router = APIRouter(tags=["health"])
CHECK_TIMEOUT = 3.0  # s, for both checks together


@dataclass
class _State:
    # Two threads at most: checks stuck on a dead database cannot pile up threads.
    limiter: CapacityLimiter = field(default_factory=lambda: CapacityLimiter(2))
    lock: anyio.Lock = field(default_factory=anyio.Lock)
    at: float = float("-inf")  # when the last check ended
    answer: tuple[str, str] = ("", "")


_state_var: RunVar[_State] = RunVar("reachlab_health")


def _state() -> _State:
    try:
        return _state_var.get()
    except LookupError:
        state = _State()
        _state_var.set(state)
        return state


def check_database() -> str:
    try:
        with get_engine().connect() as conn:
            conn.execute(text("SELECT 1"))
    except Exception as exc:
        return f"error: {type(exc).__name__}: {exc}"[:300]
    return "ok"


def check_broker() -> str:
    from backend.dispatch import celery_app

    try:
        with celery_app().connection_for_write() as conn:
            conn.ensure_connection(max_retries=1, interval_start=0, timeout=2)
    except Exception as exc:
        return f"error: {type(exc).__name__}: {exc}"[:300]
    return "ok"


def _checks() -> tuple[str, str]:
    return check_database(), check_broker()


async def _checked() -> tuple[str, str]:
    state, arrived = _state(), time.monotonic()
    async with state.lock:
        if state.at < arrived:  # else a check in flight when we came has just answered
            answer = (f"error: no answer within {CHECK_TIMEOUT:g} s",) * 2
            with anyio.move_on_after(CHECK_TIMEOUT):
                answer = await anyio.to_thread.run_sync(
                    _checks, limiter=state.limiter, abandon_on_cancel=True
                )
            state.at, state.answer = time.monotonic(), answer
        return state.answer


@router.get("/health", response_model=Health, responses={503: {"model": Health}})
async def health() -> JSONResponse:
    """200 when the database and the broker answer, 503 (same body) when one does not."""
    database, broker = await _checked()
    body = Health(status="ok", database=database, broker=broker)
    if body.database != "ok" or body.broker != "ok":
        body.status = "degraded"
    return JSONResponse(body.model_dump(), status_code=200 if body.status == "ok" else 503)
