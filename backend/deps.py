"""Shared route dependencies: the DB session and the write-token check."""

from __future__ import annotations

import hmac
from typing import Annotated

from fastapi import Depends
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from backend.db import SessionDep
from backend.problems import ApiProblem
from backend.settings import get_settings

__all__ = ["SessionDep", "WriteAccess"]

_bearer = HTTPBearer(auto_error=False, description="needed on write routes when a token is set")


def require_token(
    creds: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)],
) -> None:
    token = get_settings().api_token
    if not token:
        return
    given = creds.credentials if creds is not None else ""
    if not hmac.compare_digest(given.encode(), token.encode()):
        raise ApiProblem(
            401,
            "this route needs 'Authorization: Bearer <REACHLAB_API_TOKEN>'",
            type_="urn:reachlab:problem:unauthorized",
            headers={"WWW-Authenticate": "Bearer"},
        )


WriteAccess = Depends(require_token)
