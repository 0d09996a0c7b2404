"""Responses serialised by pydantic-core in one step (no dict round trip through FastAPI)."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel
from starlette.responses import Response


def json_bytes(model: type[BaseModel], obj: Any, extra: bytes = b"") -> bytes:
    """``obj`` (an ORM row or a dict) as ``model``'s JSON, serialised by pydantic-core in one
    step; ``extra`` is spliced in as more members (``b'"key":<json>'``, already JSON text)."""
    body = model.model_validate(obj).model_dump_json().encode()
    return body[:-1] + b"," + extra + b"}" if extra else body


def json_response(model: type[BaseModel], obj: Any, extra: bytes = b"") -> Response:
    return Response(json_bytes(model, obj, extra), media_type="application/json")
