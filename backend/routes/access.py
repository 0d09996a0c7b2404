"""The dashboard's session cookie and the audit log (keys themselves: ``reachlab-admin keys``)."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from fastapi import APIRouter, Query, Request, Response, status
from pydantic import BaseModel, ConfigDict
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from backend.auth import (
    ANONYMOUS,
    COOKIE,
    Caller,
    auth_enabled_async,
    resolve_limited,
    resolve_secret_async,
    unauthorized,
)
from backend.db import run_in_session
from backend.deps import AdminAccess
from backend.models import AuditEntry
from backend.responses import json_response
from backend.schemas import MAX_ID, Timestamp

router = APIRouter(tags=["access"])


class CallerOut(BaseModel):
    key_id: int | None
    name: str
    scope: Literal["read", "write", "admin"]


class SessionOut(BaseModel):
    auth: bool  # whether this server asks for keys
    caller: CallerOut | None  # None: no valid key given


class AuditOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    at: Timestamp
    key_id: int | None
    key_name: str
    action: str
    target: str
    target_id: int
    detail: dict[str, Any] | None


class AuditList(BaseModel):
    items: list[AuditOut]
    total: int
    limit: int
    offset: int


def _out(caller: Caller | None) -> CallerOut | None:
    if caller is None:
        return None
    return CallerOut(key_id=caller.key_id, name=caller.name, scope=caller.scope)  # type: ignore[arg-type]


def _bearer(request: Request) -> str | None:
    scheme, _, value = request.headers.get("authorization", "").partition(" ")
    return value.strip() if scheme.lower() == "bearer" and value.strip() else None


@router.get("/session", response_model=SessionOut)
async def get_session_state(request: Request) -> SessionOut:
    """Whether the server asks for keys, and whom the given key (header or cookie) names.
    Open to all: it tells nothing but that."""
    enabled = await auth_enabled_async()
    if not enabled:
        return SessionOut(auth=False, caller=_out(ANONYMOUS))
    secret = _bearer(request) or request.cookies.get(COOKIE)
    caller = await resolve_secret_async(secret) if secret else None
    return SessionOut(auth=True, caller=_out(caller))


@router.post("/session", response_model=SessionOut)
async def open_session(request: Request, response: Response) -> SessionOut:
    """Checks the key in ``Authorization: Bearer <key>`` and keeps it in an HttpOnly,
    SameSite=Strict cookie: the dashboard's requests and links then carry it, and no page
    script can read it."""
    secret = _bearer(request)
    if secret is None:
        raise unauthorized("send the key as 'Authorization: Bearer <key>'")
    caller = await resolve_limited(request, secret)
    if caller is None:
        raise unauthorized("unknown or revoked API key")
    response.set_cookie(
        COOKIE,
        secret,
        httponly=True,
        samesite="strict",
        secure=request.url.scheme == "https",
        path="/",
    )
    return SessionOut(auth=True, caller=_out(caller))


@router.delete("/session", status_code=status.HTTP_204_NO_CONTENT)
def close_session() -> Response:
    response = Response(status_code=status.HTTP_204_NO_CONTENT)
    response.delete_cookie(COOKIE, path="/", httponly=True, samesite="strict")
    return response


@router.get("/audit", response_model=AuditList, dependencies=[AdminAccess])
async def list_audit(
    target: Literal["subject", "trial", "job"] | None = None,
    target_id: Annotated[int | None, Query(ge=1, le=MAX_ID)] = None,
    limit: Annotated[int, Query(ge=1, le=1000)] = 100,
    offset: Annotated[int, Query(ge=0, le=MAX_ID)] = 0,
) -> Response:
    """Who created, changed, read the raw file of, cancelled or deleted what; newest first.
    Admin keys only."""
    query = select(AuditEntry)
    if target is not None:
        query = query.where(AuditEntry.target == target)
    if target_id is not None:
        query = query.where(AuditEntry.target_id == target_id)

    def load(session: Session) -> Response:
        total = session.scalar(select(func.count()).select_from(query.subquery())) or 0
        page = query.order_by(AuditEntry.id.desc()).limit(limit).offset(offset)
        rows = session.scalars(page).all()
        body = {"items": rows, "total": total, "limit": limit, "offset": offset}
        return json_response(AuditList, body)

    return await run_in_session(load)
