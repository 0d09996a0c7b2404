"""Shared route dependencies: the DB session and the key checks (backend/auth.py).  FastAPI's
side of the database lives here, not in ``backend.db``, which the workers load."""

from __future__ import annotations

from collections.abc import Awaitable, Callable
from typing import Annotated

from fastapi import Depends
from fastapi.security import HTTPBearer
from sqlalchemy.orm import Session

from backend.auth import Caller, check_scope, current_caller
from backend.db import get_session

__all__ = ["AdminAccess", "CallerDep", "ReadAccess", "SessionDep", "WriteAccess"]

SessionDep = Annotated[Session, Depends(get_session)]

# Declares the scheme in /openapi.json; current_caller reads the header (or the cookie) itself.
_bearer = HTTPBearer(auto_error=False, description="an API key, needed once any key exists")


def _scoped(scope: str) -> Callable[..., Awaitable[Caller]]:
    async def require(
        caller: Annotated[Caller, Depends(current_caller)],
        _scheme: Annotated[object, Depends(_bearer)] = None,
    ) -> Caller:
        return check_scope(caller, scope)

    require.__name__ = f"require_{scope}"
    return require


CallerDep = Annotated[Caller, Depends(current_caller)]
ReadAccess = Depends(_scoped("read"))
WriteAccess = Depends(_scoped("write"))
AdminAccess = Depends(_scoped("admin"))
