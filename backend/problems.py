"""RFC 9457 ``application/problem+json`` for every error the API returns."""

from __future__ import annotations

import logging
from http import HTTPStatus
from typing import Any

from fastapi import FastAPI, Request
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from sqlalchemy.orm.exc import ObjectDeletedError, StaleDataError
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import compile_path

from backend.db import DatabaseBusy
from reachlab.errors import ReachlabError
from reachlab.io.isolation import ReadersBusy

log = logging.getLogger("reachlab.api")
PROBLEM_JSON = "application/problem+json"


class ProblemResponse(JSONResponse):
    media_type = PROBLEM_JSON


class ApiProblem(StarletteHTTPException):
    """An error with a problem type; raise it from routes and dependencies."""

    def __init__(
        self,
        status: int,
        detail: str,
        *,
        type_: str = "about:blank",
        title: str | None = None,
        headers: dict[str, str] | None = None,
        extensions: dict[str, Any] | None = None,
    ) -> None:
        super().__init__(status_code=status, detail=detail, headers=headers)
        self.type_ = type_
        self.title = title or HTTPStatus(status).phrase
        self.extensions = extensions or {}  # RFC 9457 extension members


def not_found(what: str, ident: object) -> ApiProblem:
    return ApiProblem(404, f"{what} {ident} not found", type_="urn:reachlab:problem:not-found")


class PayloadTooLarge(ApiProblem):
    # An HTTPException subclass on purpose: FastAPI re-raises those from form parsing as they are
    # instead of turning them into a generic 400.
    def __init__(self, limit: int) -> None:
        super().__init__(
            413,
            f"request body exceeds the upload limit of {limit} bytes",
            type_="urn:reachlab:problem:too-large",
        )


def problem(
    request: Request,
    status: int,
    detail: str | None,
    *,
    type_: str = "about:blank",
    title: str | None = None,
    errors: list[dict[str, Any]] | None = None,
    headers: dict[str, str] | None = None,
    extensions: dict[str, Any] | None = None,
) -> ProblemResponse:
    body: dict[str, Any] = {
        **(extensions or {}),
        "type": type_,
        "title": title or HTTPStatus(status).phrase,
        "status": status,
        # messages quote the client's input (file names, labels): keep them encodable
        "detail": _encodable(detail),
        "instance": request.url.path,
    }
    if errors is not None:
        body["errors"] = errors
    return ProblemResponse(body, status_code=status, headers=headers)


def _encodable(text: str | None) -> str | None:
    if text is None:
        return None
    return text.encode("utf-8", "replace").decode()  # a lone surrogate becomes "?"


def _request_loc(loc: list[Any], body: Any) -> list[Any]:
    """``loc`` as a path into the request.  A tagged union (``POST /jobs``: one model per kind)
    puts the tag into pydantic's location (``body.simulate.params.nodes``): the input has no such
    key, the tag is one of the object's values, so it is dropped (``body.params.nodes``)."""
    if not loc or loc[0] != "body":
        return loc
    out, node = ["body"], body
    for i, part in enumerate(loc[1:], start=1):
        if isinstance(node, dict):
            if part not in node and i < len(loc) - 1 and part in node.values():
                continue  # the union's tag
            node = node.get(part)
        elif isinstance(node, list) and isinstance(part, int) and 0 <= part < len(node):
            node = node[part]
        else:
            node = None
        out.append(part)
    return out


def _tag_name(err: Any) -> str | None:
    # ctx["discriminator"] is the tag's field name in quotes: "'kind'"
    name = (err.get("ctx") or {}).get("discriminator")
    if isinstance(name, str) and len(name) > 2 and name[0] == name[-1] == "'":
        return name[1:-1]
    return None


def _validation_errors(exc: RequestValidationError) -> list[dict[str, Any]]:
    out = []
    for err in exc.errors():
        # ``input`` may echo bytes or huge bodies and ``ctx`` may hold exceptions: keep it small.
        loc = _request_loc(list(err.get("loc", ())), exc.body)
        item = {"loc": loc, "msg": err.get("msg", ""), "type": err.get("type")}
        tag = _tag_name(err)
        if tag and err.get("type") == "union_tag_not_found":  # no "kind" at all
            item = {"loc": [*loc, tag], "msg": "Field required", "type": "missing"}
        elif tag and err.get("type") == "union_tag_invalid":
            item["loc"] = [*loc, tag]
        out.append(jsonable_encoder(item))
    return out


def _allowed_methods(request: Request) -> str:
    """Every method the schema gives the path.  Starlette's 405 names only the first route
    whose path matched (``GET /subjects`` and ``POST /subjects`` are two routes: it said
    ``POST``)."""
    app = request.app
    table = getattr(app.state, "allowed_methods", None)
    if table is None:  # built once from the schema: routes are fixed once the app serves
        table = [
            (compile_path(path)[0], sorted(m.upper() for m in ops if m in _HTTP_METHODS))
            for path, ops in app.openapi().get("paths", {}).items()
        ]
        app.state.allowed_methods = table
    path = request.scope.get("path", "")
    return ", ".join(next((methods for regex, methods in table if regex.match(path)), []))


_HTTP_METHODS = {"get", "put", "post", "delete", "options", "head", "patch", "trace"}


def install(app: FastAPI) -> None:
    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError) -> ProblemResponse:
        errors = _validation_errors(exc)
        detail = "; ".join(
            f"{'.'.join(str(p) for p in e['loc'] if p != 'body')}: {e['msg']}" for e in errors
        )
        return problem(
            request,
            422,
            detail or "invalid request",
            type_="urn:reachlab:problem:validation",
            title="Invalid request",
            errors=errors,
        )

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException) -> ProblemResponse:
        if isinstance(exc, ApiProblem):
            return problem(
                request,
                exc.status_code,
                exc.detail,
                type_=exc.type_,
                title=exc.title,
                headers=exc.headers,
                extensions=exc.extensions,
            )
        detail = exc.detail if isinstance(exc.detail, str) else str(exc.detail)
        headers = exc.headers
        if exc.status_code == 405:
            headers = {**(headers or {}), "Allow": _allowed_methods(request)}
        return problem(request, exc.status_code, detail, headers=headers)

    async def _busy(request: Request, exc: Exception) -> ProblemResponse:
        # no database turn, or every reader process busy: both clear within a second or two
        return problem(
            request,
            503,
            str(exc),
            type_="urn:reachlab:problem:busy",
            title="Service busy",
            headers={"Retry-After": "1"},
        )

    for busy in (DatabaseBusy, ReadersBusy):
        app.add_exception_handler(busy, _busy)

    async def _concurrent(request: Request, exc: Exception) -> ProblemResponse:
        # The net under backend.rows: a route that changed a row without locking it first
        # (logged, to be fixed) still answers what happened, not a 500.
        log.warning("unlocked change on %s %s: %s", request.method, request.url.path, exc)
        return problem(
            request,
            409,
            "the row was changed or deleted by another request at the same time; read it again",
            type_="urn:reachlab:problem:concurrent-change",
            title="Concurrent change",
        )

    for raced in (StaleDataError, ObjectDeletedError):
        app.add_exception_handler(raced, _concurrent)

    @app.exception_handler(ReachlabError)
    async def _reachlab(request: Request, exc: ReachlabError) -> ProblemResponse:
        from backend.science import api_text  # the library writes for the CLI too

        return problem(
            request,
            422,
            api_text(str(exc)),
            type_="urn:reachlab:problem:unreadable-input",
            title="Unprocessable input",
        )

    @app.exception_handler(Exception)
    async def _unexpected(request: Request, exc: Exception) -> ProblemResponse:
        log.exception("unhandled error on %s %s", request.method, request.url.path)
        return problem(request, 500, "internal server error; see the server log")


def document(openapi: dict[str, Any]) -> dict[str, Any]:
    """Declare the problem+json error responses on every operation of the OpenAPI schema."""
    schemas = openapi.setdefault("components", {}).setdefault("schemas", {})
    schemas.pop("HTTPValidationError", None)
    schemas.pop("ValidationError", None)
    ref = {"$ref": "#/components/schemas/Problem"}
    for path_item in openapi.get("paths", {}).values():
        for op in path_item.values():
            if not isinstance(op, dict) or "responses" not in op:
                continue
            if "security" in op:
                # A key is optional: enforced once one exists or REACHLAB_API_TOKEN is set.
                op["security"] = [{}, *op["security"]]
            responses = op["responses"]
            # Every operation may answer these (routes added later included): the handlers
            # above turn each into problem+json.
            codes = ["400", "401", "403", "404", "405", "409", "413", "422", "429"]
            for code in codes:
                responses[code] = {
                    "description": HTTPStatus(int(code)).phrase,
                    "content": {PROBLEM_JSON: {"schema": ref}},
                }
            # A database turn not had within REACHLAB_DB_WAIT (backend.db.DatabaseBusy); /health
            # keeps its own 503 body.
            responses.setdefault(
                "503",
                {"description": "Service Unavailable", "content": {PROBLEM_JSON: {"schema": ref}}},
            )
    return openapi
