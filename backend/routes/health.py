"""Health: the database and the broker, each checked for real."""

from __future__ import annotations

from fastapi import APIRouter
from fastapi.responses import JSONResponse
from sqlalchemy import text

from backend.db import get_engine
from backend.schemas import Health

router = APIRouter(tags=["health"])


def check_database() -> str:
    try:
        with get_engine().connect() as conn:
            conn.execute(text("SELECT 1"))
    except Exception as exc:
        return f"error: {type(exc).__name__}: {exc}"[:300]
    return "ok"


def check_broker() -> str:
    from worker.celery_app import app

    try:
        with app.connection_for_write() as conn:
            conn.ensure_connection(max_retries=1, interval_start=0, timeout=2)
    except Exception as exc:
        return f"error: {type(exc).__name__}: {exc}"[:300]
    return "ok"


@router.get("/health", response_model=Health, responses={503: {"model": Health}})
def health() -> JSONResponse:
    """200 when the database and the broker answer, 503 (same body) when one does not."""
    body = Health(status="ok", database=check_database(), broker=check_broker())
    if body.database != "ok" or body.broker != "ok":
        body.status = "degraded"
    return JSONResponse(body.model_dump(), status_code=200 if body.status == "ok" else 503)
